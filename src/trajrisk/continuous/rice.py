"""Rice's bound for smooth paths: P(collision in [0, T]) <= P(E_0) + expected number of entries.

For a differentiable path the first contact with a convex obstacle is an
entry through one of its facets (almost surely not at a vertex or tangent),
so the collision event lies in {x(0) in O} or {at least one entry}, and

    P(collision) <= P(E_0) + sum_facets E[number of entries through the facet],

E[entries through facet F with inward normal n] =
int_0^T ds int_F p_{x(s)}(y) E[(n^T v(s))^+ | x(s) = y] dy (Rice 1944;
Frey, Steiner and How, "Collision probabilities for continuous-time systems
without sampling", RSS 2020, for this use). The joint Gaussian law of
position and velocity at any time comes from the refined closed loop
(:func:`trajrisk.continuous.refine`); given the position the velocity along
n is Gaussian with mean mu and deviation s, and E[Y^+] = mu Phi(mu/s) +
s phi(mu/s). The integral along the facet is a Gauss-Legendre rule over the
part of the facet within 10 conditional deviations of the most likely
point; the time integral is composite Simpson on K points per step.

Error: the value's error bound is an a-posteriori estimate, the difference
to the trapezoid rule in time plus that to a half-size rule along the
facets (not proven: ``certified`` False).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from .refine import refine, require_intra_step

__all__ = ["rice_bound", "entry_rates"]

_SQRT2PI = np.sqrt(2 * np.pi)


def _facets(environment):
    """(start (F, 2), direction (F, 2), length (F,), inward normal (F, 2)) of every facet (2D)."""
    S, E, L, N = [], [], [], []
    for ob in environment.obstacles:
        V = np.asarray(ob.vertices, float)
        D = np.roll(V, -1, axis=0) - V
        ln = np.linalg.norm(D, axis=1)
        e = D / ln[:, None]
        S.append(V), E.append(e), L.append(ln), N.append(np.stack([-e[:, 1], e[:, 0]], axis=1))
    return np.concatenate(S), np.concatenate(E), np.concatenate(L), np.concatenate(N)


def entry_rates(refined, environment, nodes: int = 24) -> np.ndarray:
    """Expected entries per unit time through every facet at each grid point.

    Parameters
    ----------
    refined : Refined
        A smooth path's refined chain (:func:`trajrisk.continuous.refine`).
    environment : Environment
        2D.
    nodes : int
        Gauss-Legendre nodes along each facet.

    Returns
    -------
    rates : ndarray, shape (T K + 1, F)
    """
    dist = refined.distribution
    S = dist.state_cov
    Pp = dist.position_map
    Pv = refined.velocity_map
    m = dist.mean
    vm = refined.velocity_mean
    Cpp = Pp @ S @ Pp.T  # (G, 2, 2)
    Cvp = Pv @ S @ Pp.T
    Cvv = Pv @ S @ np.swapaxes(Pv, 1, 2)
    det = np.linalg.det(Cpp)
    ok = det > 1e-30 * np.maximum(np.trace(Cpp, axis1=1, axis2=2), 1e-300) ** 2
    G = Cpp.shape[0]
    start, e, L, n = _facets(environment)
    F = start.shape[0]
    rates = np.zeros((G, F))
    if not ok.any():
        return rates
    g = np.flatnonzero(ok)
    inv = np.linalg.inv(Cpp[g])
    Bm = Cvp[g] @ inv  # regression of velocity on position
    Sv = Cvv[g] - Bm @ np.swapaxes(Cvp[g], 1, 2)
    x, w = np.polynomial.legendre.leggauss(nodes)
    for f in range(F):
        ee, vv, nn = e[f], start[f], n[f]
        # the most likely point of the facet's line and the conditional deviation along it
        prec = np.einsum("i,gij,j->g", ee, inv, ee)
        lstar = np.einsum("i,gij,gj->g", ee, inv, m[g] - vv) / prec
        width = 1.0 / np.sqrt(prec)
        lo = np.clip(lstar - 10 * width, 0.0, L[f])
        hi = np.clip(lstar + 10 * width, 0.0, L[f])
        half = 0.5 * (hi - lo)
        ell = lo[:, None] + half[:, None] * (x + 1.0)  # (g, nodes)
        y = vv + ell[..., None] * ee  # (g, nodes, 2)
        z = y - m[g][:, None]
        q = np.einsum("gki,gij,gkj->gk", z, inv, z)
        dens = np.exp(-0.5 * q) / (2 * np.pi * np.sqrt(det[g]))[:, None]
        mu = (vm[g] @ nn)[:, None] + np.einsum("i,gij,gkj->gk", nn, Bm, z)
        s = np.sqrt(np.maximum(np.einsum("i,gij,j->g", nn, Sv, nn), 0.0))[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(s > 0, mu * ndtr(mu / s) + s * np.exp(-0.5 * (mu / s) ** 2) / _SQRT2PI, np.maximum(mu, 0.0))
        rates[g, f] = half * np.einsum("k,gk->g", w, dens * r)
    return rates


def rice_bound(distribution, environment, points_per_step: int = 16, p0: float | None = None):
    """Rice's upper bound on the continuous-time collision probability of a smooth path.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        Of a model with a smooth intra-step law (the continuous-time double integrator).
    environment : Environment
        2D.
    points_per_step : int
        Time grid K per step (even; Simpson's rule).
    p0 : float, optional
        P(E_0) (computed from the start's mass if not given).

    Returns
    -------
    value : float
        min(1, P(E_0) + expected number of entries), its error estimate added.
    err : float
        The a-posteriori error estimate (module notes).
    """
    loop = require_intra_step(distribution, "smooth")
    if environment.dim != 2:
        raise ValueError(f"environment: Rice's bound is implemented in 2D, got dimension {environment.dim}")
    K = int(points_per_step)
    if K < 2 or K % 2:
        raise ValueError(f"points_per_step: Simpson's rule needs an even number >= 2, got {points_per_step!r}")
    ref = refine(distribution, K)
    rates = entry_rates(ref, environment).sum(axis=1)
    rates_c = entry_rates(ref, environment, nodes=12).sum(axis=1)
    T = distribution.T
    h = loop.law.duration / K  # (T,)
    r = rates.reshape(-1)
    steps = np.concatenate([r[: T * K].reshape(T, K), np.concatenate([r[K : T * K : K], r[-1:]])[:, None]], axis=1)  # (T, K+1)
    wsimp = np.ones(K + 1)
    wsimp[1:-1:2], wsimp[2:-1:2] = 4.0, 2.0
    simpson = float(np.sum(h[:, None] / 3 * wsimp * steps))
    wtrap = np.ones(K + 1)
    wtrap[0] = wtrap[-1] = 0.5
    trap = float(np.sum(h[:, None] * wtrap * steps))
    rc = rates_c.reshape(-1)
    steps_c = np.concatenate([rc[: T * K].reshape(T, K), np.concatenate([rc[K : T * K : K], rc[-1:]])[:, None]], axis=1)
    simpson_c = float(np.sum(h[:, None] / 3 * wsimp * steps_c))
    err = abs(simpson - trap) + abs(simpson - simpson_c)
    if p0 is None:
        from ..events import obstacle_masses

        pl, el = obstacle_masses(distribution, environment)
        p0 = float(pl[0].sum() + el[0].sum())
    return float(min(1.0, p0 + simpson + err)), float(err)
