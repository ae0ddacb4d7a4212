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

__all__ = ["continuous_monte_carlo", "DepthTable"]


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


def _chunk_brownian(dist, loop, env, n, depth, eps, rng, active, polys):
    """Hits (D+1, n) under the two leaf rules and the skipped mass, for n paths."""
    T = dist.T
    P = dist.position_map
    pos = np.empty((n, T + 1, dist.dim))
    for t, x in dist.simulate(n, rng):
        pos[:, t] = (P @ x).T + dist.mean[t]
    obstacles = list(env.obstacles)
    inst = np.zeros(n, bool)
    for ob in obstacles:
        inst |= ((pos @ np.asarray(ob.A).T - np.asarray(ob.b)).min(axis=-1) >= 0).any(axis=1)
    D = depth
    grid = np.zeros((D + 1, n), bool)  # a sampled point of level <= d (d >= 1) in an obstacle
    leaf_up = np.zeros((D + 1, n), bool)
    leaf_lo = np.zeros((D + 1, n), bool)
    skipped = 0.0
    W = loop.law.bridge_cov
    for t in range(T):
        if not active[t]:
            continue
        obs = [obstacles[i] for i in active[t]]
        idx = np.flatnonzero(~inst)
        a, b = pos[idx, t], pos[idx, t + 1]
        L = np.linalg.cholesky(W[t])
        for d in range(D + 1):
            if idx.size == 0:
                break
            length = 0.5**d
            ql, qu = touch_bounds(a, b, polys[t][d] if polys[t] is not None else Polygons(obs, length * W[t]))
            u = rng.random(idx.size)
            np.logical_or.at(leaf_up[d], idx, u < qu)
            np.logical_or.at(leaf_lo[d], idx, u < ql)
            if d == D:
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
        m, X, W = distribution.mean, distribution.marginal_cov, loop.law.bridge_cov
        active = []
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
