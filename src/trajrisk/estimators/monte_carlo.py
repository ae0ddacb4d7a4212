"""Naive Monte Carlo estimate of the end-to-end collision probability.

Trajectories are simulated step by step from the Gauss-Markov chain of the
augmented state (:meth:`trajrisk.distribution.TrajectoryDistribution.simulate`,
paper Sec. III.B), over chunks of samples; collisions are checked at every
step with one fused matrix product over all obstacles' half-spaces
(:class:`~trajrisk.estimators.collision.Collision`), so whole trajectories
are never stored. The estimate is the fraction of trajectories with some
position in some obstacle, P(union_t E_t), with a Wilson or Clopper-Pearson
interval.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Literal

import numpy as np

from .collision import Collision
from .estimate import Estimate, clopper_pearson_interval, wilson_interval

__all__ = ["monte_carlo"]


def _default_chunk(N: int, M: int) -> int:
    # ~ (4 N + 2 M + 4) doubles of working memory per sample; aim at ~ 2 MB
    # per chunk: the buffers stay in cache and are reused across steps
    # (measured: larger chunks are slower), and the total is far below the
    # 500 MB budget.
    per = 8 * (4 * N + 2 * M + 4)
    return int(min(1 << 13, max(512, (2 << 20) // per)))


def _simulate_chunk(distribution, n, rng, coll) -> int:
    """Number of collided trajectories among n simulated ones."""
    hit = None
    for t, x in distribution.simulate(n, rng):
        hit = coll.any(x, t, out=hit)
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
    P = np.asarray(distribution.position_map, float)
    N = P.shape[1]
    coll = Collision(environment, P, np.asarray(distribution.mean, float), distribution.state_cov, screen=float(screen))
    if chunk is None:
        chunk = _default_chunk(N, max((s[0].shape[0] for s in coll.steps if s is not None), default=0))
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk <= 0:
        raise ValueError(f"chunk: must be a positive integer, got {chunk!r}")
    samples = int(samples)
    hits = 0
    done = 0
    while done < samples:
        n = min(int(chunk), samples - done)
        hits += _simulate_chunk(distribution, n, rng, coll)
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
