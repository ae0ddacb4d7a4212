"""Gaussian masses of convex polytopes under degenerate (rank-deficient) laws.

A Gaussian vector x = m + L xi, L (k, r), xi ~ N(0, I_r), lies in the convex
polytope {x : A x >= b} exactly when xi lies in {xi : (A L) xi >= b - A m},
a convex polytope of the r-dimensional space that carries the mass. So a
degenerate law (a robot on rails, a known coordinate, a pair of steps whose
joint covariance is singular) needs no approximation: the mass is that of a
standard normal on an interval (r = 1), a polygon (r = 2, Owen's T) or a 3D
polytope (r = 3), each exact up to rounding.

Where the law was made singular by dropping thin directions (eigenvalues
below ``RANK_TOL`` but above rounding, :func:`trajrisk._linalg.dropped_eigenvalue`),
x = x' + e with x' = m + L xi the singular law computed with and e normal
of covariance D, largest eigenvalue ``dropped`` (e need not be independent
of x': a projection x' = x - w w^T (x - m) serves as well), and
|e| <= rho except with probability DROP_TAIL (rho^2 = dropped times the
chi-square quantile). Then A x' >= b + rho |A| implies A x >= b, which
implies A x' >= b - rho |A|: the masses of the shrunk and the grown
polytope under the singular law bracket the mass under the law given
(their midpoint is the value, half their gap plus DROP_TAIL is added to the
error). Without this a covariance with an eigenvalue 1e-13 times its
largest gave the mass of its singular part with a rounding-sized error,
off by 1e-3 of the value on polygons as thin as its thin direction.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from .._linalg import DROP_TAIL, drop_radius
from ._frames import EPS, bracket, clip_halfplane
from ._polygon import std_polygon_mass

__all__ = ["degenerate_mass"]

# The standard normal mass beyond radius 38 is below 1e-300: polytopes are
# clipped to this box (their unbounded directions), at no cost in accuracy.
_R = 38.0


def _interval(G, h):
    """P(g_j z >= h_j for all j), z ~ N(0, 1); G, h (N, M)."""
    tiny = np.abs(G) <= 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        bnd = h / G
    lo = np.max(np.where(~tiny & (G > 0), bnd, -np.inf), axis=1)
    hi = np.min(np.where(~tiny & (G < 0), bnd, np.inf), axis=1)
    ok = np.all(~tiny | (h <= 0), axis=1) & (hi > lo)
    p = np.where(lo >= 0, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))
    return np.where(ok, np.maximum(p, 0.0), 0.0), np.full(G.shape[0], 1e-15)


def _polygon(G, h):
    """P(G xi >= h), xi ~ N(0, I_2): the box [-R, R]^2 clipped by each half-plane."""
    N, M, _ = G.shape
    P = np.broadcast_to(np.array([[-_R, -_R], [_R, -_R], [_R, _R], [-_R, _R]]), (N, 4, 2)).copy()
    norms = np.linalg.norm(G, axis=2)
    for j in range(M):
        n = norms[:, j]
        live = n > 1e-300
        unit = np.where(live[:, None], G[:, j] / np.where(live, n, 1.0)[:, None], np.array([0.0, 0.0]))
        # a vanishing row is a condition on the mean alone: keep all (h <= 0) or nothing
        c = np.where(live, h[:, j] / np.where(live, n, 1.0), np.where(h[:, j] <= 0, -np.inf, np.inf))
        c = np.clip(c, -2 * _R, 2 * _R)
        P, _ = clip_halfplane(P, unit, c)
    p, err = std_polygon_mass(P)
    return p, err + 4 * EPS


def _polytope3(G, h):
    """P(G xi >= h), xi ~ N(0, I_3): the polytope from its half-spaces (scipy's
    half-space intersection), then the 3D mass kernel. (Rebuilt from
    Qhull's vertices alone, a thin polytope kept two facets 3.5e-6 apart in
    normal where it has one, and the kernel gave 0 for 2.5e-7.)"""
    from .._ck3 import polytope_mass
    from ..geometry import Polytope

    N = G.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    box_A = np.vstack([np.eye(3), -np.eye(3)])
    box_b = np.full(6, -_R)
    for i in range(N):
        A = np.vstack([G[i], box_A])
        b = np.concatenate([h[i], box_b])
        norms = np.linalg.norm(A, axis=1)
        keep = norms > 1e-300
        if np.any(~keep & (b > 0)):
            continue  # a condition on the mean alone fails: no mass
        try:
            poly = Polytope.from_halfspaces(A[keep] / norms[keep, None], b[keep] / norms[keep])
        except ValueError:
            continue  # empty or flat: no mass
        pi, ei = polytope_mass(np.zeros((1, 3)), np.eye(3)[None], poly)
        p[i], err[i] = pi[0], ei[0]
    return p, err


def _mass(G, h, r):
    """P(G xi >= h), xi ~ N(0, I_r): (p, err)."""
    if r == 0:
        return np.all(h <= 0, axis=1).astype(float), np.zeros(h.shape[0])
    if r == 1:
        return _interval(G[..., 0], h)
    if r == 2:
        return _polygon(G, h)
    if r == 3:
        return _polytope3(G, h)
    raise ValueError(f"factor: rank {r} is not degenerate here (at most 3)")


def degenerate_mass(mean, factor, A, b, dropped=None):
    """P(A x >= b) for x = mean + factor xi + e, xi ~ N(0, I_r), r <= 3, and e
    the directions dropped from the law (none, or of variance at most
    ``dropped``; see the module's note).

    Parameters
    ----------
    mean : ndarray, shape (N, k)
    factor : ndarray, shape (N, k, r)
        L with L L^T the covariance of x (its rank r: 0 to 3) but for e.
    A : ndarray, shape (N, M, k)
        Rows of the constraints, which together describe a convex polytope
        (e.g. the obstacles at two steps, stacked block-diagonally).
    b : ndarray, shape (N, M)
    dropped : ndarray, shape (N,) or (N, j), optional
        Largest eigenvalue of e's covariance (:func:`trajrisk._linalg.dropped_eigenvalue`),
        or of each of j parts e = e_1 + ... + e_j (their pads add up, and
        their tails).

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error: rounding, plus the bracket of the
        dropped directions.
    """
    r = factor.shape[2]
    h = b - np.einsum("nmk,nk->nm", A, mean)
    G = np.einsum("nmk,nkr->nmr", A, factor)
    p, err = _mass(G, h, r)
    if dropped is None or not np.any(np.asarray(dropped) > 0):
        return p, err
    d = np.asarray(dropped, dtype=float)
    d = d[:, None] if d.ndim == 1 else d
    i = np.flatnonzero(np.any(d > 0, axis=1))
    parts = np.count_nonzero(d[i] > 0, axis=1)
    rho = np.sum(drop_radius(d[i], mean.shape[1]), axis=1)
    pad = rho[:, None] * np.linalg.norm(A[i], axis=2)
    lo, elo = _mass(G[i], h[i] + pad, r)  # the shrunk polytope: inside for every e within rho
    hi, ehi = _mass(G[i], h[i] - pad, r)  # the grown one
    p, err = p.copy(), err.copy()
    p[i], err[i] = bracket(lo, elo, hi, ehi, parts * DROP_TAIL)
    return p, err
