"""Shortcutting a path without letting its bound exceed the budget.

A roadmap path zigzags between samples. :func:`smooth` pulls it taut by
shortcuts (Geraerts and Overmars, "Creating high-quality paths for motion
planning", IJRR 2007): removing a vertex, or replacing the part between two
points of different segments by the straight segment between them; and it
moves the vertices (a pattern search: each vertex by delta along the
descent direction of the length and 60 degrees either side, delta halved when
nothing is found), since the shortest path
within a budget need not lie inside the roadmap path's corners. A change is
taken only if its segments miss the obstacles and the path's chain bound
under the loop of ``evaluate`` (finite-horizon LQR gains, the horizon of the
new path) stays within the budget; each round evaluates every candidate in
one vectorized call and takes the one that shortens the path most.

A candidate keeps the start of the path up to the vertex where it departs,
and so the beliefs and bound of those steps (:class:`PathEvaluator`): only
the steps after it are recomputed, as long as the kept steps are at least
``K`` steps from the end of both paths (before that, the finite-horizon
gains are the stationary gain exactly, :mod:`trajrisk.planning.belief`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import Environment
from .belief import CausalLoop, Obstacles, StepMasses, extend, initial_masses
from .roadmap import path_length, path_states, segment_obstacle_distances, segment_steps

__all__ = ["PathEvaluator", "PathRecord", "smooth"]


@dataclass(frozen=True, eq=False)
class PathRecord:
    """A path, its states and, per state, the belief and the bound so far.

    Attributes
    ----------
    waypoints : ndarray, shape (m + 1, 2)
    states : ndarray, shape (T + 1, 2)
    vertex_step : ndarray of int, shape (m + 1,)
        The state index of each waypoint.
    sigma, prior : ndarray, shape (T + 1, 2n, 2n), (T + 1, n, n)
    masses : StepMasses
        Arrays of shape (T + 1, L).
    risk : ndarray, shape (T + 1,)
        The chain bound of steps 0..t (steps and pairs up to t).
    """

    waypoints: np.ndarray
    states: np.ndarray
    vertex_step: np.ndarray
    sigma: np.ndarray
    prior: np.ndarray
    masses: StepMasses
    risk: np.ndarray

    @property
    def T(self) -> int:
        return len(self.states) - 1

    @property
    def bound(self) -> float:
        return float(self.risk[-1])


class PathEvaluator:
    """The in-search chain bound of whole paths under the loop of ``evaluate``.

    Parameters
    ----------
    loop : CausalLoop
    environment : Environment
    step : float
    pairs : bool
        Chain bound (True) or Boole's sum.
    floor, pair_floor, tol
        As in :func:`trajrisk.planning.belief.extend`.
    """

    def __init__(self, loop: CausalLoop, environment: Environment, step: float, pairs: bool = True,
                 floor: float = 1e-13, pair_floor: float = 1e-12, tol: float = 1e-10):
        self.loop = loop
        self.environment = environment
        self.obstacles = Obstacles.of(environment)
        self.step = float(step)
        self.kw = dict(pairs=pairs, floor=floor, pair_floor=pair_floor, tol=tol)
        n = loop.n
        self._s0 = np.zeros((1, 2 * n, 2 * n))
        self._p0 = np.zeros((1, n, n))

    def _distances(self, states: np.ndarray) -> np.ndarray:
        flat = states.reshape(-1, 2)
        if not self.obstacles.L:
            return np.zeros(states.shape[:-1] + (0,))
        d = segment_obstacle_distances(self.environment, flat, flat, cap=0.25, free=True)
        return d.reshape(states.shape[:-1] + (self.obstacles.L,))

    def record(self, waypoints) -> PathRecord:
        """The states, beliefs and bound of one path, step by step."""
        w = np.asarray(waypoints, dtype=float)
        states = path_states(w, self.step)
        T = len(states) - 1
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        vstep = np.concatenate([[0], np.cumsum(segment_steps(seg, self.step))])
        m0 = initial_masses(self.obstacles, states[:1], np.zeros((1, 2, 2)))
        ext = extend(self.loop, self.obstacles, self._s0, self._p0, m0, states[None], np.array([T]),
                     self._distances(states[None, 1:]), horizon=np.array([T]), offset=np.array([0]),
                     record=True, **self.kw)
        S, P, M = ext.history
        risk = np.concatenate([[m0.hi.sum()], m0.hi.sum() + np.cumsum(ext.step_risk[0])])
        return PathRecord(w, states, vstep, S[0], P[0], StepMasses(M.p[0], M.err[0], M.hi[0]), risk)

    def bounds(self, rec: PathRecord, candidates: list):
        """The bound of each candidate path.

        Parameters
        ----------
        rec : PathRecord
            The current path.
        candidates : list of (waypoints, i)
            A new path (k, 2) that shares the current one's waypoints 0..i.

        Returns
        -------
        bounds : ndarray, shape (len(candidates),)
        adopt : callable(k) -> PathRecord
            The record of candidate k (its kept steps from ``rec``, the rest
            from this evaluation).
        """
        K = len(self.loop.F_to_go)
        starts, suffixes, horizons = [], [], []
        for w, i in candidates:
            suf = path_states(np.asarray(w)[i:], self.step)
            t_i = int(rec.vertex_step[i])
            T_new = t_i + len(suf) - 1
            if t_i > min(rec.T, T_new) - K:  # too near an end: the gains of the kept steps change
                suf = path_states(np.asarray(w), self.step)
                t_i = 0
            starts.append(t_i)
            suffixes.append(suf)
            horizons.append(t_i + len(suf) - 1)
        counts = np.array([len(s) - 1 for s in suffixes])
        kmax = int(counts.max())
        states = np.empty((len(suffixes), kmax + 1, 2))
        for b, s in enumerate(suffixes):
            states[b, : len(s)] = s
            states[b, len(s) :] = s[-1]
        t0 = np.array(starts)
        ext = extend(self.loop, self.obstacles, rec.sigma[t0], rec.prior[t0], rec.masses.take(t0), states, counts,
                     self._distances(states[:, 1:]), horizon=np.array(horizons), offset=t0, record=True, **self.kw)
        out = rec.risk[t0] + ext.s1 - ext.s2 if self.kw["pairs"] else rec.risk[t0] + ext.s1

        def adopt(k: int) -> PathRecord:
            w = np.asarray(candidates[k][0], dtype=float)
            t_i, c = int(t0[k]), int(counts[k])
            S, P, M = ext.history
            seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
            return PathRecord(
                waypoints=w,
                states=np.concatenate([rec.states[:t_i], states[k, : c + 1]]),
                vertex_step=np.concatenate([[0], np.cumsum(segment_steps(seg, self.step))]),
                sigma=np.concatenate([rec.sigma[:t_i], S[k, : c + 1]]),
                prior=np.concatenate([rec.prior[:t_i], P[k, : c + 1]]),
                masses=StepMasses(*(np.concatenate([a[:t_i], b[k, : c + 1]]) for a, b in
                                    ((rec.masses.p, M.p), (rec.masses.err, M.err), (rec.masses.hi, M.hi)))),
                risk=np.concatenate([rec.risk[: t_i + 1], rec.risk[t_i] + np.cumsum(ext.step_risk[k, :c])]),
            )

        return out, adopt


_TURNS = np.array([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in (0.0, np.pi / 3, -np.pi / 3)])


def _candidates(w: np.ndarray, environment: Environment, rng: np.random.Generator, shortcuts: int, delta: float) -> list:
    """Vertex removals, vertex moves by ``delta`` that shorten the path (along
    minus the gradient of its length at the vertex, and 60 degrees either side),
    and random partial shortcuts of the polyline ``w`` whose new segments miss
    the obstacles and stay in the workspace: a list of (new waypoints, kept vertex)."""
    out = []
    m = len(w) - 1
    if m >= 2:
        i = np.arange(1, m)
        free = environment.segments_free(w[i - 1], w[i + 1])
        out += [(np.delete(w, k, axis=0), k - 1) for k, ok in zip(i.tolist(), free.tolist()) if ok]
        if delta > 0:
            # d length / d w_i = (w_i - w_{i-1}) / |.| - (w_{i+1} - w_i) / |.|
            u0 = w[i] - w[i - 1]
            u1 = w[i + 1] - w[i]
            grad = u0 / np.linalg.norm(u0, axis=1)[:, None] - u1 / np.linalg.norm(u1, axis=1)[:, None]
            gn = np.linalg.norm(grad, axis=1)
            i, grad = i[gn > 1e-12], -grad[gn > 1e-12] / gn[gn > 1e-12, None]
            k = np.repeat(i, len(_TURNS))
            q = w[k] + delta * np.einsum("tab,nb->nta", _TURNS, grad).reshape(-1, 2)
            ok = (environment.in_workspace(q) & ~environment.in_collision(q)
                  & environment.segments_free(w[k - 1], q) & environment.segments_free(q, w[k + 1]))
            for kk, qq in zip(k[ok].tolist(), q[ok]):
                new = w.copy()
                new[kk] = qq
                out.append((new, kk - 1))
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if m >= 2 and shortcuts:
        s = np.sort(rng.uniform(0, cum[-1], (shortcuts, 2)), axis=1)
        a = np.clip(np.searchsorted(cum, s[:, 0], side="right") - 1, 0, m - 1)
        b = np.clip(np.searchsorted(cum, s[:, 1], side="right") - 1, 0, m - 1)
        ok = b > a
        a, b, s = a[ok], b[ok], s[ok]
        P = w[a] + ((s[:, 0] - cum[a]) / seg[a])[:, None] * (w[a + 1] - w[a])
        Q = w[b] + ((s[:, 1] - cum[b]) / seg[b])[:, None] * (w[b + 1] - w[b])
        free = environment.segments_free(P, Q) if len(P) else np.zeros(0, dtype=bool)
        for k in np.flatnonzero(free):
            new = np.concatenate([w[: a[k] + 1], P[k : k + 1], Q[k : k + 1], w[b[k] + 1 :]])
            out.append((new, int(a[k])))
    return out


def smooth(
    waypoints,
    evaluator: PathEvaluator,
    budget: float,
    rng=None,
    rounds: int = 12,
    shortcuts: int = 4,
    delta: float = 0.01,
    min_delta: float = 0.0025,
) -> tuple[np.ndarray, list]:
    """Shortcut a path while its bound stays at most ``budget``.

    Parameters
    ----------
    waypoints : array_like, shape (k, 2)
        A path whose segments miss the obstacles.
    evaluator : PathEvaluator
    budget : float
    rng : None, int or numpy.random.Generator
        Draws the partial shortcuts.
    rounds : int
        At most this many shortcuts are taken.
    shortcuts : int
        Random partial shortcuts tried per round, besides every vertex removal.
    delta, min_delta : float
        Each round also tries every interior vertex moved by ``delta`` in three
        directions that shorten the path (a pattern search); ``delta`` halves
        after a round that finds nothing, and the search stops below ``min_delta``.

    Returns
    -------
    waypoints : ndarray, shape (k', 2)
        No longer than the input, every segment free, bound <= budget (as
        computed by ``evaluator``).
    history : list of ndarray
        The paths taken, the input first (to fall back on if a final check fails).
    """
    rng = np.random.default_rng(rng)
    w = np.asarray(waypoints, dtype=float)
    rec = evaluator.record(w)
    history = [w]
    taken = 0
    while taken < rounds and delta >= min_delta:
        cands = _candidates(w, evaluator.environment, rng, shortcuts, delta)
        best = None
        if cands:
            risk, adopt = evaluator.bounds(rec, cands)
            gain = path_length(w) - np.array([path_length(c) for c, _ in cands])
            ok = (risk <= budget) & (gain > 1e-9)
            if ok.any():
                best = int(np.flatnonzero(ok)[np.argmax(gain[ok])])
        if best is None:
            delta *= 0.5
            continue
        w = cands[best][0]
        rec = adopt(best)
        history.append(w)
        taken += 1
    return w, history
