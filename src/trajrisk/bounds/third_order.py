"""Third-order bounds: bounds that also read triple probabilities p_rst.

All rest on one identity: for any order of the events,
P(union) = sum_v P(E_v and no earlier event). Dropping all but one or two
earlier events from each term gives upper bounds (Hunter's with one,
the cherry-tree and window bounds with two); Bonferroni over the earlier
entries gives the lower bound L_1 (:mod:`trajrisk.bounds.entries`, with the
entry events' bounds).

Every bound reads its triples through :func:`triple_upper` and
:func:`triple_lower`: a triple that was not computed (screened out, or no
``EventProbabilities.triples`` at all) falls back to its safe ends (from
above the smallest of its pairs, from below the Bonferroni bound from its
pairs, or 0), so the bounds stay valid with any subset of the triples, and
reduce to their second-order parents without any. On a long plan (pairs kept
only as summaries) they return their parent's value.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

from ._registry import register
from .safe import clip01, consecutive_lower, p_upper, pair_lower, pair_upper
from .upper import hunter, hunter_chain

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["cherry", "window2", "triple_upper", "triple_lower"]


def _held(ev, r, s, t):
    tri = getattr(ev, "triples", None)
    if tri is None:
        return np.zeros(np.shape(r)), np.ones(np.shape(r))
    return tri.lookup(r, s, t)


def triple_upper(ev: "EventProbabilities", r, s, t, PU=None) -> np.ndarray:
    """Valid upper ends of p_rst (r < s < t, integer arrays of one shape):
    the held value plus its error, never above the smallest pair's upper end."""
    PU = pair_upper(ev) if PU is None else PU
    _, hi = _held(ev, r, s, t)
    return np.minimum(hi, np.minimum(np.minimum(PU[r, s], PU[s, t]), PU[r, t]))


def triple_lower(ev: "EventProbabilities", r, s, t, PL=None) -> np.ndarray:
    """Valid lower ends of p_rst: the held value minus its error, or the
    Bonferroni bound p_ij + p_ik - p_i from the pairs (whichever is larger; 0 at least)."""
    PL = pair_lower(ev) if PL is None else PL
    ph = p_upper(ev)
    lo, _ = _held(ev, r, s, t)
    bon = np.maximum.reduce([PL[r, s] + PL[s, t] - ph[s], PL[r, s] + PL[r, t] - ph[r], PL[r, t] + PL[s, t] - ph[t]])
    return np.maximum(lo, np.maximum(bon, 0.0))


def _dense(ev) -> bool:
    return ev.p_pair is not None


# ----------------------------------------------------------------- window U_2
def _window2_triples(ev: "EventProbabilities") -> np.ndarray:
    t = np.arange(2, ev.steps)
    return np.stack([t - 2, t - 1, t], axis=1)


@register("window2", "upper", "all", "the window bound U_2 = sum_t P(E_t, not E_{t-1}, not E_{t-2}) "
          "(Hunter 1976's argument with a window of two; inclusion-exclusion with consecutive triples)",
          triples=_window2_triples, default=False)
def window2(events: "EventProbabilities") -> float:
    """``U_2 = sum_t P(E_t and not E_{t-1} and not E_{t-2})``.

    Each term is p_t - p_{t-1,t} - p_{t-2,t} + p_{t-2,t-1,t} (inclusion-
    exclusion), at most the chain bound's p_t - p_{t-1,t}; U_0 is Boole's
    bound, U_1 the chain bound, and U_k decreases with the window k
    (P(union) = sum_t P(E_t, no earlier E), each term bounded by dropping
    the events outside the window). Each term is taken at its safe ends and
    never above the chain's, so ``window2 <= hunter_chain``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` (T+1, T+1) (lags 1 and 2),
        ``triples`` (t-2, t-1, t), and errors.
    """
    if not _dense(events):
        return hunter_chain(events)
    n = events.steps
    terms = p_upper(events).copy()
    terms[1:] -= consecutive_lower(events, "window2")
    if n > 2:
        t = np.arange(2, n)
        PL, PU = pair_lower(events), pair_upper(events)
        gain = PL[t - 2, t] - triple_upper(events, t - 2, t - 1, t, PU)
        terms[2:] -= np.maximum(gain, 0.0)
    return clip01(np.maximum(terms, 0.0).sum())


# --------------------------------------------------------------- cherry tree
def _cherry_plan(ev: "EventProbabilities"):
    """The Hunter tree (a maximum spanning tree at the lower pair ends),
    rooted at the smallest step of each component, its breadth-first order
    and, per vertex, its parent (-1 at a root), grandparent and heaviest
    other earlier partner (-1 when none)."""
    PL = pair_lower(ev)
    n = PL.shape[0]
    W = np.triu(PL, 1)
    s, t = np.nonzero(W > 0)
    parent = np.full(n, -1)
    order = []
    labels = np.arange(n)
    if s.size:
        # maximum spanning tree: minimum on (max + 1 - w) > 0 over the positive edges
        G = csr_matrix((W[s, t].max() * 2.0 + 1.0 - W[s, t], (s, t)), shape=(n, n))
        Tr = minimum_spanning_tree(G)
        Tr = (Tr + Tr.T).tocsr()
        _, labels = connected_components(Tr, directed=False)
    # one breadth-first search per component, from its smallest step, in that order
    _, roots, size = np.unique(labels, return_index=True, return_counts=True)
    for root, k in sorted(zip(roots.tolist(), size.tolist())):
        if k == 1:
            order.append(root)
            continue
        o, pred = breadth_first_order(Tr, root, directed=False, return_predecessors=True)
        order.extend(o.tolist())
        parent[o[1:]] = pred[o[1:]]
    order = np.asarray(order)
    pos = np.empty(n, dtype=int)
    pos[order] = np.arange(n)
    grand = np.where(parent >= 0, parent[np.maximum(parent, 0)], -1)
    grand = np.where(parent >= 0, grand, -1)
    # the heaviest earlier partner other than the parent
    earlier = pos[None, :] < pos[:, None]
    Wm = np.where(earlier, PL, -1.0)
    k = np.flatnonzero(parent >= 0)
    Wm[k, parent[k]] = -1.0
    best = np.argmax(Wm, axis=1)
    best = np.where((Wm[np.arange(n), best] > 0) & (parent >= 0), best, -1)
    return PL, parent, grand, best


def _cherry_candidates(parent, grand, best):
    """Triples (v, a, b) per vertex v with parent a and candidate b, as
    sorted rows with the vertex indices they came from."""
    v = np.arange(parent.size)
    rows, who = [], []
    for b in (grand, best):
        k = np.flatnonzero((parent >= 0) & (b >= 0))
        rows.append(np.stack([v[k], parent[k], b[k]], axis=1))
        who.append(k)
    rows = np.concatenate(rows)
    return np.sort(rows, axis=1), np.concatenate(who), rows[:, 2]


def _cherry_triples(ev: "EventProbabilities") -> np.ndarray:
    if not _dense(ev):
        return np.zeros((0, 3), dtype=int)
    _, parent, grand, best = _cherry_plan(ev)
    return _cherry_candidates(parent, grand, best)[0]


@register("cherry", "upper", "all", "Bukszar and Prekopa (2001), t-cherry tree on the Hunter tree", triples=_cherry_triples, default=False)
def cherry(events: "EventProbabilities") -> float:
    """A t-cherry-tree bound on Hunter's tree (Bukszar and Prekopa 2001,
    "Probability bounds with cherry trees", Math. Oper. Res. 26).

    Order the events breadth-first along Hunter's maximum spanning tree;
    P(union) = sum_v P(E_v, no earlier event) <= sum_v P(E_v, not E_a, not E_b)
    for the parent a and any other earlier vertex b, which is
    p_v - p_va - (p_vb - p_vab). Taking b the grandparent is the t-cherry
    tree that contains Hunter's tree (so ``cherry <= hunter``, Bukszar and
    Prekopa's majorization); b is also tried as v's heaviest other earlier
    partner, and the better of the two (or none) is kept per vertex, at the
    safe ends of its inputs.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_pair`` and ``triples`` (v, parent, b), and errors.
    """
    if not _dense(events):
        return hunter(events)
    PL, parent, grand, best = _cherry_plan(events)
    n = parent.size
    v = np.arange(n)
    ph = p_upper(events)
    tree = np.where(parent >= 0, PL[v, np.maximum(parent, 0)], 0.0)
    rows, who, b = _cherry_candidates(parent, grand, best)
    gain = np.zeros(n)
    if rows.size:
        PU = pair_upper(events)
        g = PL[who, b] - triple_upper(events, rows[:, 0], rows[:, 1], rows[:, 2], PU)
        np.maximum.at(gain, who, np.maximum(g, 0.0))
    value = clip01(np.maximum(ph - tree - gain, 0.0).sum())
    return min(value, hunter(events))
