"""Second-order bounds on the entry events, whose pair probabilities read triples.

The union of the collision events E_t is the union of the *entries*
F_0 = E_0, F_t = E_t and not E_{t-1}: the first step in collision is an
entry. A trajectory that collides usually stays in collision for several
steps but enters only once or twice, so the entries overlap far less than
the E_t, and second-order lower bounds applied to them are much sharper.
Their probabilities come from the pairs and triples:

* P(F_t) = p_t - p_{t-1,t};
* F_{t-1} and F_t are disjoint;
* P(F_s and F_t) <= P(E_s and F_t) = p_st - p_{s,t-1,t} for s < t - 1
  (dropping "not E_{s-1}"), and <= P(F_s), P(F_t).

A lower bound decreasing in the pair probabilities stays valid with these
upper ends.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._registry import register
from .lower import kat_terms, kuai_alajaji_takahara
from .safe import clip01, consecutive_lower, consecutive_upper, p_lower, p_upper, pair_lower, pair_upper
from .third_order import triple_lower

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["kat_entries", "entry_probabilities"]


def entry_probabilities(events: "EventProbabilities"):
    """Safe ends for the entry events: P(F_t) from below (T+1,), and the
    pair matrix of upper ends of P(F_s and F_t) (T+1, T+1) with the lower
    ends of P(F_t) on its diagonal."""
    n = events.steps
    a = p_lower(events).copy()
    a_hi = p_upper(events).copy()
    if n > 1:
        a[1:] = np.maximum(a[1:] - consecutive_upper(events, "entries"), 0.0)
        a_hi[1:] = np.maximum(a_hi[1:] - consecutive_lower(events, "entries"), 0.0)
    Q = np.zeros((n, n))
    if n > 2:
        s, t = np.triu_indices(n, 2)
        PL, PU = pair_lower(events), pair_upper(events)
        q = np.maximum(PU[s, t] - triple_lower(events, s, t - 1, t, PL), 0.0)
        Q[s, t] = np.minimum(q, np.minimum(a_hi[s], a_hi[t]))
        Q = Q + Q.T
    Q[np.arange(n), np.arange(n)] = a
    return a, Q


def _entry_triples(ev: "EventProbabilities") -> np.ndarray:
    if ev.p_pair is None:
        return np.zeros((0, 3), dtype=int)
    s, t = np.triu_indices(ev.steps, 2)
    return np.stack([s, t - 1, t], axis=1)


@register("kat_entries", "lower", "all", "Kuai, Alajaji and Takahara (2000) on the entry events "
          "F_t = E_t and not E_{t-1} (same union), pairs P(F_s F_t) <= p_st - p_{s,t-1,t}",
          triples=_entry_triples, default=False)
def kat_entries(events: "EventProbabilities") -> float:
    """Kuai-Alajaji-Takahara's bound applied to the entry events F_t.

    P(union_t E_t) = P(union_t F_t), F_t = E_t and not E_{t-1}; the bound
    reads P(F_t) (lower ends) and the upper ends of P(F_s F_t) of
    :func:`entry_probabilities` (zero for s = t - 1), which need the
    triples (s, t-1, t); a triple not computed is taken at its lower end.
    On a long plan (pairs only as summaries) it is Kuai-Alajaji-Takahara's
    bound on the E_t.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_pair``, ``triples`` (s, t-1, t), and errors.
    """
    if events.p_pair is None:
        return kuai_alajaji_takahara(events)
    a, Q = entry_probabilities(events)
    return clip01(kat_terms(a, Q.sum(axis=1)).sum())
