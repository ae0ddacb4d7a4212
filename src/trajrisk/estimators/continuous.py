"""Monte Carlo of the continuous-time collision event: the reference for continuous-time bounds.

Brownian paths (the ground robot). The instants are simulated from the
closed-loop chain; inside each step the path is a Brownian bridge between
them (:mod:`trajrisk.intra_step`), refined by recursive midpoint sampling:
the midpoint of a bridge over a sub-interval of length l with ends a and b is
exactly N((a + b)/2, (l/4) W_t), and the two halves are independent bridges
given it. A sub-interval is refined while its bridge could touch an obstacle
(the upper bound q_up of :func:`trajrisk.continuous.bridge.touch_bounds`
above ``eps``), down to ``depth`` levels (2^depth sub-intervals per step
near obstacles). At the last level each remaining sub-interval is decided by
one uniform U: a hit for the upper estimate if U < q_up, for the lower one if
U < q_low. Given the sampled points the sub-bridges are independent and
q_low <= P(touch) <= q_up, so the two estimates bracket the continuous-time
risk in expectation, up to the sub-intervals dropped with q_up <= eps (their
sum is added to the interval's upper end). The same paths give the estimates
at every depth 0..``depth`` (depth 0 decides each whole step by its ends).

Smooth paths (the continuous-time double integrator): the closed loop is
simulated on 2^depth points per step (:func:`trajrisk.continuous.refine`)
and checked at every point; the same paths give every coarser grid. A grid
check is a lower estimate; for a differentiable path its deficit shrinks
quickly with the grid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..continuous.bridge import Polygons, touch_bounds
from ..continuous.refine import refine, require_intra_step
from ..continuous.lattice import _screen_bound
from .collision import Collision
from .estimate import Estimate, wilson_interval

__all__ = ["continuous_monte_carlo", "DepthTable", "step_event_monte_carlo", "StepEventTable"]


@dataclass(frozen=True)
class DepthTable:
    """Estimates of the continuous-time risk at each refinement depth, from the same paths.

    Attributes
    ----------
    depths : ndarray of int, shape (D+1,)
    hits_low, hits_up : ndarray of int, shape (D+1,)
        Collided paths under the lower and the upper leaf rule (equal for smooth paths).
    samples : int
    skipped : float
        Bound on the probability lost by dropping sub-intervals with q_up <= eps.
    seconds : float
    """

    depths: np.ndarray
    hits_low: np.ndarray
    hits_up: np.ndarray
    samples: int
    skipped: float
    seconds: float

    def value(self, d: int = -1) -> float:
        """The estimate at depth index d: the midpoint of the two rules."""
        return float(0.5 * (self.hits_low[d] + self.hits_up[d]) / self.samples)

    def std_error(self, d: int = -1) -> float:
        v = self.value(d)
        return math.sqrt(v * (1 - v) / self.samples)

    def estimate(self, d: int = -1) -> Estimate:
        """The :class:`Estimate` at depth index d: value the midpoint, the
        95 % interval from the lower rule's lower end to the upper rule's upper end."""
        lo, _ = wilson_interval(int(self.hits_low[d]), self.samples)
        _, hi = wilson_interval(int(self.hits_up[d]), self.samples)
        return Estimate(value=self.value(d), ci95=(float(lo), float(min(1.0, hi + self.skipped))), samples=self.samples,
                        hits=int(self.hits_up[d]), seconds=self.seconds, std_error=self.std_error(d),
                        method="continuous_monte_carlo")


def _bridge_touches(a, b, obs, polys, L, depth, eps, rng):
    """Recursive midpoint refinement of k bridges of one step (module notes).

    a, b (k, 2) their ends; ``polys`` the :class:`Polygons` of each level's
    sub-interval length; L the Cholesky factor of the step's W. Returns
    (grid (D+1, k): a sampled point of level d in an obstacle; leaf_up,
    leaf_lo (D+1, k): the leaf rules at depth d; skipped: the sum of the
    dropped q_up)."""
    k = a.shape[0]
    grid = np.zeros((depth + 1, k), bool)
    leaf_up = np.zeros((depth + 1, k), bool)
    leaf_lo = np.zeros((depth + 1, k), bool)
    skipped = 0.0
    idx = np.arange(k)
    for d in range(depth + 1):
        if idx.size == 0:
            break
        length = 0.5**d
        ql, qu = touch_bounds(a, b, polys[d])
        u = rng.random(idx.size)
        np.logical_or.at(leaf_up[d], idx, u < qu)
        np.logical_or.at(leaf_lo[d], idx, u < ql)
        if d == depth:
            break
        keep = qu > eps
        skipped += float(qu[~keep].sum())
        idx, a, b = idx[keep], a[keep], b[keep]
        mid = 0.5 * (a + b) + math.sqrt(length / 4) * rng.standard_normal(a.shape) @ L.T
        hit = np.zeros(idx.size, bool)
        for ob in obs:
            hit |= (mid @ np.asarray(ob.A).T - np.asarray(ob.b)).min(axis=1) >= 0
        np.logical_or.at(grid[d + 1], idx, hit)
        live = ~hit
        idx = np.concatenate([idx[live], idx[live]])
        a, b = np.concatenate([a[live], mid[live]]), np.concatenate([mid[live], b[live]])
    return grid, leaf_up, leaf_lo, skipped


def _instants(dist, env, n, rng):
    """Positions (n, T+1, 2) of n simulated paths and which lie in an obstacle (n, T+1)."""
    P = dist.position_map
    pos = np.empty((n, dist.T + 1, dist.dim))
    for t, x in dist.simulate(n, rng):
        pos[:, t] = (P @ x).T + dist.mean[t]
    inside = np.zeros((n, dist.T + 1), bool)
    for ob in env.obstacles:
        inside |= (pos @ np.asarray(ob.A).T - np.asarray(ob.b)).min(axis=-1) >= 0
    return pos, inside


def _chunk_brownian(dist, loop, env, n, depth, eps, rng, active, polys):
    """Hits (D+1, n) under the two leaf rules and the skipped mass, for n paths."""
    pos, inside = _instants(dist, env, n, rng)
    inst = inside.any(axis=1)
    obstacles = list(env.obstacles)
    D = depth
    grid = np.zeros((D + 1, n), bool)  # a sampled point of level <= d (d >= 1) in an obstacle
    leaf_up = np.zeros((D + 1, n), bool)
    leaf_lo = np.zeros((D + 1, n), bool)
    skipped = 0.0
    W = loop.law.bridge_cov
    for t in range(dist.T):
        if not active[t]:
            continue
        obs = [obstacles[i] for i in active[t]]
        idx = np.flatnonzero(~inst)  # paths that collide at an instant need no refinement
        g, lu, ll, sk = _bridge_touches(pos[idx, t], pos[idx, t + 1], obs, polys[t], np.linalg.cholesky(W[t]), D, eps, rng)
        grid[:, idx] |= g
        leaf_up[:, idx] |= lu
        leaf_lo[:, idx] |= ll
        skipped += sk
    grid = np.logical_or.accumulate(grid, axis=0)
    up = inst | grid | leaf_up
    lo = inst | grid | leaf_lo
    return up.sum(axis=1), lo.sum(axis=1), skipped


def _chunk_smooth(refined, coll, K, depth, n, rng):
    """Hits (D+1,) of grid checks at 2^d points per step, for n paths."""
    D = depth
    hits = np.zeros((D + 1, n), bool)
    stride = [K >> d for d in range(D + 1)]  # a point j is on the grid of depth d if j % stride == 0
    for j, x in refined.distribution.simulate(n, rng):
        inside = coll.any(x, j)
        if inside.any():
            for d in range(D + 1):
                if j % stride[d] == 0:
                    hits[d] |= inside
    return hits.sum(axis=1)


def _active_obstacles(distribution, loop, environment, depth):
    """Per step the obstacles its bridge could touch (a rigorous screen at
    1e-12), their :class:`Polygons` at every level, and the screened mass."""
    m, X, W = distribution.mean, distribution.marginal_cov, loop.law.bridge_cov
    active, skipped = [], 0.0
    for t in range(distribution.T):
        sd = np.sqrt(max(np.linalg.eigvalsh(X[t : t + 2]).max(), 0.0))
        R = 9.0 * (sd + np.sqrt(np.linalg.eigvalsh(W[t]).max()))
        keep = []
        for i, ob in enumerate(environment.obstacles):
            bound = _screen_bound(m[t : t + 2], X[t : t + 2], ob, W[t], R)
            if bound < 1e-12:
                skipped += bound
            else:
                keep.append(i)
        active.append(keep)
    polys = [[Polygons([environment.obstacles[i] for i in a], 0.5**d * W[t]) for d in range(depth + 1)] if a else None
             for t, a in enumerate(active)]
    return active, polys, skipped


def continuous_monte_carlo(distribution, environment, samples: int = 100_000, depth: int | None = None, rng=None,
                           chunk: int = 10_000, progress: Callable[[int, int], None] | None = None,
                           eps: float = 1e-7) -> DepthTable:
    """Monte Carlo of the collision of the continuous path at any time in [0, T] (module notes).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        With an intra-step law (``distribution.intra_step``).
    environment : Environment
        2D obstacles for Brownian paths; any dimension for smooth ones.
    samples : int
    depth : int, optional
        Refinement levels: 2^depth sub-intervals per step (default 8 for
        Brownian paths, 5 for smooth ones).
    rng : None, int or numpy.random.Generator
    chunk : int
        Paths simulated at once.
    progress : callable(done, total), optional
    eps : float
        Brownian paths: sub-intervals with q_up <= eps are not refined further.

    Returns
    -------
    DepthTable
        Its :meth:`~DepthTable.estimate` is the estimate at the finest depth.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples <= 0:
        raise ValueError(f"samples: must be a positive integer, got {samples!r}")
    loop = require_intra_step(distribution)
    brownian = loop.law.path == "brownian"
    if depth is None:
        depth = 8 if brownian else 5
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or not 0 <= depth <= 16:
        raise ValueError(f"depth: expected an integer in [0, 16], got {depth!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    samples = int(samples)
    up = np.zeros(depth + 1, np.int64)
    lo = np.zeros(depth + 1, np.int64)
    skipped = 0.0
    if brownian:
        if environment.dim != 2:
            raise ValueError(f"environment: the continuous-time Monte Carlo of Brownian paths is 2D, got dimension {environment.dim}")
        active, polys, skipped = _active_obstacles(distribution, loop, environment, depth)
    else:
        K = 2**depth
        refined = refine(distribution, K)
        coll = Collision(environment, refined.distribution.position_map, refined.distribution.mean,
                         refined.distribution.state_cov, screen=1e-14)
        skipped = coll.skipped
    done = 0
    while done < samples:
        n = min(int(chunk), samples - done)
        if brownian:
            u, l_, s = _chunk_brownian(distribution, loop, environment, n, depth, eps, rng, active, polys)
            up += u
            lo += l_
            skipped += s / samples
        else:
            h = _chunk_smooth(refined, coll, K, depth, n, rng)
            up += h
            lo += h
        done += n
        if progress is not None:
            progress(done, samples)
    return DepthTable(np.arange(depth + 1), lo, up, samples, float(skipped), time.perf_counter() - t0)


@dataclass(frozen=True)
class StepEventTable:
    """Monte Carlo of the step events S_t themselves (Brownian paths).

    S_t = {the path touches an obstacle during step t, [t, t+1]}, decided as
    in :func:`continuous_monte_carlo` at the finest depth, for every path
    and step (not only until the path's first collision). It says what the
    registry's bounds on the S_t are worth with *exact* P(S_t) and
    P(S_{t-1} and S_t), apart from the error of bounding them
    (:func:`trajrisk.continuous.step_event_probabilities`): the chain bound
    of the exact step probabilities is the mean of the per-path count
    sum_t 1[S_t] - sum_t 1[S_{t-1} and S_t] (>= 1[union], so its mean is
    an upper bound of the risk), estimated with its standard error.

    Attributes
    ----------
    p_step : ndarray, shape (T,)
        Estimates of P(S_t).
    p_consecutive : ndarray, shape (T-1,)
        Estimates of P(S_{t-1} and S_t), t = 1..T-1.
    union, boole, chain : tuple of float
        (estimate, standard error) of P(union S_t) (the continuous-time
        risk), of sum_t P(S_t) and of the chain bound on the S_t.
    samples : int
    seconds : float
    """

    p_step: np.ndarray
    p_consecutive: np.ndarray
    union: tuple
    boole: tuple
    chain: tuple
    samples: int
    seconds: float

    def ratios(self) -> dict:
        """Boole's and the chain bound's values over the risk (NaN at zero risk)."""
        u = self.union[0]
        return {"boole": self.boole[0] / u if u > 0 else math.nan, "chain": self.chain[0] / u if u > 0 else math.nan}


def step_event_monte_carlo(distribution, environment, samples: int = 100_000, depth: int = 8, rng=None,
                           chunk: int = 10_000, progress: Callable[[int, int], None] | None = None,
                           eps: float = 1e-9) -> StepEventTable:
    """Monte Carlo of the step events S_t of a Brownian path (:class:`StepEventTable`).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        With a Brownian intra-step law, 2D.
    environment : Environment
    samples, depth, rng, chunk, progress, eps
        As in :func:`continuous_monte_carlo` (each step refined to ``depth``
        levels for every path; the leaf of a sub-interval is a hit if
        U < (q_low + q_up) / 2).

    Returns
    -------
    StepEventTable
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples <= 1:
        raise ValueError(f"samples: must be an integer > 1, got {samples!r}")
    if isinstance(depth, bool) or not isinstance(depth, (int, np.integer)) or not 0 <= depth <= 16:
        raise ValueError(f"depth: expected an integer in [0, 16], got {depth!r}")
    loop = require_intra_step(distribution)
    if loop.law.path != "brownian" or environment.dim != 2:
        raise ValueError("distribution: step events are estimated for Brownian paths in 2D")
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    T = distribution.T
    active, polys, _ = _active_obstacles(distribution, loop, environment, depth)
    obstacles = list(environment.obstacles)
    W = loop.law.bridge_cov
    n_step = np.zeros(T)
    n_pair = np.zeros(max(T - 1, 0))
    sums = np.zeros((3, 2))  # union, boole count, chain count: sum and sum of squares
    done = 0
    while done < samples:
        n = min(int(chunk), samples - done)
        pos, inside = _instants(distribution, environment, n, rng)
        S = inside[:, :-1] | inside[:, 1:]
        for t in range(T):
            if not active[t]:
                continue
            idx = np.flatnonzero(~S[:, t])
            obs = [obstacles[i] for i in active[t]]
            g, lu, ll, _ = _bridge_touches(pos[idx, t], pos[idx, t + 1], obs, polys[t], np.linalg.cholesky(W[t]), depth, eps, rng)
            # one uniform decided both leaf rules; a hit for the midpoint rule with probability 1/2 where they differ
            leaf = ll[depth] | (lu[depth] & (rng.random(idx.size) < 0.5))
            S[idx, t] = g.any(axis=0) | leaf
        both = S[:, 1:] & S[:, :-1]
        n_step += S.sum(axis=0)
        n_pair += both.sum(axis=0)
        for row, x in enumerate((S.any(axis=1), S.sum(axis=1), S.sum(axis=1) - both.sum(axis=1))):
            x = x.astype(float)
            sums[row] += (x.sum(), (x * x).sum())
        done += n
        if progress is not None:
            progress(done, samples)

    def mean_se(row):
        m = sums[row, 0] / samples
        var = max(sums[row, 1] / samples - m * m, 0.0) * samples / (samples - 1)
        return float(m), float(math.sqrt(var / samples))

    return StepEventTable(n_step / samples, n_pair / samples, mean_se(0), mean_se(1), mean_se(2), int(samples),
                          time.perf_counter() - t0)
