"""Bounds on the entry events, whose pair probabilities read triples.

The union of the collision events E_t is the union of the *entries*
F_0 = E_0, F_t = E_t and not E_{t-1}: the first step in collision is an
entry. A trajectory that collides usually stays in collision for several
steps but enters only once or twice, so the entries overlap far less than
the E_t, and bounds from their pairs are much sharper. Their
probabilities come from the pairs and the triples:

* P(F_t) = p_t - p_{t-1,t};
* F_{t-1} and F_t are disjoint;
* for s < t - 1, inclusion-exclusion over E_{s-1} and E_{t-1} within E_s E_t,

      P(F_s F_t) = p_st - p_{s-1,s,t} - p_{s,t-1,t} + P(E_{s-1} E_s E_{t-1} E_t),

  and the four-fold term is at most each of its triples, so
  P(F_s F_t) <= p_st - p_{s-1,s,t} - p_{s,t-1,t} + min(p_{s-1,s,t-1}, p_{s-1,t-1,t}).
  Dropping either complement gives p_st - p_{s,t-1,t} and p_st - p_{s-1,s,t};
  the smallest of the three is used, and of the caps from the pairs alone:
  p_st, P(F_s), P(F_t), p_s - p_{s,t-1} and p_t - p_{s-1,t}.

The triples are of two families: (r, u-1, u) (a step and a consecutive
pair after it) and (r, r+1, u) (a consecutive pair and a step after it).
On the demo with its noise tripled, a Monte Carlo of the collision
indicators (200,000 paths) puts Kuai-Alajaji-Takahara on the entries 17.9%
below the true risk with the first family alone, 10.6% with the smallest of
the two single drops and 5.7% with the three; with the exact P(F_s F_t) it
would be 1.3% below.

A lower bound decreasing in the pair probabilities stays valid with these
upper ends.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._registry import register
from .lower import bonferroni, kat_terms, kuai_alajaji_takahara
from .safe import clip01, consecutive_lower, consecutive_upper, p_lower, p_upper, pair_lower, pair_upper
from .third_order import triple_lower, triple_upper

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["kat_entries", "window_lower1", "entry_probabilities", "entry_pair_upper"]


def _entry_singles(events: "EventProbabilities"):
    """Lower and upper ends of P(F_t), shape (T+1,) each."""
    a = p_lower(events).copy()
    a_hi = p_upper(events).copy()
    if events.steps > 1:
        a[1:] = np.maximum(a[1:] - consecutive_upper(events, "entries"), 0.0)
        a_hi[1:] = np.maximum(a_hi[1:] - consecutive_lower(events, "entries"), 0.0)
    return a, a_hi


def _pair_caps(events: "EventProbabilities", s, t, PL, PU, a_hi) -> np.ndarray:
    """Upper ends of P(F_s and F_t) from the pairs alone (s < t - 1): the
    smallest of p_st, P(F_s), P(F_t), P(E_s, not E_{t-1}) = p_s - p_{s,t-1}
    and P(not E_{s-1}, E_t) = p_t - p_{s-1,t} (s >= 1); at least 0."""
    ph = p_upper(events)
    cap = np.minimum(np.minimum(PU[s, t], np.minimum(a_hi[s], a_hi[t])), ph[s] - PL[s, t - 1])
    k = s >= 1
    cap[k] = np.minimum(cap[k], ph[t[k]] - PL[s[k] - 1, t[k]])
    return np.maximum(cap, 0.0)


def entry_pair_upper(events: "EventProbabilities", s, t, PL=None, PU=None) -> np.ndarray:
    """Upper ends of P(F_s and F_t) for s < t - 1 (integer arrays of one
    shape), from the pairs and the triples (module docstring) and never
    above :func:`_pair_caps`; a triple not computed is taken at its safe end.

    Returns
    -------
    q : ndarray
        Of the shape of ``s``, at least 0.
    """
    s, t = np.asarray(s, dtype=np.int64), np.asarray(t, dtype=np.int64)
    PL = pair_lower(events) if PL is None else PL
    PU = pair_upper(events) if PU is None else PU
    low_b = triple_lower(events, s, t - 1, t, PL)  # p_{s,t-1,t}
    q = PU[s, t] - low_b
    k = np.flatnonzero(s >= 1)
    if k.size:
        sk, tk = s[k], t[k]
        low_a = triple_lower(events, sk - 1, sk, tk, PL)  # p_{s-1,s,t}
        four = np.minimum(triple_upper(events, sk - 1, sk, tk - 1, PU), triple_upper(events, sk - 1, tk - 1, tk, PU))
        q[k] = np.minimum(q[k], np.minimum(PU[sk, tk] - low_a, PU[sk, tk] - low_a - low_b[k] + four))
    return np.maximum(np.minimum(q, _pair_caps(events, s, t, PL, PU, _entry_singles(events)[1])), 0.0)


def entry_probabilities(events: "EventProbabilities"):
    """Safe ends for the entry events: P(F_t) from below (T+1,), and the
    pair matrix of upper ends of P(F_s and F_t) (T+1, T+1) with the lower
    ends of P(F_t) on its diagonal (zero for |s - t| = 1)."""
    n = events.steps
    a, _ = _entry_singles(events)
    Q = np.zeros((n, n))
    if n > 2:
        s, t = np.triu_indices(n, 2)
        Q[s, t] = entry_pair_upper(events, s, t)
        Q = Q + Q.T
    Q[np.arange(n), np.arange(n)] = a
    return a, Q


#: Pairs (s, t) whose pair-only cap on P(F_s F_t) is among the smallest that
#: add up to this share of Boole's sum get no triples: they can move the
#: entry bounds by no more than that (each bound changes by at most the sum
#: of the changes of its P(F_s F_t)).
ENTRY_SCREEN = 1e-4


def _material_pairs(ev: "EventProbabilities"):
    """The pairs (s, t), s < t - 1, whose triples can matter (ENTRY_SCREEN):
    s, t, and lower ends of the values :func:`entry_pair_upper` can take
    whatever the triples (each at its most favourable end)."""
    s, t = np.triu_indices(ev.steps, 2)
    PL, PU = pair_lower(ev), pair_upper(ev)
    cap = _pair_caps(ev, s, t, PL, PU, _entry_singles(ev)[1])
    order = np.argsort(cap, kind="stable")
    keep = np.ones(cap.size, dtype=bool)
    keep[order[np.cumsum(cap[order]) <= ENTRY_SCREEN * float(p_upper(ev).sum())]] = False
    # with the triples at their favourable ends (0 from below, the smallest pair from above)
    lo = np.maximum(PL[s, t] - np.minimum(np.minimum(PU[s, t], PU[s, t - 1]), PU[t - 1, t]), 0.0)
    k = s >= 1
    sk, tk = s[k], t[k]
    lo[k] = np.maximum(PL[sk, tk] - np.minimum(PU[sk - 1, sk], PU[sk - 1, tk]) - np.minimum(PU[tk - 1, tk], PU[sk, tk - 1]), 0.0)
    return s[keep], t[keep], np.minimum(lo, cap)[keep]  # (the caps enter the value too)


def _entry_pair_triples(s, t) -> np.ndarray:
    """The triples :func:`entry_pair_upper` reads for the pairs (s, t), shape (K, 3)."""
    rows = [np.stack([s, t - 1, t], axis=1)]
    k = s >= 1
    s, t = s[k], t[k]
    rows += [np.stack([s - 1, s, t], axis=1), np.stack([s - 1, s, t - 1], axis=1), np.stack([s - 1, t - 1, t], axis=1)]
    return np.unique(np.concatenate(rows).reshape(-1, 3), axis=0)


def _entry_triples(ev: "EventProbabilities") -> np.ndarray:
    if ev.p_pair is None or ev.steps < 3:
        return np.zeros((0, 3), dtype=int)
    s, t, _ = _material_pairs(ev)
    return _entry_pair_triples(s, t)


def _window_lower1_triples(ev: "EventProbabilities") -> np.ndarray:
    """The triples of the material pairs (s, t) of the steps t whose term
    can be positive: with every triple at its most favourable end the term
    of a step t is an upper bound of its value with any triples, and where
    that is 0 no triple of t can move the bound."""
    if ev.p_pair is None or ev.steps < 3:
        return np.zeros((0, 3), dtype=int)
    s, t, lo = _material_pairs(ev)
    _, a_hi = _entry_singles(ev)
    best = a_hi - np.bincount(t, weights=lo, minlength=ev.steps)
    keep = best[t] > 0
    return _entry_pair_triples(s[keep], t[keep])


@register("window_lower1", "lower", "all", "the window lower bound L_1 (Bonferroni over the earlier entries "
          "of each term of P(union) = sum_t P(E_t, no earlier E), with a window of one)", triples=_window_lower1_triples,
          default=False)
def window_lower1(events: "EventProbabilities") -> float:
    """``L_1 = sum_t max(0, P(F_t) - sum_{s < t-1} P(F_s, F_t))``.

    P(union) = sum_t P(E_t, no earlier E) = sum_t P(F_t, no earlier entry)
    (an earlier collision means an earlier entry), and by Bonferroni over
    the earlier entries (F_{t-1} and F_t are disjoint), each term is at
    least P(F_t) - sum_{s < t-1} P(F_s F_t), and at least 0. The P(F_s F_t)
    are taken at the upper ends of :func:`entry_pair_upper` (pairs and the
    triples of the two families). Without triples each is at most p_st, so
    the unclipped sum is at least Bonferroni's S1 - S2, and
    ``window_lower1 >= bonferroni``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_pair``, ``triples`` (:func:`entry_pair_upper`), and errors.
    """
    if events.p_pair is None:
        return bonferroni(events)
    n = events.steps
    terms, _ = _entry_singles(events)
    if n > 2:
        s, t = np.triu_indices(n, 2)
        terms = terms - np.bincount(t, weights=entry_pair_upper(events, s, t), minlength=n)
    return clip01(np.maximum(terms, 0.0).sum())


@register("kat_entries", "lower", "all", "Kuai, Alajaji and Takahara (2000) on the entry events "
          "F_t = E_t and not E_{t-1} (same union), P(F_s F_t) from pairs and triples",
          triples=_entry_triples, default=False)
def kat_entries(events: "EventProbabilities") -> float:
    """Kuai-Alajaji-Takahara's bound applied to the entry events F_t.

    P(union_t E_t) = P(union_t F_t), F_t = E_t and not E_{t-1}; the bound
    reads P(F_t) (lower ends) and the upper ends of P(F_s F_t) of
    :func:`entry_probabilities` (zero for s = t - 1), which need the
    triples of :func:`entry_pair_upper`; a triple not computed is taken at
    its safe end. On a long plan (pairs only as summaries) it is
    Kuai-Alajaji-Takahara's bound on the E_t.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_pair``, ``triples``, and errors.
    """
    if events.p_pair is None:
        return kuai_alajaji_takahara(events)
    a, Q = entry_probabilities(events)
    return clip01(kat_terms(a, Q.sum(axis=1)).sum())
