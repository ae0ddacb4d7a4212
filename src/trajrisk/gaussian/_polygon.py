"""The Gaussian mass of a convex polygon, exact via Owen's T function.

Whiten (x = m + L z), so that the polygon stays convex and counter-clockwise
and z ~ N(0, I); fan it into triangles from the origin; each edge
contributes a difference of two sectors (Owen 1956), computed with full
relative accuracy (:mod:`._owens`). This is the paper's p_{t,l}
(Appendix, eq. p_tl final), computed exactly instead of by a randomized
lattice rule.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from .._linalg import DROP_TAIL, ROUNDING_TOL, drop_radius
from .._validate import check_batch
from ._frames import (EPS, TWO_PI, bracket, chol2, cov_rank2, eig2, inside_closed, small_eig2, unit_halfplanes, whiten2,
                      whitening_shift)
from ._owens import sector_mass

__all__ = ["std_polygon_mass", "polygon_mass", "polygon_mass_bound"]

# Polygons beyond an edge line at distance > _UNDERFLOW_H have a mass below
# Phi(-37.5) = 4.6e-308, under the smallest normal double.
_UNDERFLOW_H = 37.5
_PHI_UNDERFLOW = float(ndtr(-_UNDERFLOW_H))
#: An edge whose line passes within SNAP_ULPS ulps of its ends' distance of
#: the origin is taken through it (``_ck._polygon2d`` does the same).
SNAP_ULPS = 4.0


def _tail_diff(lo, hi):
    """Phi(hi) - Phi(lo) (lo <= hi) from the smaller tails (relative accuracy
    far out), rounded up, at most 1."""
    d = np.where(lo > 0, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))
    return np.minimum(d * (1.0 + 8.0 * EPS), 1.0)


def std_polygon_mass(w: np.ndarray, shift: np.ndarray | None = None):
    """Standard normal mass of convex polygons, exact via Owen's T.

    Fan the polygon into triangles from the origin: each
    edge with outward offset h and tangent coordinates t1 < t2 of its ends
    contributes T(h, t2/h) - T(h, t1/h), and P = W - sum of contributions,
    W = 1 (origin inside), 0 (outside), interior angle / 2 pi (on the
    boundary, where edges with h = 0 are dropped). Each edge term is split at
    the foot of the perpendicular into non-negative sector masses
    (:func:`._owens.sector_mass`), so the only subtractions left are between
    magnitudes of the size of the result (Owen 1956 for T).

    Parameters
    ----------
    w : ndarray, shape (N, V, 2)
        Counter-clockwise vertices (padding by repeating a vertex is fine).
    shift : ndarray, shape (N,), optional
        How far each polygon's vertices may lie from those of the polygon
        whose mass is asked (the rounding of its whitening,
        :func:`._frames.whitening_shift`). The masses differ by at most the
        standard normal mass of the points within ``shift`` of the boundary
        (support functions move by at most the shift), which the sum over
        the edges of the mass of the rectangles [t1 - s, t2 + s] x
        [h - s, h + s] in each edge's frame bounds: 2 s phi(max(|h| - s, 0))
        (Phi(t2 + s) - Phi(t1 - s)) each; it is added to ``err``.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the error: a few hundred ulps of the terms summed, plus
        the shift's bound.
    """
    w = np.asarray(w, dtype=float)
    # Polygons beyond an edge line at distance > _UNDERFLOW_H have a mass
    # below Phi(-37.5) = 4.6e-308, under the smallest normal double: return 0
    # with that bound as the error, without the tail quadrature.
    _, off = unit_halfplanes(w)
    hmax = np.max(off, axis=1)
    far = hmax > _UNDERFLOW_H
    if far.any():
        p = np.zeros(w.shape[0])
        err = np.where(far, _PHI_UNDERFLOW, 0.0)
        if shift is not None:
            err[far] = np.maximum(err[far], ndtr(-(hmax[far] - shift[far])))
        if (~far).any():
            p[~far], err[~far] = std_polygon_mass(w[~far], None if shift is None else shift[~far])
        return p, err
    q = np.roll(w, -1, axis=1)
    e = q - w
    elen = np.hypot(e[..., 0], e[..., 1])
    valid = elen > 0
    safe = np.where(valid, elen, 1.0)
    tx, ty = e[..., 0] / safe, e[..., 1] / safe
    # outward normal of a ccw polygon is the right normal (ty, -tx)
    h = w[..., 0] * ty - w[..., 1] * tx  # > 0 when the origin is on the inner side
    # an edge line through the origin within the rounding of h (4 ulps of
    # its ends' distance: the origin at a vertex, or on an edge) is taken
    # through it, so that both edges at such a vertex see the origin on
    # their line and W is the interior angle; the line moves by at most
    # twice that, and the mass by at most the band's 2 d phi(0) (counted)
    rho = np.maximum(np.hypot(w[..., 0], w[..., 1]), np.hypot(q[..., 0], q[..., 1]))
    snap = valid & (h != 0) & (np.abs(h) <= SNAP_ULPS * EPS * rho)
    h = np.where(snap, 0.0, h)
    t1 = w[..., 0] * tx + w[..., 1] * ty
    t2 = q[..., 0] * tx + q[..., 1] * ty
    use = valid & (h != 0)
    ha = np.abs(h[use])
    a1, a2 = t1[use], t2[use]
    # pieces on each side of the foot, mirrored to t >= 0
    lo = np.concatenate([np.maximum(a1, 0.0), np.maximum(-a2, 0.0)])
    hi = np.concatenate([np.maximum(a2, 0.0), np.maximum(-a1, 0.0)])
    F, mag = sector_mass(np.concatenate([ha, ha]), lo, hi)
    n = ha.size
    Fe = F[:n] + F[n:]
    sgn = np.sign(h[use])
    terms = np.zeros(h.shape)
    mags = np.zeros(h.shape)
    terms[use] = sgn * Fe
    mags[use] = mag[:n] + mag[n:]
    inside = np.all(h >= 0, axis=1) | ~np.any(valid, axis=1)
    # a polygon with no edge of positive length (a point: e.g. a clip that emptied it) has no mass
    strict_in = np.all(np.where(valid, h > 0, True), axis=1) & valid.any(axis=1)
    outside = np.any(valid & (h < 0), axis=1)
    W = np.where(strict_in, 1.0, 0.0)
    boundary = inside & ~strict_in & ~outside
    if boundary.any():
        # angle subtended by the edges not through the origin
        wb, qb = w[boundary], q[boundary]
        ang = np.arctan2(wb[..., 0] * qb[..., 1] - wb[..., 1] * qb[..., 0], np.einsum("nvk,nvk->nv", wb, qb))
        W[boundary] = np.sum(np.where(use[boundary], ang, 0.0), axis=1) / TWO_PI
    S = terms.sum(axis=1)
    p = W - S
    err = 400.0 * EPS * mags.sum(axis=1) + 4.0 * EPS * W
    if snap.any():
        # the band of a snapped edge: 2 d phi(0) (Phi(t2 + d) - Phi(t1 - d)), d = 2 SNAP_ULPS eps rho
        d = 2.0 * SNAP_ULPS * EPS * rho
        err = err + np.sum(np.where(snap, 2.0 * d / math.sqrt(TWO_PI) * _tail_diff(t1 - d, t2 + d), 0.0), axis=1)
    if shift is not None:
        s = np.asarray(shift, dtype=float)[:, None]
        band = 2.0 * s * np.exp(-0.5 * np.maximum(np.abs(h) - s, 0.0) ** 2) / math.sqrt(TWO_PI)
        err = err + np.sum(np.where(valid, band * _tail_diff(t1 - s, t2 + s), 0.0), axis=1)
    return np.clip(p, 0.0, 1.0), err


def _interval_mass(m, sigma_u, verts, pad=0.0):
    """P(m + s Z in polygon), Z ~ N(0, 1), s u = sigma_u (N, 2): a 1D interval.

    Each edge v_i -> v_{i+1} with (unnormalized) inward normal n_i gives
    n_i.(m - v_i) + (n_i.sigma_u) Z >= 0; the mass is Phi(hi) - Phi(lo),
    evaluated on the side of the smaller tail. With ``pad`` (N,), each edge
    line moves inward by it (outward where negative).
    """
    e = np.roll(verts, -1, axis=1) - verts
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    c = np.einsum("nvk,nvk->nv", n, m[:, None, :] - verts) - np.asarray(pad)[..., None] * np.hypot(n[..., 0], n[..., 1])
    d = np.einsum("nvk,nk->nv", n, sigma_u)
    scale = np.hypot(n[..., 0], n[..., 1]) * np.hypot(sigma_u[:, 0], sigma_u[:, 1])[:, None]
    par = np.abs(d) <= 1e-14 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        bnd = -c / d
    lo = np.max(np.where(~par & (d > 0), bnd, -np.inf), axis=1)
    hi = np.min(np.where(~par & (d < 0), bnd, np.inf), axis=1)
    ok = np.all(~par | (c >= 0), axis=1) & (hi > lo)
    p = np.where(lo >= 0, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))
    return np.where(ok, np.maximum(p, 0.0), 0.0)


def polygon_mass_bound(mean, cov, vertices):
    """Cheap rigorous upper bound of the Gaussian mass of convex polygons.

    Phi(-h) for the edge line that separates the polygon from the mean and
    lies farthest from it in the whitened frame (the polygon is inside that
    half-plane); 1 where the mean is inside, or the covariance is singular.

    Parameters
    ----------
    mean : ndarray, shape (N, 2)
    cov : ndarray, shape (N, 2, 2)
    vertices : ndarray, shape (N, V, 2)
        Counter-clockwise, padded by repeating a vertex.

    Returns
    -------
    ub : ndarray, shape (N,)
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    vertices = np.asarray(vertices, dtype=float)
    ub = np.ones(mean.shape[0])
    a, c = cov[:, 0, 0], cov[:, 1, 1]
    det = a * c - cov[:, 0, 1] * cov[:, 1, 0]
    pd = (a > 0) & (det > 1e-12 * np.maximum(a * c, 1e-300))
    if pd.any():
        l11, l21, l22 = chol2(cov[pd])
        W = whiten2(vertices[pd], mean[pd], l11, l21, l22)
        _, off = unit_halfplanes(W)
        # > 0: the mean violates that edge by h (less the whitening's rounding)
        h = np.max(off, axis=1) - whitening_shift(vertices[pd], mean[pd], l21, l22, W)
        ub[pd] = np.where(h > 0, ndtr(-h), 1.0)
    return ub


def polygon_mass(mean, cov, vertices):
    """Gaussian mass of convex polygons, P(x in P_i) for x ~ N(mean_i, cov_i).

    Exact via Owen's T on the whitened polygon (Owen 1956;
    it computes the paper's p_{t,l}, Appendix eq. p_tl final). A zero
    covariance gives the indicator of the closed polygon; a rank-one
    covariance (smallest eigenvalue at most ``RANK_TOL`` = 1e-12 times the
    largest) the exact mass of the 1D interval cut out of the line
    m + sigma u Z, bracketed by the polygon shrunk and grown by the thin
    direction's reach where that eigenvalue is more than rounding
    (:mod:`._degenerate`).

    Parameters
    ----------
    mean : array_like, shape (N, 2)
    cov : array_like, shape (N, 2, 2)
        Symmetric positive semidefinite.
    vertices : array_like, shape (N, V, 2) or (V, 2)
        Counter-clockwise vertices of convex polygons, padded by repeating
        the last vertex.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error (rounding, relative ~1e-13 far in the
        tail; the whitening's; a dropped thin direction's bracket).
    """
    mean, cov, vertices = check_batch(mean, cov, vertices, 2)
    return _polygon_mass(mean, cov, vertices)


def _polygon_mass(mean, cov, vertices):
    """:func:`polygon_mass` on checked arrays (vertices (N, V, 2))."""
    N = mean.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    rank, hi = cov_rank2(cov)
    r0 = rank == 0
    if r0.any():
        p[r0] = inside_closed(mean[r0], vertices[r0]).astype(float)
    r1 = rank == 1
    if r1.any():
        _, _, v = eig2(cov[r1])
        lo1 = small_eig2(cov[r1])[0]  # (a few ulps of itself, from the accurate determinant)
        su = np.sqrt(hi[r1])[:, None] * v
        p[r1] = _interval_mass(mean[r1], su, vertices[r1])
        err[r1] = 1e-15 + 64 * EPS * p[r1]
        # a thin direction that is not rounding (._degenerate): the masses of the
        # polygon shrunk and grown by rho bracket the one under the cov given
        thin = lo1 > ROUNDING_TOL * hi[r1]
        if thin.any():
            j = np.flatnonzero(r1)[thin]
            rho = drop_radius(lo1[thin], 2)
            a = _interval_mass(mean[j], su[thin], vertices[j], rho)
            b = _interval_mass(mean[j], su[thin], vertices[j], -rho)
            p[j], err[j] = bracket(a, 2e-15 + 64 * EPS * a, b, 2e-15 + 64 * EPS * b, DROP_TAIL)
    r2 = rank == 2
    if r2.any():
        l11, l21, l22 = chol2(cov[r2])
        w = whiten2(vertices[r2], mean[r2], l11, l21, l22)
        # the whitening's rounding counted (it grows with the condition number)
        p[r2], err[r2] = std_polygon_mass(w, whitening_shift(vertices[r2], mean[r2], l21, l22, w))
    return p, err
