"""P(S_t) and P(S_{t-1} and S_t) of the step events, with error bounds.

S_t = {the path touches an obstacle during step t, [t, t+1]} (both ends
included). The union of the S_t is the continuous-time collision event, so
every bound of :mod:`trajrisk.bounds` evaluated on the
:class:`~trajrisk.events.EventProbabilities` built here bounds the
continuous-time risk. Given the instants the bridges of different steps are
independent, so P(S_t) = E[q_t] and P(S_{t-1} and S_t) = E[q_{t-1} q_t],
with q_t the probability that the bridge of step t touches the obstacles
given its ends. Everything below reduces them to half-planes, whose
expectations are 1D integrals of a closed form (:mod:`.halfplane`).

For one convex polygon O = intersection of its facets' inner half-planes H_k:

* **P(S_t) from above**: a bridge touching O touches every half-plane that
  contains O, so q_t <= c_H and P(S_t) <= min_H E[c_H] over the facets' H_k
  and the supporting half-planes at each vertex (inward normals
  interpolated between the two facets' at 1/4, 1/2, 3/4); summed over the
  obstacles;
* **P(S_t) from below**: the bridge touches O if it touches H_j and never
  leaves another H_k, so q_t >= c_{H_j} - sum_{k != j} c_{not H_k} and
  P(S_t) >= max_j (E[c_{H_j}] - sum_{k != j} E[c_{not H_k}]) (leaving H_k is
  touching its closed complement); the largest over the obstacles;
* **P(S_{t-1} and S_t) from below**: both bridges touch O if both touch H_j
  and neither leaves another H_k, so P >= E[c_{H_j} c'_{H_j}] - sum_{k != j}
  (E[c_{not H_k}] + E[c'_{not H_k}]) with the first term bounded below by
  :func:`.halfplane.line_pair_lower`; the largest over j and the obstacles
  (and 0). From above, the smaller of the two P(S)'s upper values.

Obstacles whose rigorous screening bound at a step is below ``tol`` (an
end within R of a facet's half-plane, or a bridge crossing a gap R at both
ends; R = 9 standard deviations) are not integrated; the bound is added to
the upper value.

What is proven and what is estimated: the reductions above, the closed
forms and the screening are proven. With ``error='proven'`` the 1D
integrals enter through their proven monotone brackets, and the values are
certified; with ``error='estimated'`` (default: narrower) through the
Gauss-Kronrod value and its |Kronrod - Gauss| estimate, as for the
discrete-time pairs (``certified_p`` and ``certified_pairs`` False).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.special import ndtr

from ..events import EventProbabilities
from .halfplane import line_crossing, line_pair_lower
from .refine import require_intra_step

__all__ = ["step_event_probabilities"]

_VERTEX_FRACTIONS = (0.25, 0.5, 0.75)


def _directions(ob):
    """Half-planes {n^T x >= h} containing the obstacle: (normals (D, 2), offsets (D,)),
    the facets' first (in facet order)."""
    A = np.asarray(ob.A, float)
    V = np.asarray(ob.vertices, float)
    prev = np.roll(A, 1, axis=0)  # vertex i joins facets i-1 and i
    ns = [A]
    for lam in _VERTEX_FRACTIONS:
        n = (1 - lam) * prev + lam * A
        ns.append(n / np.linalg.norm(n, axis=1)[:, None])
    N = np.concatenate(ns)
    h = (V @ N.T).min(axis=0)  # the supporting offsets: each half-plane contains every vertex
    h[: A.shape[0]] = np.minimum(h[: A.shape[0]], np.asarray(ob.b, float))
    return N, h


def _screen(m, X, W, ob, R):
    """Rigorous bound (T,) on P(the path touches ob in step t) (module notes)."""
    A = np.asarray(ob.A, float)
    b = np.asarray(ob.b, float)
    mu = b[None] - m @ A.T  # (T+1, M) distances of the means outside each facet
    sd = np.sqrt(np.maximum(np.einsum("mi,tij,mj->tm", A, X, A), 0.0))
    near = 0.0
    for mu_e, sd_e in ((mu[:-1], sd[:-1]), (mu[1:], sd[1:])):  # either end within R of step t
        with np.errstate(divide="ignore", invalid="ignore"):
            z = ndtr((R[:, None] - mu_e) / np.where(sd_e > 0, sd_e, 1.0))
        near = near + np.where(sd_e > 0, z, (mu_e <= R[:, None]).astype(float))
    s2 = np.einsum("mi,tij,mj->tm", A, W, A)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        tail = np.where(s2 > 0, np.exp(-2 * (R**2)[:, None] / np.where(s2 > 0, s2, 1.0)), 0.0)
    return np.minimum(near + tail, 1.0).min(axis=1)


def _moments(N, h, m, X, C):
    """Moments of the distances D = h - n^T x at the ends of steps.

    N (K, 2), h (K,), m (K, 2, 2) means of the two ends, X (K, 2, 2, 2) their
    covariances, C (K, 2, 2) their cross-covariance. Returns mean (K, 2), cov (K, 2, 2)."""
    mean = h[:, None] - np.einsum("ki,kei->ke", N, m)
    v0 = np.einsum("ki,kij,kj->k", N, X[:, 0], N)
    v1 = np.einsum("ki,kij,kj->k", N, X[:, 1], N)
    c = np.einsum("ki,kij,kj->k", N, C, N)
    cov = np.stack([np.stack([v0, c], -1), np.stack([c, v1], -1)], -2)
    return mean, cov


def _read(I, error, side):
    """The safe end of an Integral: 'up' or 'lo'."""
    if error == "proven":
        return I.up if side == "up" else I.lo
    return np.minimum(I.value + I.err, 1.0) if side == "up" else np.maximum(I.value - I.err, 0.0)


def step_event_probabilities(distribution, environment, pairs: str = "consecutive", tol: float = 1e-10,
                             error: str = "estimated") -> EventProbabilities:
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
    error : {'estimated', 'proven'}
        Which error bound of the 1D integrals the values use (module notes).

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
    if error not in ("estimated", "proven"):
        raise ValueError(f"error: expected 'estimated' or 'proven', got {error!r}")
    loop = require_intra_step(distribution, "brownian")
    if environment.dim != 2:
        raise ValueError(f"environment: continuous-time step events are implemented in 2D, got dimension {environment.dim}")
    W = np.asarray(loop.law.bridge_cov, float)
    m = np.asarray(distribution.mean, float)
    X = np.asarray(distribution.marginal_cov, float)
    C = np.asarray(distribution.consecutive_cov, float)  # cov(t, t+1)
    T = m.shape[0] - 1
    obstacles = list(environment.obstacles)
    L = len(obstacles)
    lam = np.linalg.eigvalsh(X)[:, -1]
    R = 9.0 * (np.sqrt(np.maximum(np.maximum(lam[:-1], lam[1:]), 0.0))
               + np.sqrt(np.maximum(np.linalg.eigvalsh(W)[:, -1], 0.0)))
    up = np.zeros(T)
    lo = np.zeros(T)
    active = np.zeros((T, L), bool)
    leave_up = {}  # obstacle -> (T, facets) upper values of E[leave H_k] (where active)
    enter_lo = {}
    for i, ob in enumerate(obstacles):
        bound = _screen(m, X, W, ob, R)
        active[:, i] = bound > tol
        up[~active[:, i]] += bound[~active[:, i]]
        ts = np.flatnonzero(active[:, i])
        if ts.size == 0:
            continue
        N, h = _directions(ob)
        nf = np.asarray(ob.A).shape[0]
        D = N.shape[0]
        # all (step, direction) items, and the facets' complements (leaving)
        tt = np.repeat(ts, D + nf)
        NN = np.concatenate([N, N[:nf]])
        hh = np.concatenate([h, h[:nf]])
        sign = np.concatenate([np.ones(D), -np.ones(nf)])
        NN, hh, sign = (np.tile(a, (ts.size,) + (1,) * (a.ndim - 1)) for a in (NN, hh, sign))
        ends = np.stack([tt, tt + 1], axis=1)
        mean, cov = _moments(NN, hh, m[ends], X[ends], C[tt])
        mean *= sign[:, None]
        s2 = np.einsum("ki,kij,kj->k", NN, W[tt], NN)
        I = line_crossing(mean, cov, s2)
        u = _read(I, error, "up").reshape(ts.size, D + nf)
        lw = _read(I, error, "lo").reshape(ts.size, D + nf)
        up[ts] += u[:, :D].min(axis=1)
        leave = u[:, D:]
        enter = lw[:, :nf]
        lo[ts] = np.maximum(lo[ts], (enter - (leave.sum(axis=1)[:, None] - leave)).max(axis=1))
        lu = np.zeros((T, nf))
        lu[ts] = leave
        el = np.zeros((T, nf))
        el[ts] = enter
        leave_up[i], enter_lo[i] = lu, el
    up = np.minimum(up, 1.0)
    lo = np.clip(lo, 0.0, up)
    p, p_err = 0.5 * (lo + up), 0.5 * (up - lo)
    certified = error == "proven"
    if pairs == "none" or T < 2:
        nan = np.full(max(T - 1, 0), np.nan)
        return EventProbabilities(p, p_err, nan, nan.copy(), seconds=time.perf_counter() - t0, certified_p=certified,
                                  certified_pairs=certified)
    P = distribution.position_map
    S = distribution.state_cov
    Ab = distribution.transition
    C2 = P @ S[:-2] @ np.swapaxes(Ab[:-1], 1, 2) @ np.swapaxes(Ab[1:], 1, 2) @ P.T  # cov(t-1, t+1)
    plo = np.zeros(T - 1)
    for i, ob in enumerate(obstacles):
        ts = np.flatnonzero(active[:-1, i] & active[1:, i]) + 1  # pair (t-1, t)
        if ts.size == 0:
            continue
        A = np.asarray(ob.A, float)
        b = np.asarray(ob.b, float)
        nf = A.shape[0]
        tt = np.repeat(ts, nf)
        NN = np.tile(A, (ts.size, 1))
        hh = np.tile(b, ts.size)
        idx = np.stack([tt - 1, tt, tt + 1], axis=1)
        mean = hh[:, None] - np.einsum("ki,kei->ke", NN, m[idx])
        q = lambda M: np.einsum("ki,kij,kj->k", NN, M, NN)  # noqa: E731
        v = [q(X[idx[:, e]]) for e in range(3)]
        c01, c12, c02 = q(C[tt - 1]), q(C[tt]), q(C2[tt - 1])
        cov = np.stack([np.stack([v[0], c01, c02], -1), np.stack([c01, v[1], c12], -1),
                        np.stack([c02, c12, v[2]], -1)], -2)
        sa = np.einsum("ki,kij,kj->k", NN, W[tt - 1], NN)
        sb = np.einsum("ki,kij,kj->k", NN, W[tt], NN)
        both = _read(line_pair_lower(mean, cov, sa, sb), error, "lo").reshape(ts.size, nf)
        lv = leave_up[i][ts - 1] + leave_up[i][ts]  # (n, nf)
        cand = (both - (lv.sum(axis=1)[:, None] - lv)).max(axis=1)
        plo[ts - 1] = np.maximum(plo[ts - 1], cand)
    phi = np.minimum(up[:-1], up[1:])
    plo = np.clip(plo, 0.0, phi)
    return EventProbabilities(p, p_err, 0.5 * (plo + phi), 0.5 * (phi - plo), seconds=time.perf_counter() - t0,
                              certified_p=certified, certified_pairs=certified)
