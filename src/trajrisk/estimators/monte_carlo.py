"""Naive Monte Carlo estimate of the end-to-end collision probability.

Trajectories are simulated step by step from the Gauss-Markov chain of the
augmented state, xbar_{t+1} = Abar_t xbar_t + L_t z_t with L_t L_t^T = Wbar_t
(paper, Sec. III.B), over chunks of samples; collisions are checked at every
step with one fused matrix product over all obstacles' half-spaces, so whole
trajectories are never stored. The estimate is the fraction of trajectories
with some position in some obstacle, P(union_t E_t), with a Wilson or
Clopper-Pearson interval.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
from scipy.special import betaincinv, ndtr, ndtri

from trajrisk.distribution import psd_factor as _psd_factor

__all__ = ["Estimate", "monte_carlo", "wilson_interval", "clopper_pearson_interval"]



@dataclass(frozen=True)
class Estimate:
    """A stochastic estimate of P(union_t E_t).

    Attributes
    ----------
    value : float
        The point estimate.
    ci95 : tuple of float
        A 95 % confidence interval (low, high), within [0, 1].
    samples : int
        Number of trajectories simulated.
    hits : int
        Trajectories that collided (for importance sampling: samples with a
        non-zero weight).
    seconds : float
        Wall time.
    std_error : float
        Estimated standard error of ``value``.
    method : str
        ``'monte_carlo'`` or the name of the estimator.
    """

    value: float
    ci95: tuple[float, float]
    samples: int
    hits: int
    seconds: float
    std_error: float
    method: str = "monte_carlo"

    def to_dict(self) -> dict:
        """Plain-JSON form."""
        return {
            "value": self.value,
            "ci95": [self.ci95[0], self.ci95[1]],
            "samples": self.samples,
            "hits": self.hits,
            "seconds": self.seconds,
            "std_error": self.std_error,
            "method": self.method,
        }


# --------------------------------------------------------------------------- intervals
def wilson_interval(hits, n, level: float = 0.95):
    """Wilson score interval for a binomial proportion (Wilson 1927).

    Parameters
    ----------
    hits : int or ndarray of int
    n : int or ndarray of int
        Number of trials (> 0).
    level : float
        Confidence level.

    Returns
    -------
    low, high : float or ndarray
        Same shape as the broadcast of ``hits`` and ``n``.
    """
    k = np.asarray(hits, float)
    n = np.asarray(n, float)
    z = float(ndtri(0.5 + level / 2))
    ph = k / n
    z2n = z * z / n
    denom = 1.0 + z2n
    center = (ph + z2n / 2) / denom
    half = z / denom * np.sqrt(ph * (1 - ph) / n + z2n / (4 * n))
    low = np.where(k <= 0, 0.0, np.clip(center - half, 0.0, 1.0))
    high = np.where(k >= n, 1.0, np.clip(center + half, 0.0, 1.0))
    if low.ndim == 0:
        return float(low), float(high)
    return low, high


def clopper_pearson_interval(hits, n, level: float = 0.95):
    """Exact (conservative) Clopper-Pearson interval (Clopper and Pearson 1934).

    Parameters
    ----------
    hits : int or ndarray of int
    n : int or ndarray of int
    level : float

    Returns
    -------
    low, high : float or ndarray
    """
    k = np.asarray(hits, float)
    n = np.asarray(n, float)
    a = (1 - level) / 2
    with np.errstate(invalid="ignore"):
        # beta quantiles by the inverse regularized incomplete beta function
        # (scipy.stats.beta.ppf computes the same; scipy.stats costs 0.3 s to import)
        low = np.where(k <= 0, 0.0, betaincinv(k, n - k + 1, a))
        high = np.where(k >= n, 1.0, betaincinv(k + 1, n - k, 1 - a))
    if low.ndim == 0:
        return float(low), float(high)
    return low, high


# --------------------------------------------------------------------------- chain helpers
def _chain(distribution):
    """(transition (T,N,N), noise factors (T,N,r), initial factor (N,r0),
    position_map (d,N), mean (T+1,d)) of a TrajectoryDistribution."""
    A = np.asarray(distribution.transition, float)
    P = np.asarray(distribution.position_map, float)
    mean = np.asarray(distribution.mean, float)
    S0 = np.asarray(distribution.state_cov[0], float)
    W = np.asarray(distribution.noise_cov, float)
    L = _psd_factor(W) if W.shape[0] else np.zeros((0, P.shape[1], 0))
    L0 = _psd_factor(S0) if np.any(S0) else np.zeros((P.shape[1], 0))
    return A, L, L0, P, mean


class _Collision:
    """Fused collision test of chain states against all obstacles.

    For step t and deviation states x (k, N), the facet slacks are
    ``x @ G_t + c_t`` with G_t = P^T A^T and c_t = A m_t - b over the facets
    (rows of A) of the obstacles checked at step t; a state collides when
    every slack of some obstacle is >= 0 (the closed polytope, as in
    :meth:`Polytope.contains`).

    Screening: obstacle l is not checked at step t when a half-space containing
    it has probability below ``screen`` under N(m_t, X_t), i.e.
    min over its facets of Phi((a^T m_t - b) / sqrt(a^T X_t a)) < screen; the
    sum of these bounds, ``skipped``, bounds the probability that screening
    changes any trajectory's outcome.
    """

    def __init__(self, environment, position_map: np.ndarray, mean: np.ndarray, state_cov=None, screen: float = 0.0):
        obs = list(environment.obstacles)
        T1 = mean.shape[0]
        N = position_map.shape[1]
        self.L = len(obs)
        self.skipped = 0.0
        self.steps = []  # per step: None or (G_t (M_t, N), c_t (M_t,), starts, obstacle ids, equal-size m or 0)
        if self.L == 0:
            self.steps = [None] * T1
            return
        As = [np.asarray(o.A, float) for o in obs]
        bs = [np.asarray(o.b, float) for o in obs]
        A = np.vstack(As)  # (M, d)
        b = np.concatenate(bs)
        sizes = np.array([len(x) for x in bs])
        owner = np.repeat(np.arange(self.L), sizes)
        G = position_map.T @ A.T  # (N, M)
        c = mean @ A.T - b  # (T+1, M)
        active = np.ones((T1, self.L), bool)
        if screen > 0 and state_cov is not None:
            X = position_map @ np.asarray(state_cov, float) @ position_map.T  # (T+1, d, d)
            var = np.einsum("md,tde,me->tm", A, X, A)
            sd = np.sqrt(np.clip(var, 0.0, None))
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(sd > 0, c / sd, np.where(c >= 0, np.inf, -np.inf))
            facet_bound = ndtr(z)  # P(a^T x >= b), (T+1, M)
            ob_bound = np.full((T1, self.L), np.inf)
            np.minimum.at(ob_bound.T, owner, facet_bound.T)
            active = ob_bound >= screen
            self.skipped = float(np.where(active, 0.0, ob_bound).sum())
        for t in range(T1):
            ids = np.flatnonzero(active[t])
            if ids.size == 0:
                self.steps.append(None)
                continue
            cols = np.flatnonzero(np.isin(owner, ids))
            sz = sizes[ids]
            starts = np.concatenate([[0], np.cumsum(sz)[:-1]]).astype(np.intp)
            m = int(sz[0]) if np.all(sz == sz[0]) else 0
            self.steps.append((np.ascontiguousarray(G[:, cols].T), c[t, cols].copy(), starts, ids, m))
        self.N = N

    def per_obstacle(self, xT: np.ndarray, t: int) -> np.ndarray:
        """Bool (L, k): state k (column k of ``xT``, shape (N, k)) is in
        obstacle l at step t (screened obstacles report False)."""
        out = np.zeros((self.L, xT.shape[1]), bool)
        step = self.steps[t]
        if step is not None:
            G, c, starts, ids, m = step
            out[ids] = self._inside(xT, G, c, starts, ids, m)
        return out

    @staticmethod
    def _inside(xT, G, c, starts, ids, m):
        g = G @ xT  # (M_t, k), rows contiguous
        g += c[:, None]
        if m:
            return g.reshape(ids.size, m, g.shape[1]).min(axis=1) >= 0.0
        # (reduceat along axis 0 is slow: reduce each obstacle's rows)
        ends = np.append(starts[1:], g.shape[0])
        out = np.empty((ids.size, g.shape[1]), bool)
        for j, (a, b) in enumerate(zip(starts, ends)):
            np.greater_equal(g[a:b].min(axis=0), 0.0, out=out[j])
        return out

    def any(self, xT: np.ndarray, t: int, out: np.ndarray | None = None) -> np.ndarray:
        """Bool (k,): state k (column k of ``xT``, shape (N, k)) is in some
        obstacle at step t; or'ed into ``out`` when given."""
        if out is None:
            out = np.zeros(xT.shape[1], bool)
        step = self.steps[t]
        if step is not None:
            out |= self._inside(xT, *step).any(axis=0)
        return out


def _default_chunk(N: int, M: int) -> int:
    # ~ (4 N + 2 M + 4) doubles of working memory per sample; aim at ~ 2 MB
    # per chunk: the buffers stay in cache and are reused across steps
    # (measured: larger chunks are slower), and the total is far below the
    # 500 MB budget.
    per = 8 * (4 * N + 2 * M + 4)
    return int(min(1 << 13, max(512, (2 << 20) // per)))


def _simulate_chunk(n, rng, A, L, L0, coll, T, N):
    """Number of collided trajectories among n simulated ones.

    States are stored transposed, (N, n), so that the small matrix products
    and the per-obstacle reductions run over contiguous rows; the work arrays
    are allocated once and reused across the T steps.
    """
    x = np.zeros((N, n))
    xn = np.empty((N, n))
    tmp = np.empty((N, n))
    r = L.shape[2] if T else 0
    z = np.empty((r, n))
    if L0.shape[1]:
        np.matmul(L0, rng.standard_normal((L0.shape[1], n)), out=x)
    hit = coll.any(x, 0)
    for t in range(T):
        np.matmul(A[t], x, out=xn)
        if r:
            rng.standard_normal(out=z)
            np.matmul(L[t], z, out=tmp)
            xn += tmp
        x, xn = xn, x
        coll.any(x, t + 1, out=hit)
    return int(np.count_nonzero(hit))


def monte_carlo(
    distribution,
    environment,
    samples: int = 100_000,
    rng=None,
    chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    interval: Literal["wilson", "clopper-pearson"] = "wilson",
    screen: float = 1e-20,
) -> Estimate:
    """Naive Monte Carlo estimate of P(union_t E_t).

    Simulates the augmented Gauss-Markov chain step by step over chunks of
    trajectories and records whether each collides at some step; memory is
    O(chunk (N + M)) whatever T (M = total number of obstacle facets).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        Uses ``mean`` (T+1, d), ``transition`` (T, N, N), ``noise_cov``
        (T, N, N), ``state_cov[0]`` (N, N) and ``position_map`` (d, N).
    environment : Environment
        Its obstacles (closed polytopes) define the events E_t.
    samples : int
        Number of trajectories.
    rng : None, int or numpy.random.Generator
        Passed to ``np.random.default_rng``.
    chunk : int, optional
        Trajectories simulated at once (default: about 2 MB of work arrays, kept in cache).
    progress : callable(done, total), optional
        Called after each chunk with the number of trajectories done.
    interval : {'wilson', 'clopper-pearson'}
        The 95 % interval.
    screen : float
        Skip checking obstacle l at step t when a half-space containing it has
        probability below ``screen`` (default 1e-20; 0 checks everything).
        The skipped bounds sum to ``s`` >= P(screening changes the outcome of
        a trajectory); ``s`` is added to the interval's upper end, so the
        interval stays valid.

    Returns
    -------
    Estimate
        ``value = hits / samples``, ``std_error = sqrt(v (1 - v) / samples)``.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples <= 0:
        raise ValueError(f"samples: must be a positive integer, got {samples!r}")
    if interval not in ("wilson", "clopper-pearson"):
        raise ValueError(f"interval: expected 'wilson' or 'clopper-pearson', got {interval!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    A, L, L0, P, mean = _chain(distribution)
    T = A.shape[0]
    N = P.shape[1]
    coll = _Collision(environment, P, mean, distribution.state_cov, screen=float(screen))
    if chunk is None:
        chunk = _default_chunk(N, max((s[0].shape[0] for s in coll.steps if s is not None), default=0))
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk <= 0:
        raise ValueError(f"chunk: must be a positive integer, got {chunk!r}")
    samples = int(samples)
    hits = 0
    done = 0
    while done < samples:
        n = min(int(chunk), samples - done)
        hits += _simulate_chunk(n, rng, A, L, L0, coll, T, N)
        done += n
        if progress is not None:
            progress(done, samples)
    value = hits / samples
    ci = wilson_interval(hits, samples) if interval == "wilson" else clopper_pearson_interval(hits, samples)
    return Estimate(
        value=value,
        ci95=(float(ci[0]), float(min(1.0, ci[1] + coll.skipped))),
        samples=samples,
        hits=hits,
        seconds=time.perf_counter() - t0,
        std_error=math.sqrt(value * (1 - value) / samples),
        method="monte_carlo",
    )
