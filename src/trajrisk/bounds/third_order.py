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

from ..screening import greedy_skip
from ._registry import register
from .safe import clip01, consecutive_lower, p_upper, pair_lower, pair_upper
from .upper import hunter, hunter_chain

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["cherry", "tree4", "window2", "triple_upper", "triple_lower"]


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
    PL, parent, grand, partners, _ = _tree_plan(ev, 1)
    return PL, parent, grand, partners[:, 0]


def _tree_plan(ev: "EventProbabilities", n_partners: int):
    """:func:`_cherry_plan` with the ``n_partners`` heaviest other earlier partners of each
    vertex, heaviest first, padded with -1 (only partners of positive
    weight, only where the vertex has a parent), and each vertex's position
    in the breadth-first order."""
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
    # the heaviest earlier partners other than the parent (a stable sort: the
    # first is np.argmax's choice)
    earlier = pos[None, :] < pos[:, None]
    Wm = np.where(earlier, PL, -1.0)
    j = np.flatnonzero(parent >= 0)
    Wm[j, parent[j]] = -1.0
    partners = np.argsort(-Wm, axis=1, kind="stable")[:, :n_partners]
    w = np.take_along_axis(Wm, partners, axis=1)
    partners = np.where((w > 0) & (parent >= 0)[:, None], partners, -1)
    if partners.shape[1] < n_partners:
        partners = np.hstack([partners, np.full((n, n_partners - partners.shape[1]), -1)])
    return PL, parent, grand, partners, pos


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


# ------------------------------------------------------ four-event tree bound
#: Partners tried per step by ``tree4``, beside the grandparent: the heaviest
#: earlier ones. With exact triples, on the random environments at 10x noise
#: (mean absolute error, points; benchmarks/ideal_bounds.py --partners N), 1,
#: 2, 3 and 5 partners give 6.20, 5.86, 5.65 and 5.46; 3 costs twice the triples of 2
#: (0.04 s more on the demo, where both gain the same).
TREE4_PARTNERS = 2


def _tree4_plan(ev: "EventProbabilities"):
    """Per vertex its parent a and its candidates (n, m): the grandparent and
    the TREE4_PARTNERS heaviest other earlier partners, without repeats,
    padded with -1."""
    PL, parent, grand, partners, pos = _tree_plan(ev, TREE4_PARTNERS)
    cand = np.hstack([grand[:, None], partners])
    cand[:, 1:][partners == grand[:, None]] = -1  # the grandparent may be among the heaviest
    cand[parent < 0] = -1
    return PL, parent, cand, pos


#: Share of S1 that ``tree4`` may lose by asking for no triples at the steps
#: where its terms can gain least over Hunter's.
TREE4_SCREEN = 1e-4


def _tree4_triples(ev: "EventProbabilities", screen: float | None = None) -> np.ndarray:
    """The triples (v, a, b) per candidate b and (v, b, c), (a, b, c) per
    candidate pair of each step v, except at the steps where they cannot
    matter: v's term gains at most P(E_v, not E_a, E_b or E_c) over Hunter's
    p_v - p_va, which is at most p_v - p_va and at most the sum over its
    candidates x of P(E_v, E_x, not E_a) <= p_vx - p_vax (at its lower end,
    :func:`triple_lower`: from the pairs where it is not held); the steps of smallest cap
    adding up to ``screen`` (default TREE4_SCREEN) x S1 ask for none (so the
    bound moves by at most that)."""
    if not _dense(ev):
        return np.zeros((0, 3), dtype=int)
    PL, parent, cand, _ = _tree4_plan(ev)
    PU = pair_upper(ev)
    ph = p_upper(ev)
    n = parent.size
    v = np.arange(n)[:, None]
    a = np.maximum(parent, 0)[:, None]
    ok = cand >= 0
    x = np.maximum(cand, 0)
    vax_lo, _ = _triple_ends(ev, np.broadcast_to(v, x.shape), np.broadcast_to(a, x.shape), x, PL, PU)
    cap = np.where(ok, np.maximum(PU[v, x] - vax_lo, 0.0), 0.0).sum(axis=1)
    cap = np.minimum(cap, np.maximum(ph - PL[v[:, 0], a[:, 0]], 0.0))
    screen = TREE4_SCREEN if screen is None else screen
    keep = ~greedy_skip(cap[None, :], screen * float(ph.sum()))[0] & ok.any(axis=1)
    v, a, cand = v[keep, 0], a[keep, 0], cand[keep]
    rows = []
    for i in range(cand.shape[1]):
        k = np.flatnonzero(cand[:, i] >= 0)
        rows.append(np.stack([v[k], a[k], cand[k, i]], axis=1))
    for i, j in zip(*np.triu_indices(cand.shape[1], 1)):
        k = np.flatnonzero((cand[:, i] >= 0) & (cand[:, j] >= 0))
        rows.append(np.stack([v[k], cand[k, i], cand[k, j]], axis=1))
        rows.append(np.stack([a[k], cand[k, i], cand[k, j]], axis=1))
    return np.sort(np.concatenate(rows), axis=1) if rows else np.zeros((0, 3), dtype=int)


def _triple_ends(ev, x, y, z, PL, PU):
    """(lower, upper) ends of p_xyz for unsorted index arrays of one shape."""
    r, s, t = np.sort(np.stack([x, y, z]), axis=0)
    return triple_lower(ev, r, s, t, PL), triple_upper(ev, r, s, t, PU)


@register("tree4", "upper", "all", "P(union) = sum_v P(E_v, no earlier E) <= sum_v P(E_v, not E_a, not E_b, not E_c) "
          "on Hunter's tree (Hunter 1976; Bukszar and Prekopa 2001 keep two events), the four-step term bounded "
          "from below by triples (Bonferroni)", triples=_tree4_triples, default=False)
def tree4(events: "EventProbabilities") -> float:
    """A tree bound keeping four events per step, from pairs and triples.

    Order the events breadth-first along Hunter's maximum spanning tree, as
    :func:`cherry` does. For a vertex v with parent a and two other earlier
    vertices b, c,

        P(E_v, no earlier event) <= P(E_v, not E_a, not E_b, not E_c)
            = P(E_v, not E_a, not E_b) - P(E_v, E_c, not E_a, not E_b),
        P(E_v, not E_a, not E_b) = p_v - p_va - p_vb + p_vab,
        P(E_v, E_c, not E_a, not E_b) = p_vc - p_vac - p_vbc + p_vabc
            >= p_vc - p_vac - p_vbc + max(0, p_Sx + p_Sy - p_S),

    the last by Bonferroni within the pair S of {v, a, b, c} (any of its six,
    x and y the other two): so each term needs only triples. b and c range
    over the grandparent and the TREE4_PARTNERS heaviest other earlier
    partners of v (both orders), each term is the smallest of Hunter's
    p_v - p_va, the cherries' p_v - p_va - p_vb + p_vab and these, at the
    safe ends of their inputs; so ``tree4 <= cherry <= hunter`` with the
    same triples. The steps where the candidates can gain at most little
    over Hunter's term ask for no triples (``_tree4_triples``, TREE4_SCREEN).

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_pair`` and ``triples`` (v, a, b), (v, b, c) and
        (a, b, c), and errors.
    """
    if not _dense(events):
        return hunter(events)
    term, _ = _tree4_terms(events)
    return min(clip01(np.maximum(term, 0.0).sum()), hunter(events))


def _tree4_terms(events: "EventProbabilities"):
    """The terms of :func:`tree4`, each an upper end of P(E_v, no event
    earlier in the breadth-first order), and each vertex's position in it."""
    PL, parent, cand, pos = _tree4_plan(events)
    PU = pair_upper(events)
    n = parent.size
    v = np.arange(n)
    a = np.maximum(parent, 0)
    term = p_upper(events) - np.where(parent >= 0, PL[v, a], 0.0)
    m = cand.shape[1]
    ok = cand >= 0
    c0 = np.maximum(cand, 0)
    V, A = v[:, None], a[:, None]
    ab_lo, ab_hi = _triple_ends(events, np.broadcast_to(V, cand.shape), np.broadcast_to(A, cand.shape), c0, PL, PU)
    t3 = term[:, None] - PL[V, c0] + ab_hi  # P(E_v, not E_a, not E_b) from above, per candidate b
    best = np.min(np.where(ok, t3, np.inf), axis=1, initial=np.inf)
    if m >= 2:
        i, j = np.nonzero(~np.eye(m, dtype=bool))  # the ordered pairs of slots
        b, c = c0[:, i], c0[:, j]
        both = ok[:, i] & ok[:, j]
        Vb, Ab = np.broadcast_to(V, b.shape), np.broadcast_to(A, b.shape)
        vbc_lo, vbc_hi = _triple_ends(events, Vb, b, c, PL, PU)
        abc_lo, _ = _triple_ends(events, Ab, b, c, PL, PU)
        vab_lo, vac_lo, vac_hi = ab_lo[:, i], ab_lo[:, j], ab_hi[:, j]
        four = np.maximum.reduce([np.zeros(b.shape), vab_lo + vac_lo - PU[Vb, Ab], vab_lo + vbc_lo - PU[Vb, b],
                                  vac_lo + vbc_lo - PU[Vb, c], vab_lo + abc_lo - PU[Ab, b],
                                  vac_lo + abc_lo - PU[Ab, c], vbc_lo + abc_lo - PU[b, c]])
        gain = PL[Vb, c] - vac_hi - vbc_hi + four  # P(E_v, E_c, not E_a, not E_b) from below
        t4 = t3[:, i] - np.maximum(gain, 0.0)
        best = np.minimum(best, np.min(np.where(both, t4, np.inf), axis=1, initial=np.inf))
    return np.minimum(term, best), pos
