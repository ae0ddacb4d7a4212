"""Mixture importance sampling over the collision events (ALOE).

Owen, Maximov and Chertkov, "Importance sampling the union of rare events
with an application to power systems analysis", Electronic Journal of
Statistics 13 (2019) 231-254 (ALOE: "at least one event").

The events are E_{t,l} = {position at step t in obstacle l}, with known
probabilities p_{t,l}, S1 = sum p_{t,l}. Each sample

1. picks a component (t, l) with probability p_{t,l} / S1;
2. draws the position x_t from N(m_t, X_t) truncated to obstacle l, exactly
   (rejection from a Gaussian truncated to a bounding box of the whitened
   polytope in a rotated frame, see :func:`_truncated_sampler`);
3. draws the augmented state xbar_t given its position part, then the rest of
   the trajectory given xbar_t: forward with the chain
   xbar_{s+1} = Abar_s xbar_s + wbar_s, backward with the RTS-type recursion
   xbar_s | xbar_{s+1} ~ N(J_s xbar_{s+1}, Sigma_s - J_s Sigma_{s+1} J_s^T),
   J_s = Sigma_s Abar_s^T Sigma_{s+1}^+ (the chain is Markov, so this is the
   exact conditional law of the whole trajectory given x_t);
4. has weight S1 / (number of events (s, l) of the mixture that occur).

The mean of the weights is unbiased for P(union E_{t,l}) and its variance is
at most P (S1 - P) / n whatever the overlap of the events (Owen et al.,
Theorem 1). The estimate is exact only as far as the given p_{t,l} are: a
relative error e in them gives a relative bias of at most about e.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np
from scipy.special import log_ndtr, ndtr, ndtri, ndtri_exp

from .._linalg import pinv_psd, psd_eig, psd_factor
from .collision import Collision
from .estimate import Estimate

__all__ = ["importance_sampling"]

_Z95 = float(ndtri(0.975))


# --------------------------------------------------------------------------- truncated normals
def _log_interval_mass(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """log(Phi(hi) - Phi(lo)) elementwise, accurate in both tails."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    upper = lo > 0  # both in the upper tail: use survival functions
    lower = hi < 0
    a = np.where(upper, -hi, np.where(lower, lo, 0.0))
    b = np.where(upper, -lo, np.where(lower, hi, 0.0))
    # in the tails: log(Phi(b) - Phi(a)) with a < b <= 0
    la, lb = log_ndtr(a), log_ndtr(b)
    with np.errstate(divide="ignore"):
        tail = lb + np.log1p(-np.exp(la - lb))
        mid = np.log(np.maximum(ndtr(hi) - ndtr(lo), 0.0))
    return np.where(upper | lower, tail, mid)


def _truncnorm(lo: np.ndarray, hi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF draws of N(0, 1) truncated to [lo, hi] from uniforms u,
    exact up to rounding in either tail (log-space inversion)."""
    lo, hi, u = np.broadcast_arrays(np.asarray(lo, float), np.asarray(hi, float), np.asarray(u, float))
    out = np.empty(u.shape)
    up = lo >= 0
    down = hi <= 0
    mid = ~(up | down)
    if np.any(up):  # Phi(-x) uniform on [Phi(-hi), Phi(-lo)]
        la, lb = log_ndtr(-lo[up]), log_ndtr(-hi[up])
        logS = la + np.log1p(u[up] * np.expm1(lb - la))
        out[up] = -ndtri_exp(logS)
    if np.any(down):  # Phi(x) uniform on [Phi(lo), Phi(hi)]
        la, lb = log_ndtr(hi[down]), log_ndtr(lo[down])
        logF = la + np.log1p(u[down] * np.expm1(lb - la))
        out[down] = ndtri_exp(logF)
    if np.any(mid):
        Fl, Fh = ndtr(lo[mid]), ndtr(hi[mid])
        out[mid] = ndtri(Fl + u[mid] * (Fh - Fl))
    return np.clip(out, lo, hi)


def _frames(a: np.ndarray) -> np.ndarray:
    """Orthonormal matrices (F, d, d) whose first columns are the unit
    vectors a (F, d): Householder reflections taking e_1 to a."""
    F, d = a.shape
    v = a.copy()
    v[:, 0] -= 1.0
    vv = np.einsum("fd,fd->f", v, v)
    H = np.broadcast_to(np.eye(d), (F, d, d)).copy()
    big = vv > 1e-30
    H[big] -= 2.0 * v[big, :, None] * v[big, None, :] / vv[big, None, None]
    return H


class _TruncatedSampler:
    """Exact sampler of N(m, X) truncated to a convex polytope {A y >= b}.

    Whitened, z = Lx^{-1} (y - m) is N(0, I) truncated to the polytope
    {A Lx z >= b - A m} with vertices Lx^{-1}(v - m). The proposal is N(0, I)
    truncated to the bounding box of these vertices in an orthonormal frame R
    (independent truncated normals in the rotated coordinates, sampled
    exactly); proposals outside the polytope are rejected, so accepted draws
    follow the truncated law exactly. The frame is the best (smallest box
    mass) among the axes, each facet normal and each vertex direction; in 2D
    this includes the direction of the polytope's point nearest to the mean,
    so a far, rare obstacle is bounded by its tangent half-plane.
    """

    def __init__(self, mean: np.ndarray, Lx: np.ndarray, obstacle):
        A = np.asarray(obstacle.A, float)
        b = np.asarray(obstacle.b, float)
        V = np.asarray(obstacle.vertices, float)
        d = mean.size
        self.mean, self.Lx = mean, Lx
        self.Aw = A @ Lx
        self.bw = b - A @ mean
        Zv = np.linalg.solve(Lx, (V - mean).T).T  # (k, d)
        normals = self.Aw / np.linalg.norm(self.Aw, axis=1, keepdims=True)
        norms = np.linalg.norm(Zv, axis=1)
        dirs = np.vstack([np.eye(d)[:1], normals, Zv[norms > 0] / norms[norms > 0, None]])
        R = _frames(dirs)  # (F, d, d)
        C = np.einsum("kd,fde->fke", Zv, R)  # vertex coordinates in each frame
        lo, hi = C.min(axis=1), C.max(axis=1)  # (F, d)
        lm = _log_interval_mass(lo, hi).sum(axis=1)
        best = int(np.argmin(lm))
        self.log_box_mass, self.R, self.lo, self.hi = float(lm[best]), R[best], lo[best], hi[best]

    def sample(self, n: int, rng: np.random.Generator, p_hint: float, max_proposals: int = 50_000_000) -> np.ndarray:
        """n exact draws of the position y, shape (n, d)."""
        d = self.mean.size
        out = np.empty((n, d))
        have = 0
        proposed = 0
        box = math.exp(self.log_box_mass) if self.log_box_mass > -745 else 0.0
        acc = min(1.0, p_hint / box) if box > 0 else 1.0
        acc = max(acc, 1e-3)
        while have < n:
            need = n - have
            m = int(min(max(need / acc * 1.2 + 16, 64), 1 << 20))
            c = _truncnorm(self.lo, self.hi, rng.random((m, d)))
            z = c @ self.R.T
            ok = np.all(z @ self.Aw.T >= self.bw, axis=1)
            k = min(int(ok.sum()), need)
            out[have : have + k] = z[ok][:k]
            have += k
            proposed += m
            if have < n and proposed > max_proposals:
                raise RuntimeError(
                    f"truncated Gaussian sampler: acceptance {have / proposed:.2g} too low "
                    f"(box mass {box:.3g}, p {p_hint:.3g}); check the given probabilities"
                )
        return self.mean + out @ self.Lx.T


# --------------------------------------------------------------------------- the estimator
def _factor_or_zero(X: np.ndarray):
    """Cholesky factor of the d x d covariance X, or None if X == 0; raises
    for a singular but non-zero X."""
    lam, _ = psd_eig(X, "position covariance")
    if lam[-1] == 0.0:
        return None
    if lam[0] == 0.0:
        raise ValueError(
            "importance_sampling: a step's position covariance is singular but non-zero; "
            "the truncated sampler needs full rank or zero"
        )
    return np.linalg.cholesky(0.5 * (X + X.T))


def importance_sampling(
    distribution,
    environment,
    p_obstacle,
    samples: int = 10_000,
    rng=None,
    chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Estimate:
    """Mixture importance sampling estimate of P(union_t E_t) (ALOE).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        Uses ``mean`` (T+1, d), ``transition`` (T, N, N), ``noise_cov``
        (T, N, N), ``state_cov`` (T+1, N, N), ``position_map`` (d, N).
    environment : Environment
        Obstacles l = 0..L-1, disjoint.
    p_obstacle : array_like, shape (T+1, L)
        p_{t,l} = P(position at step t in obstacle l), as exact as possible
        (the estimate's relative bias is about their relative error). Zero
        entries leave that event out of the mixture (and of the union
        estimated).
    samples : int
        Number of importance samples.
    rng : None, int or numpy.random.Generator
        Passed to ``np.random.default_rng``.
    chunk : int, optional
        Samples simulated at once (default 8192).
    progress : callable(done, total), optional

    Returns
    -------
    Estimate
        ``value`` = mean weight clipped to [0, 1], ``std_error`` = sample
        standard deviation of the weights / sqrt(samples) (with two or more
        events, combined in quadrature with S1 / samples, the weight of one
        sample, so that the interval never collapses when no overlap was
        sampled), ``ci95`` = value -/+ 1.96 std_error clipped to [0, 1]
        (CLT), ``hits`` = samples (every sample collides),
        ``method = 'importance_sampling'``.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples <= 1:
        raise ValueError(f"samples: must be an integer >= 2, got {samples!r}")
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    mean = np.asarray(distribution.mean, float)
    A = np.asarray(distribution.transition, float)
    Sig = np.asarray(distribution.state_cov, float)
    P = np.asarray(distribution.position_map, float)
    T1, d = mean.shape
    T = T1 - 1
    N = P.shape[1]
    obstacles = list(environment.obstacles)
    Lobs = len(obstacles)
    p = np.asarray(p_obstacle, float)
    if p.shape != (T1, Lobs):
        raise ValueError(f"p_obstacle: expected shape ({T1}, {Lobs}) (steps, obstacles), got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0) or np.any(p > 1):
        raise ValueError("p_obstacle: entries must be probabilities in [0, 1]")
    S1 = float(p.sum())
    samples = int(samples)
    if S1 == 0.0:
        return Estimate(0.0, (0.0, 0.0), samples, 0, time.perf_counter() - t0, 0.0, "importance_sampling")

    # ----------------------------------------------------------- precompute
    comp_t, comp_l = np.nonzero(p > 0)  # row-major: sorted by t
    comp_p = p[comp_t, comp_l]
    pi = comp_p / comp_p.sum()
    include = p > 0  # (T+1, L): events of the mixture
    X = P @ Sig @ P.T
    samplers = {}
    for t, l in zip(comp_t, comp_l):
        Lx = _factor_or_zero(X[t])
        if Lx is None:
            if not obstacles[l].contains(mean[t]):
                raise ValueError(
                    f"p_obstacle[{t}, {l}]: is {p[t, l]:.3g} but step {t} is deterministic and outside obstacle {l}"
                )
            samplers[(t, l)] = None
        else:
            samplers[(t, l)] = _TruncatedSampler(mean[t], Lx, obstacles[l])
    # xbar_t | position: mean K_t (y - m_t), covariance Sigma_t - K_t P Sigma_t
    K = np.empty((T1, N, d))
    Fc = []
    for t in range(T1):
        K[t] = Sig[t] @ P.T @ pinv_psd(X[t])
        Fc.append(K[t] @ (P @ Sig[t]))
    Fc = psd_factor(Sig - np.stack(Fc))  # (T+1, N, rc)
    # forward noise and backward (RTS) recursion
    Lw = distribution.noise_factor
    J = np.empty((T, N, N))
    D = np.empty((T, N, N))
    for s in range(T):
        J[s] = Sig[s] @ A[s].T @ pinv_psd(Sig[s + 1])
        D[s] = Sig[s] - J[s] @ (A[s] @ Sig[s])
    Fb = psd_factor(D) if T else np.zeros((0, N, 0))
    coll = Collision(environment, P, mean)  # no screening: exact counts

    chunk = 8192 if chunk is None else int(chunk)
    if chunk <= 0:
        raise ValueError(f"chunk: must be a positive integer, got {chunk!r}")

    # ----------------------------------------------------------- sampling
    weights = np.empty(samples)
    done = 0
    while done < samples:
        n = min(chunk, samples - done)
        counts = rng.multinomial(n, pi)
        ts = np.repeat(comp_t, counts)  # sorted by t
        Y = np.empty((n, d))
        pos = 0
        for c in np.flatnonzero(counts):
            k = counts[c]
            smp = samplers[(comp_t[c], comp_l[c])]
            Y[pos : pos + k] = mean[comp_t[c]] if smp is None else smp.sample(k, rng, comp_p[c])
            pos += k
        # augmented state at the sampled step, transposed (N, n)
        delta = Y - mean[ts]
        x0 = np.einsum("knd,kd->nk", K[ts], delta)
        if Fc.shape[2]:
            x0 += np.einsum("knr,rk->nk", Fc[ts], rng.standard_normal((Fc.shape[2], n)))
        count = np.ones(n)  # the sampled event itself
        # forward: samples with t_i <= s are the prefix [0, k_s)
        first_after = np.searchsorted(ts, np.arange(T1), side="right")  # #{t_i <= s}
        cur = x0.copy()
        for s in range(T):
            k = first_after[s]
            if k == 0:
                continue
            xs = A[s] @ cur[:, :k]
            if Lw.shape[2]:
                xs += Lw[s] @ rng.standard_normal((Lw.shape[2], k))
            cur[:, :k] = xs
            count[:k] += (coll.per_obstacle(xs, s + 1) & include[s + 1][:, None]).sum(axis=0)
        # backward: samples with t_i >= s + 1 are the suffix [j_s, n)
        cur = x0
        for s in range(T - 1, -1, -1):
            j = first_after[s]
            if j == n:
                continue
            xs = J[s] @ cur[:, j:]
            if Fb.shape[2]:
                xs += Fb[s] @ rng.standard_normal((Fb.shape[2], n - j))
            cur[:, j:] = xs
            count[j:] += (coll.per_obstacle(xs, s) & include[s][:, None]).sum(axis=0)
        weights[done : done + n] = S1 / count
        done += n
        if progress is not None:
            progress(done, samples)

    value = float(weights.mean())
    se = float(weights.std(ddof=1) / math.sqrt(samples))
    if comp_p.size > 1:
        # With two or more events, samples that all hit exactly one event give
        # equal weights and a zero sample variance, although the union may be
        # below S1 by overlaps too rare to be drawn: add the resolution of
        # the estimator, one sample's weight (a continuity correction).
        se = math.hypot(se, S1 / samples)
    # the union is a probability: clip the estimate, and keep it inside its interval
    value = min(max(value, 0.0), 1.0)
    return Estimate(
        value=value,
        ci95=(max(0.0, value - _Z95 * se), min(1.0, value + _Z95 * se)),
        samples=samples,
        hits=samples,
        seconds=time.perf_counter() - t0,
        std_error=se,
        method="importance_sampling",
    )
