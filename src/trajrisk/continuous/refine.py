"""The closed loop on a finer grid: positions at K points per step, jointly Gaussian.

Between the instants the control is held and the state follows the model's
intra-step law (:mod:`trajrisk.intra_step`), so the state at t + j/K is a
linear function of the augmented state xbar_t, the measurement noise v_t
(which sets u_t) and the process noise so far. The chain of the refined grid
has the state

    z = [x(t + j/K) (n); xbar_t (2n); v_t (k)]

and within a step z' = [Phi x + Gamma u_t; xbar_t; v_t] + [w; 0; 0] with
u_t = K_t xbar_t + J_t v_t and (Phi, Gamma, Cov w) the law's discretization
over 1/K of the step; at the end of the step xbar_{t+1} = [x'; Hx_t xbar_t +
Hv_t v_t] and v_{t+1} is fresh. At j = 0 its positions are those of the
original chain (K = 1 is the original chain in another state), so every
discrete-time tool (event probabilities, bounds, Monte Carlo) applies to the
refined grid unchanged.

The planned state between the instants follows the same law under the
planned control that takes x_t^plan to x_{t+1}^plan (least squares, plus a
correction linear in time for plans that the held control cannot follow
exactly); for the Brownian ground robot this is the linear interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..distribution import TrajectoryDistribution

__all__ = ["Refined", "refine", "refined_distribution", "require_intra_step", "subsample"]


def require_intra_step(distribution, path: str | None = None):
    """The distribution's :class:`~trajrisk.closed_loop.IntraStepLoop`, or a
    one-line ValueError saying why continuous time cannot be analysed."""
    loop = getattr(distribution, "intra_step", None)
    if loop is None:
        raise ValueError(
            "time: continuous needs a model with an intra-step law (ground_robot, double_integrator); "
            "a general discrete-time system: has none"
        )
    if path is not None and loop.law.path != path:
        raise ValueError(f"time: continuous: this needs a {path} intra-step path, the model's is {loop.law.path}")
    return loop


@dataclass(frozen=True, eq=False)
class Refined:
    """The refined chain.

    Attributes
    ----------
    distribution : TrajectoryDistribution
        Positions at t + j/K, j = 0..K-1, t = 0..T-1, and at T: T K + 1 points.
    points_per_step : int
    velocity_map : ndarray, shape (T K + 1, d, D) or None
        Velocity = velocity_map @ z for a smooth path.
    velocity_mean : ndarray, shape (T K + 1, d) or None
        The planned velocity.
    times : ndarray, shape (T K + 1,)
        t + j/K, in steps.
    """

    distribution: TrajectoryDistribution
    points_per_step: int
    velocity_map: np.ndarray | None
    velocity_mean: np.ndarray | None
    times: np.ndarray


def _planned(loop, K):
    """Planned states at the refined points (T, K+1, n), the planned controls
    (T, m) and the correction per step (T, n)."""
    law = loop.law
    xp = np.asarray(loop.plan_states, float)
    Phi1, Gam1, _ = law.discretize(1.0)
    Phi, Gam, _ = law.discretize(1.0 / K)
    rhs = xp[1:] - np.einsum("tij,tj->ti", Phi1, xp[:-1])
    u = np.stack([np.linalg.lstsq(G, r, rcond=None)[0] for G, r in zip(Gam1, rhs)])
    T, n = rhs.shape
    y = np.empty((T, K + 1, n))
    y[:, 0] = xp[:-1]
    for j in range(K):
        y[:, j + 1] = np.einsum("tij,tj->ti", Phi, y[:, j]) + np.einsum("tij,tj->ti", Gam, u)
    corr = xp[1:] - y[:, K]
    y += (np.arange(K + 1) / K)[None, :, None] * corr[:, None, :]
    return y, u, corr


def refine(distribution, points_per_step: int) -> Refined:
    """The closed-loop chain on K = ``points_per_step`` points per step (module notes).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        With ``intra_step`` (built by :func:`trajrisk.closed_loop.closed_loop`
        from a model that has an intra-step law).
    points_per_step : int
        K >= 1.

    Returns
    -------
    Refined
    """
    K = points_per_step
    if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
        raise ValueError(f"points_per_step: expected a positive integer, got {K!r}")
    K = int(K)
    loop = require_intra_step(distribution)
    law = loop.law
    T, n, _ = law.A.shape
    N = distribution.state_cov.shape[1]
    k = loop.J.shape[2]
    D = n + N + k
    Phi, Gam, Wd = law.discretize(1.0 / K)
    GK = Gam @ loop.K  # (T, n, N)
    GJ = Gam @ loop.J  # (T, n, k)
    A = np.zeros((T, K, D, D))
    W = np.zeros((T, K, D, D))
    xs, bs, vs = slice(0, n), slice(n, n + N), slice(n + N, D)
    A[:, :, xs, xs] = Phi[:, None]
    A[:, :, xs, bs] = GK[:, None]
    A[:, :, xs, vs] = GJ[:, None]
    W[:, :, xs, xs] = Wd[:, None]
    # within the step: xbar_t and v_t are kept
    A[:, : K - 1, bs, bs] = np.eye(N)
    A[:, : K - 1, vs, vs] = np.eye(k)
    # the last sub-step: xbar_{t+1} = [x'; Hx xbar + Hv v], v_{t+1} fresh
    top = slice(n, 2 * n)
    bot = slice(2 * n, n + N)
    A[:, K - 1, top] = A[:, K - 1, xs]
    A[:, K - 1, bot, bs] = loop.Hx
    A[:, K - 1, bot, vs] = loop.Hv
    W[:, K - 1, top, xs] = Wd
    W[:, K - 1, xs, top] = Wd
    W[:, K - 1, top, top] = Wd
    Vnext = np.concatenate([loop.V[1:], loop.V[-1:]], axis=0)
    W[:, K - 1, vs, vs] = Vnext
    S0 = np.asarray(distribution.state_cov[0], float)
    Z0 = np.zeros((D, D))
    Z0[xs, xs] = S0[:n, :n]
    Z0[xs, bs] = S0[:n]
    Z0[bs, xs] = S0[:, :n]
    Z0[bs, bs] = S0
    Z0[vs, vs] = loop.V[0]
    y, u, corr = _planned(loop, K)
    P = law.position
    states = np.concatenate([y[:, :K].reshape(T * K, n), y[-1:, K]], axis=0)
    mean = states @ P.T
    posmap = np.zeros((P.shape[0], D))
    posmap[:, xs] = P
    dist = TrajectoryDistribution.from_chain(mean, A.reshape(T * K, D, D), W.reshape(T * K, D, D), posmap, Z0)
    times = np.concatenate([(np.arange(T)[:, None] + np.arange(K)[None, :] / K).ravel(), [float(T)]])
    vmap = vmean = None
    if law.path == "smooth":
        PA = law.velocity_map  # (T, d, n)
        step_of = np.minimum(np.arange(T * K + 1) // K, T - 1)
        vmap = np.zeros((T * K + 1, P.shape[0], D))
        vmap[:, :, xs] = PA[step_of]
        dx = np.einsum("tij,tj->ti", law.A[step_of], states) + np.einsum("tij,tj->ti", law.B[step_of], u[step_of])
        dx += corr[step_of] / law.duration[step_of, None]
        vmean = dx @ P.T
    return Refined(dist, K, vmap, vmean, times)


def refined_distribution(distribution, points_per_step: int) -> TrajectoryDistribution:
    """The positions at ``points_per_step`` points per step (:func:`refine`)."""
    return refine(distribution, points_per_step).distribution


def subsample(distribution: TrajectoryDistribution, index) -> TrajectoryDistribution:
    """The positions at increasing ``index`` of a chain, as a chain.

    The transition from index i to j is Abar_{j-1} ... Abar_i and its noise
    Sigma_j - (that product) Sigma_i (that product)^T, so the joint law of the
    kept positions is exactly the original one.

    Parameters
    ----------
    distribution : TrajectoryDistribution
    index : array_like of int, shape (k,)
        Strictly increasing indices into 0..T.
    """
    idx = np.asarray(index, dtype=int)
    if idx.ndim != 1 or idx.size < 1 or np.any(np.diff(idx) <= 0) or idx[0] < 0 or idx[-1] >= distribution.mean.shape[0]:
        raise ValueError("index: expected strictly increasing step indices within the plan")
    A = np.asarray(distribution.transition, float)
    S = np.asarray(distribution.state_cov, float)
    N = S.shape[1]
    i0, gap = idx[:-1], np.diff(idx)
    Ak = np.empty((i0.size, N, N))
    for g in np.unique(gap):  # vectorized over the kept steps with the same gap
        sel = np.flatnonzero(gap == g)
        M = np.broadcast_to(np.eye(N), (sel.size, N, N))
        for k in range(g):
            M = A[i0[sel] + k] @ M
        Ak[sel] = M
    Wk = S[idx[1:]] - Ak @ S[idx[:-1]] @ np.swapaxes(Ak, 1, 2)
    Wk = 0.5 * (Wk + np.swapaxes(Wk, 1, 2))
    return TrajectoryDistribution.from_chain(distribution.mean[idx], Ak, Wk, distribution.position_map, S[idx[0]])
