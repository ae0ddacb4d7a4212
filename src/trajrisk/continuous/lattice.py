"""P(S_t) and P(S_{t-1} and S_t) of the step events by a randomized lattice rule (``method='lattice'``).

The pointwise bounds of q (supporting lines and the vertices' tangent
cones, :func:`.bridge.touch_bounds`) are tight at an obstacle's vertices,
where the half-planes of :mod:`.steps` are not; their Gaussian expectations
here carry a statistical error estimate, and cost about 100 times more.

S_t = {the path touches an obstacle during step t, [t, t+1]} (both ends
included). The union of the S_t is the continuous-time collision event, so
every bound of :mod:`trajrisk.bounds` evaluated on the
:class:`~trajrisk.events.EventProbabilities` built here bounds the
continuous-time risk. Given the instants the bridges of different steps are
independent, so

    P(S_t) = E[q_t(x_t, x_{t+1})],   P(S_{t-1} and S_t) = E[q_{t-1} q_t],

with q_t the probability that the bridge of step t touches the obstacles
given its ends, a Gaussian expectation over 4 (one step) or 6 (two
consecutive steps) coordinates in 2D.

q_t is bounded pointwise from above and below (:func:`.bridge.touch_bounds`:
supporting lines, facets' crossings and the vertices' tangent cones; both 1
when an end is in an obstacle), and the expectations of the two bounds are computed by a
randomly shifted rank-1 lattice rule (Korobov, 1021 points by default; the tent transform, then the
inverse normal CDF; Sloan and Joe, *Lattice methods for multiple
integration*, 1994; Hickernell 2002 for the tent transform) whose shifts give
an unbiased estimate of each value and of its standard error. Upper values
are the means of the upper bound plus margins, lower values the means of the
lower bound minus margins, the margins of the T values adding up to ``z``
standard errors of their sum (:func:`_margins`: the sum-type bounds Boole and
Hunter's chain read sums); obstacles screened out at a step add their
rigorous bound to the upper value.

What is proven and what is estimated: the bounds on q and the screening
bounds are proven; the integration error is a statistical estimate (the
spread over the random shifts), so ``certified_p`` and ``certified_pairs``
are False.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from .._linalg import psd_factor
from ..events import EventProbabilities
from .bridge import Polygons, touch_bounds
from .refine import require_intra_step

__all__ = ["lattice_step_event_probabilities", "LatticeRule"]

# Korobov generators a (z = (1, a, a^2, ...) mod N) chosen by the P_2
# criterion of the unweighted Korobov space, for N = 1021 and 4093 points.
_KOROBOV = {1021: {4: 270, 6: 497}, 4093: {4: 1238, 6: 374}}


@dataclass(frozen=True)
class LatticeRule:
    """The randomized lattice rule of :func:`step_event_probabilities`.

    Attributes
    ----------
    shifts : int
        Independent random shifts (>= 2); the standard error is their spread.
    z : float
        Standard errors added on the safe side of the sums.
    points : {1021, 4093}
        Lattice points per shift (4093: about 2.6 times smaller standard
        errors, 4 times the cost).
    """

    shifts: int = 8
    z: float = 3.0
    points: int = 1021


def _lattice(dim: int, shifts: int, rng, N: int = 1021) -> np.ndarray:
    """Standard normal points (shifts, N, dim) of the shifted, tent-transformed Korobov lattice."""
    z = np.array([pow(_KOROBOV[N][dim], j, N) for j in range(dim)], dtype=np.int64)
    base = (np.arange(N, dtype=np.int64)[:, None] * z[None, :] % N) / N
    u = (base[None] + rng.random((shifts, 1, dim))) % 1.0
    u = 1.0 - np.abs(2.0 * u - 1.0)
    return ndtri(np.clip(u, 0.5 / N**2, 1 - 0.5 / N**2))


def _screen_bound(mean, cov, ob, W, R):
    """Rigorous bound on P(the path touches ob in a step) from one facet: an
    end within R of its half-space, or the bridge crossing a gap of R at both
    ends (exp(-2 R^2 / sigma^2)); the smallest over the facets.
    ``mean`` (2, d) and ``cov`` (2, d, d) of the two ends."""
    A = np.asarray(ob.A, float)
    b = np.asarray(ob.b, float)
    mu = b[None] - mean @ A.T  # (2, M) distances of the means outside each facet
    sd = np.sqrt(np.maximum(np.einsum("mi,kij,mj->km", A, cov, A), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        near = np.where(sd > 0, ndtr((R - mu) / np.where(sd > 0, sd, 1.0)), (mu <= R).astype(float)).sum(axis=0)
    s2 = np.einsum("mi,ij,mj->m", A, W, A)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        tail = np.where(s2 > 0, np.exp(-2 * R * R / np.where(s2 > 0, s2, 1.0)), 0.0)
    return float(np.minimum(near + tail, 1.0).min())


def _mean_se(x: np.ndarray):
    """Mean over (shifts, N) and the standard error over the shifts."""
    per = x.mean(axis=1)
    return float(per.mean()), float(per.std(ddof=1) / np.sqrt(per.size))


def _margins(se: np.ndarray, z: float) -> np.ndarray:
    """Safety margins m_t = z se_t^2 / sqrt(sum se^2): they add up to z
    standard errors of the sum (the values are independent estimates), which
    is what the sum-type bounds read; each is at most z se_t."""
    total = float(np.sqrt(np.sum(se**2)))
    return z * se**2 / total if total > 0 else np.zeros_like(se)


def lattice_step_event_probabilities(distribution, environment, pairs: str = "consecutive", tol: float = 1e-10,
                             rule: LatticeRule = LatticeRule(), rng=0) -> EventProbabilities:
    """The :class:`~trajrisk.events.EventProbabilities` of the step events S_0 .. S_{T-1} (module notes).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        Of a model with a Brownian intra-step law (the ground robot).
    environment : Environment
        2D, disjoint convex obstacles.
    pairs : {'consecutive', 'none'}
        Whether to compute P(S_{t-1} and S_t).
    tol : float
        Obstacles whose rigorous bound at a step is below ``tol`` are not
        integrated (the bound is added to the upper value).
    rule : LatticeRule
    rng : None, int or numpy.random.Generator
        The lattice's random shifts (0 by default: the same values every call).

    Returns
    -------
    EventProbabilities
        T events. ``p`` is the midpoint of [lower, upper] of P(S_t) and
        ``p_err`` half its width, so that the bounds read the safe ends;
        ``p_consecutive[t-1]`` likewise between the lower value of
        P(S_{t-1} and S_t) and the smaller of the two upper values.
    """
    t0 = time.perf_counter()
    if pairs not in ("consecutive", "none"):
        raise ValueError(f"pairs: expected 'consecutive' or 'none' for the step events, got {pairs!r}")
    if not isinstance(rule, LatticeRule) or rule.shifts < 2 or rule.points not in _KOROBOV:
        raise ValueError(f"rule: expected a LatticeRule with at least 2 shifts and points in {sorted(_KOROBOV)}")
    loop = require_intra_step(distribution, "brownian")
    if environment.dim != 2:
        raise ValueError(f"environment: continuous-time step events are implemented in 2D, got dimension {environment.dim}")
    rng = np.random.default_rng(rng)
    W = loop.law.bridge_cov
    m = np.asarray(distribution.mean, float)
    X = np.asarray(distribution.marginal_cov, float)
    C = np.asarray(distribution.consecutive_cov, float)  # cov(t, t+1)
    T = m.shape[0] - 1
    obstacles = list(environment.obstacles)
    Z4 = _lattice(4, rule.shifts, rng, rule.points)
    up, lo = np.zeros(T), np.zeros(T)
    se_up, se_lo = np.zeros(T), np.zeros(T)
    active = []
    for t in range(T):
        sd = np.sqrt(max(np.linalg.eigvalsh(X[t : t + 2]).max(), 0.0))
        R = 9.0 * (sd + np.sqrt(max(np.linalg.eigvalsh(W[t]).max(), 0.0)))
        keep = []
        for i, ob in enumerate(obstacles):
            bound = _screen_bound(m[t : t + 2], X[t : t + 2], ob, W[t], R)
            if bound <= tol:
                up[t] += bound
            else:
                keep.append(i)
        active.append(keep)
        if not keep:
            continue
        J = np.block([[X[t], C[t]], [C[t].T, X[t + 1]]])
        L = psd_factor(J)
        Y = np.concatenate([m[t], m[t + 1]]) + Z4[..., : L.shape[1]] @ L.T
        a, b = Y[..., :2].reshape(-1, 2), Y[..., 2:].reshape(-1, 2)
        ql, qu = touch_bounds(a, b, Polygons([obstacles[i] for i in keep], W[t]))
        mu, se_up[t] = _mean_se(qu.reshape(rule.shifts, -1))
        ml, se_lo[t] = _mean_se(ql.reshape(rule.shifts, -1))
        up[t] += mu
        lo[t] = ml
    up = np.minimum(up + _margins(se_up, rule.z), 1.0)
    lo = np.clip(lo - _margins(se_lo, rule.z), 0.0, 1.0)
    lo = np.minimum(lo, up)
    p, p_err = 0.5 * (lo + up), 0.5 * (up - lo)
    if pairs == "none" or T < 2:
        nan = np.full(max(T - 1, 0), np.nan)
        return EventProbabilities(p, p_err, nan, nan.copy(), seconds=time.perf_counter() - t0, certified_p=False,
                                  certified_pairs=False)
    P = distribution.position_map
    S = distribution.state_cov
    Ab = distribution.transition
    C2 = P @ S[:-2] @ np.swapaxes(Ab[:-1], 1, 2) @ np.swapaxes(Ab[1:], 1, 2) @ P.T  # cov(t-1, t+1)
    Z6 = _lattice(6, rule.shifts, rng, rule.points)
    plo = np.zeros(T - 1)
    se_p = np.zeros(T - 1)
    for t in range(1, T):
        keep = sorted(set(active[t - 1]) & set(active[t]))
        if not keep:
            continue
        J = np.block([[X[t - 1], C[t - 1], C2[t - 1]], [C[t - 1].T, X[t], C[t]], [C2[t - 1].T, C[t].T, X[t + 1]]])
        L = psd_factor(J)
        Y = np.concatenate([m[t - 1], m[t], m[t + 1]]) + Z6[..., : L.shape[1]] @ L.T
        x0, x1, x2 = (Y[..., 2 * k : 2 * k + 2].reshape(-1, 2) for k in range(3))
        obs = [obstacles[i] for i in keep]
        qa, _ = touch_bounds(x0, x1, Polygons(obs, W[t - 1]))
        qb, _ = touch_bounds(x1, x2, Polygons(obs, W[t]))
        plo[t - 1], se_p[t - 1] = _mean_se((qa * qb).reshape(rule.shifts, -1))
    plo = np.clip(plo - _margins(se_p, rule.z), 0.0, 1.0)
    phi = np.minimum(up[:-1], up[1:])
    plo = np.minimum(plo, phi)
    return EventProbabilities(p, p_err, 0.5 * (plo + phi), 0.5 * (phi - plo), seconds=time.perf_counter() - t0,
                              certified_p=False, certified_pairs=False)


def lattice_upper(mean, marginal_cov, consecutive_cov, bridge_cov, obstacle, steps, rule: LatticeRule = LatticeRule(), rng=0):
    """Upper values of P(the path touches ``obstacle`` during step t) for the given steps:
    the lattice mean of the pointwise upper bound of q plus ``rule.z`` standard errors.

    For ``method='hybrid'`` of :func:`.steps.step_event_probabilities` (the
    steps where half-planes leave much); one step at a time, as each has its
    own bridge covariance.

    Parameters
    ----------
    mean, marginal_cov, consecutive_cov : ndarray
        (T+1, 2), (T+1, 2, 2), (T, 2, 2) of the instants.
    bridge_cov : ndarray, shape (T, 2, 2)
    obstacle : Polytope
    steps : ndarray of int, shape (k,)

    Returns
    -------
    ndarray, shape (k,)
    """
    rng = np.random.default_rng(rng)
    Z4 = _lattice(4, rule.shifts, rng, rule.points)
    out = np.ones(len(steps))
    for i, t in enumerate(steps):  # a few steps near vertices
        J = np.block([[marginal_cov[t], consecutive_cov[t]], [consecutive_cov[t].T, marginal_cov[t + 1]]])
        L = psd_factor(J)
        Y = np.concatenate([mean[t], mean[t + 1]]) + Z4[..., : L.shape[1]] @ L.T
        _, qu = touch_bounds(Y[..., :2].reshape(-1, 2), Y[..., 2:].reshape(-1, 2), Polygons([obstacle], bridge_cov[t]))
        mu, se = _mean_se(qu.reshape(rule.shifts, -1))
        out[i] = min(mu + rule.z * se, 1.0)
    return out


def lattice_pair_lower(distribution, bridge_cov, obstacle, steps, rule: LatticeRule = LatticeRule(), rng=0):
    """Lower values of P(the path touches ``obstacle`` during steps t-1 and t) for the given t:
    the lattice mean of the product of the two bridges' pointwise lower bounds of q,
    minus ``rule.z`` standard errors (for ``method='hybrid'``).

    Returns
    -------
    ndarray, shape (k,)
    """
    rng = np.random.default_rng(rng)
    Z6 = _lattice(6, rule.shifts, rng, rule.points)
    m = np.asarray(distribution.mean, float)
    X = np.asarray(distribution.marginal_cov, float)
    C = np.asarray(distribution.consecutive_cov, float)
    P, S, Ab = distribution.position_map, distribution.state_cov, distribution.transition
    out = np.zeros(len(steps))
    for i, t in enumerate(steps):  # a few pairs of steps near vertices
        C2 = P @ S[t - 1] @ Ab[t - 1].T @ Ab[t].T @ P.T  # cov(t-1, t+1)
        J = np.block([[X[t - 1], C[t - 1], C2], [C[t - 1].T, X[t], C[t]], [C2.T, C[t].T, X[t + 1]]])
        L = psd_factor(J)
        Y = np.concatenate([m[t - 1], m[t], m[t + 1]]) + Z6[..., : L.shape[1]] @ L.T
        x0, x1, x2 = (Y[..., 2 * k : 2 * k + 2].reshape(-1, 2) for k in range(3))
        qa, _ = touch_bounds(x0, x1, Polygons([obstacle], bridge_cov[t - 1]))
        qb, _ = touch_bounds(x1, x2, Polygons([obstacle], bridge_cov[t]))
        mu, se = _mean_se((qa * qb).reshape(rule.shifts, -1))
        out[i] = max(mu - rule.z * se, 0.0)
    return out
