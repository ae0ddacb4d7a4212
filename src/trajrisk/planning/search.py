"""Budgeted label search over a roadmap: the shortest path whose bound stays within a budget.

Each *label* is one path from the start to a roadmap vertex, with what
RRT*'s tree vertex would carry if it could: its length g, the closed-loop
belief at its last step and the chain bound r of its steps so far
(:mod:`trajrisk.planning.belief`). A vertex holds every label that no other
label there dominates (shorter and not riskier, up to ``risk_resolution``),
so a short but risky path to a vertex does not hide a longer, safer one
that the rest of the way needs: a constrained shortest path is a two-
criteria problem, which one cost-to-come per vertex (RRT*) cannot solve.

Search (A* on length, Hart, Nilsson and Raphael 1968, with the Euclidean
distance to the goal as the heuristic, over labels as in multi-criteria
label setting, Martins 1984):

* A label is queued with its parent and edge only; the edge is evaluated
  (belief propagated, masses and pair masses integrated) when the label
  comes out of the queue. The parent's bound is a lower bound of the
  child's (every step adds p_t - p_{t-1,t} >= 0), so a label already
  dominated at that lower bound is dropped without evaluating its edge.
* Labels come out in batches of ``batch`` (smallest priority first) and
  their edges are evaluated in one vectorized call.
* A label whose bound exceeds the budget is dropped: no extension of it can
  come back under the budget.
* A label that reaches the goal is handed to ``certify`` (the exact loop of
  ``evaluate``); the first certified one is the incumbent, and the search
  goes on until no queued label can be shorter.

``objective='risk'`` runs the same search for the safest path instead
(priority: the bound; one label per vertex), which the planner uses to
name the smallest risk it can certify when a budget cannot be met.
"""

from __future__ import annotations

import bisect
import heapq
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .belief import CausalLoop, Obstacles, StepMasses, extend, initial_masses
from .roadmap import Roadmap, segment_states

__all__ = ["SearchResult", "label_search"]


@dataclass
class SearchResult:
    """What a label search found.

    Attributes
    ----------
    path : ndarray of int or None
        Roadmap vertices of the incumbent (start first), None if none.
    length : float
        Its length (inf if none).
    risk : float
        Its in-search bound.
    certified : float
        Its certified bound (from ``certify``), NaN if none.
    failures : list of (float, float)
        (in-search bound, certified bound) of goal paths that ``certify``
        rejected.
    stats : dict
        Labels queued, evaluated and kept, batches, kernel calls.
    """

    path: np.ndarray | None
    length: float
    risk: float
    certified: float
    failures: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)


class _Labels:
    """Evaluated labels as growable arrays (structure of arrays)."""

    def __init__(self, n_state: int, L: int, capacity: int = 1024):
        self.size = 0
        self.node = np.empty(capacity, dtype=np.intp)
        self.parent = np.empty(capacity, dtype=np.intp)
        self.g = np.empty(capacity)
        self.r = np.empty(capacity)
        self.sigma = np.empty((capacity, 2 * n_state, 2 * n_state))
        self.prior = np.empty((capacity, n_state, n_state))
        self.mp = np.empty((capacity, L))
        self.me = np.empty((capacity, L))
        self.mh = np.empty((capacity, L))

    def _grow(self, need: int) -> None:
        cap = len(self.g)
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for name in ("node", "parent", "g", "r", "sigma", "prior", "mp", "me", "mh"):
            a = getattr(self, name)
            b = np.empty((new,) + a.shape[1:], dtype=a.dtype)
            b[:cap] = a
            setattr(self, name, b)

    def add(self, node, parent, g, r, sigma, prior, masses: StepMasses) -> np.ndarray:
        k = len(node)
        self._grow(self.size + k)
        s = slice(self.size, self.size + k)
        self.node[s], self.parent[s], self.g[s], self.r[s] = node, parent, g, r
        self.sigma[s], self.prior[s] = sigma, prior
        self.mp[s], self.me[s], self.mh[s] = masses.p, masses.err, masses.hi
        ids = np.arange(self.size, self.size + k)
        self.size += k
        return ids

    def masses(self, ids) -> StepMasses:
        return StepMasses(self.mp[ids], self.me[ids], self.mh[ids])

    def path(self, i: int) -> np.ndarray:
        out = []
        while i >= 0:
            out.append(int(self.node[i]))
            i = int(self.parent[i])
        return np.array(out[::-1], dtype=np.intp)


class _Front:
    """The non-dominated (length, bound) pairs of one vertex, sorted by length."""

    __slots__ = ("g", "r")

    def __init__(self):
        self.g: list = []
        self.r: list = []

    def least(self, g: float) -> float:
        """The least bound of the pairs not longer than ``g`` (inf if none)."""
        k = bisect.bisect_right(self.g, g + 1e-12)
        return self.r[k - 1] if k else np.inf  # r decreases along the front

    def dominated(self, g: float, r: float, eps: float) -> bool:
        return self.least(g) <= r + eps

    def insert(self, g: float, r: float) -> None:
        k = bisect.bisect_left(self.g, g)
        # drop what the new pair dominates (longer and not safer)
        j = k
        while j < len(self.g) and self.r[j] >= r:
            j += 1
        self.g[k:j] = [g]
        self.r[k:j] = [r]


def label_search(
    roadmap: Roadmap,
    loop: CausalLoop,
    obstacles: Obstacles,
    budget: float,
    certify: Callable[[np.ndarray], float],
    *,
    certified_budget: float | None = None,
    objective: str = "length",
    pairs: bool = True,
    risk_resolution: float | None = None,
    batch: int = 48,
    floor: float = 1e-13,
    pair_floor: float = 1e-12,
    tol: float = 1e-10,
    progress: Callable[[int, int], None] | None = None,
) -> SearchResult:
    """The shortest (or safest) roadmap path from vertex 0 to vertex 1 within a budget.

    Parameters
    ----------
    roadmap : Roadmap
    loop : CausalLoop
        The controller of the search.
    obstacles : Obstacles
    budget : float
        Labels whose bound exceeds it are dropped (``objective='length'``).
    certify : callable(path) -> float
        The certified bound of a goal path (roadmap vertices); a path is the
        incumbent only if this is at most ``certified_budget``.
    certified_budget : float, optional
        ``budget`` by default; a search with a tightened internal budget
        still certifies against the user's.
    objective : {'length', 'risk'}
        Shortest path within the budget, or safest path (the budget unused).
    pairs : bool
        The chain bound (True) or Boole's sum (False).
    risk_resolution : float, optional
        A label is dominated by one at most this much riskier and not
        longer; ``budget / 50`` by default.
    batch : int
        Labels evaluated per vectorized call.
    floor, pair_floor, tol
        Screening and accuracy of :func:`trajrisk.planning.belief.extend`.
    progress : callable(done, total), optional
        Called after each batch with the vertices reached so far and the
        vertex count.

    Returns
    -------
    SearchResult
    """
    pts, goal = roadmap.points, 1
    h = np.linalg.norm(pts - pts[goal], axis=1)
    n_state = loop.n
    L = obstacles.L
    labels = _Labels(n_state, L)
    zero_cov = np.zeros((1, 2, 2))
    m0 = initial_masses(obstacles, pts[:1], zero_cov)
    r0 = float(m0.hi.sum())
    labels.add(np.array([0]), np.array([-1]), np.array([0.0]), np.array([r0]),
               np.zeros((1, 2 * n_state, 2 * n_state)), np.zeros((1, n_state, n_state)), m0)
    by_risk = objective == "risk"
    if objective not in ("length", "risk"):
        raise ValueError(f"objective: expected 'length' or 'risk', got {objective!r}")
    eps = budget / 50.0 if risk_resolution is None else float(risk_resolution)
    fronts = [None] * roadmap.n
    best_r = np.full(roadmap.n, np.inf)  # objective='risk': the least bound per vertex
    fronts[0] = _Front()
    fronts[0].insert(0.0, r0)
    best_r[0] = r0
    heap: list = []
    seq = 0
    stats = dict(queued=0, evaluated=0, pruned=0, kept=1, batches=0, kernel_masses=0, kernel_pairs=0, certified=0)
    reached = np.zeros(roadmap.n, dtype=bool)
    reached[0] = True

    def push_children(lab: int, g: float, r: float, bound: float) -> None:
        nonlocal seq
        u = int(labels.node[lab])
        par = int(labels.parent[lab])
        back = int(labels.node[par]) if par >= 0 else -1
        sl = roadmap.out(u)
        tgt = roadmap.target[sl]
        g2 = g + roadmap.length[sl]
        f2 = np.full(len(tgt), r) if by_risk else g2 + h[tgt]
        for e, w, gg, ff in zip(range(sl.start, sl.stop), tgt.tolist(), g2.tolist(), f2.tolist()):
            if w == back or ff >= bound:
                continue
            heapq.heappush(heap, (ff, seq, lab, e, gg))
            seq += 1
        stats["queued"] += len(tgt)

    target = budget if certified_budget is None else float(certified_budget)
    inc = dict(label=-1, g=np.inf, r=np.inf, cert=np.nan)
    failures: list = []
    push_children(0, 0.0, r0, np.inf)
    while heap:
        bound = inc["r"] if by_risk else inc["g"]
        items = []
        while heap and len(items) < batch:
            f, _, par, e, g = heapq.heappop(heap)
            if f >= bound:
                heap.clear()
                break
            v = int(roadmap.target[e])
            r_lo = float(labels.r[par])
            if by_risk:
                if r_lo >= best_r[v]:
                    continue
            elif fronts[v] is not None and fronts[v].dominated(g, r_lo, eps):
                continue
            items.append((par, e, g))
        if not items:
            break
        par = np.array([it[0] for it in items], dtype=np.intp)
        edge = np.array([it[1] for it in items], dtype=np.intp)
        g_new = np.array([it[2] for it in items])
        u = labels.node[par]
        v = roadmap.target[edge]
        cnt = roadmap.steps[edge]
        states = segment_states(pts[u], pts[v], cnt)
        # the largest increment each label may have and still be kept
        r_par = labels.r[par]
        if by_risk:
            room = best_r[v] - r_par
        else:
            room = np.array([budget - rp if fronts[vk] is None else min(budget - rp, fronts[vk].least(gk) - eps - rp)
                             for vk, gk, rp in zip(v.tolist(), g_new.tolist(), r_par.tolist())])
        ext = extend(loop, obstacles, labels.sigma[par], labels.prior[par], labels.masses(par), states, cnt,
                     roadmap.clearance[edge], pairs=pairs, floor=floor, pair_floor=pair_floor, tol=tol,
                     threshold=room)
        stats["batches"] += 1
        stats["evaluated"] += len(items)
        stats["kernel_masses"] += ext.kernel_masses
        stats["kernel_pairs"] += ext.kernel_pairs
        stats["pruned"] += int(ext.pruned.sum())
        r_new = labels.r[par] + ext.s1 - (ext.s2 if pairs else 0.0)
        keep = []
        for k in range(len(items)):
            if ext.pruned[k]:
                continue
            vk, gk, rk = int(v[k]), float(g_new[k]), float(r_new[k])
            if by_risk:
                if rk >= best_r[vk] * (1 - 1e-3):  # a real improvement only (no churn on rounding)
                    continue
                best_r[vk] = rk
            else:
                if rk > budget:
                    continue
                if fronts[vk] is None:
                    fronts[vk] = _Front()
                elif fronts[vk].dominated(gk, rk, eps):
                    continue
                fronts[vk].insert(gk, rk)
            keep.append(k)
        if not keep:
            continue
        keep = np.array(keep)
        ids = labels.add(v[keep], par[keep], g_new[keep], r_new[keep], ext.sigma[keep], ext.prior[keep],
                         ext.masses.take(keep))
        stats["kept"] += len(keep)
        reached[v[keep]] = True
        for lab, k in zip(ids.tolist(), keep.tolist()):
            gk, rk = float(g_new[k]), float(r_new[k])
            if int(v[k]) == goal:
                if by_risk:
                    if rk < inc["r"]:
                        inc.update(label=lab, g=gk, r=rk)
                    continue
                if gk >= inc["g"]:
                    continue
                cert = float(certify(labels.path(lab)))
                stats["certified"] += 1
                if cert <= target:
                    inc.update(label=lab, g=gk, r=rk, cert=cert)
                else:
                    failures.append((rk, cert))
                continue
            push_children(lab, gk, rk, inc["r"] if by_risk else inc["g"])
        if progress is not None:
            progress(int(reached.sum()), roadmap.n)
    if inc["label"] < 0:
        return SearchResult(None, np.inf, np.inf, np.nan, failures, stats)
    path = labels.path(inc["label"])
    cert = inc["cert"]
    if by_risk:
        cert = float(certify(path))
        stats["certified"] += 1
    return SearchResult(path, float(inc["g"]), float(inc["r"]), cert, failures, stats)

