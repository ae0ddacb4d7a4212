"""The slicing kernel for the Gaussian mass of a 3D polytope that the compiled
double fan (trajrisk._ck3) replaced, kept as a reference for the tests: each
section's 2D mass exact, Gauss-Legendre between the vertices' levels."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from trajrisk.gaussian import std_polygon_mass
from trajrisk.gaussian._frames import EPS, TWO_PI


def _polytope_edges(vertices: np.ndarray) -> np.ndarray:
    """Vertex pairs (E, 2) that are edges of the hull's triangulated facets
    (diagonals of coplanar facets included: their slice points lie on the
    slice polygon's boundary, so they are harmless)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(vertices)
    tri = hull.simplices
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)


def _slice_polygons(W, edges, c):
    """Sections {z in hull(W) : z_0 = c} as ccw polygons in (z_1, z_2).

    W (N, V, 3), edges (E, 2), c (N, Q). Returns (N, Q, E, 2), padded.
    """
    a = W[:, edges[:, 0], :]  # (N, E, 3)
    b = W[:, edges[:, 1], :]
    a0, b0 = a[:, None, :, 0], b[:, None, :, 0]
    cc = c[:, :, None]
    crossing = (a0 - cc) * (b0 - cc) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(crossing, (cc - a0) / (b0 - a0), 0.0)
    pts = a[:, None, :, 1:] + lam[..., None] * (b[:, None, :, 1:] - a[:, None, :, 1:])  # (N, Q, E, 2)
    cnt = crossing.sum(axis=2)
    cen = np.sum(np.where(crossing[..., None], pts, 0.0), axis=2) / np.maximum(cnt, 1)[..., None]
    ang = np.arctan2(pts[..., 1] - cen[..., None, 1], pts[..., 0] - cen[..., None, 0])
    ang = np.where(crossing, ang, np.inf)
    order = np.argsort(ang, axis=2)
    pts = np.take_along_axis(pts, order[..., None], axis=2)
    k = np.arange(edges.shape[0])
    lastidx = np.maximum(cnt - 1, 0)[..., None, None].repeat(2, -1)
    last = np.take_along_axis(pts, lastidx, axis=2)
    pts = np.where((k[None, None, :] < cnt[..., None])[..., None], pts, last)
    return np.where((cnt >= 3)[..., None, None], pts, 0.0), cnt >= 3


_GL3_HI = np.polynomial.legendre.leggauss(12)
_GL3_LO = np.polynomial.legendre.leggauss(8)


def _std_polytope_mass_3d(W, edges, R=9.0):
    """Standard normal mass of hull(W), W (N, V, 3), by slicing along z_0
    : P = int phi(z_0) M_2(section(z_0)) dz_0,
    M_2 exact (:func:`std_polygon_mass`). Pieces between the vertices'
    z_0 (where the section is an analytic function of z_0), cut further to
    width <= 1 and to [-R, R]; 12-point Gauss-Legendre on each piece, error
    estimated as |Q12 - Q8| (the 8-point result's error, a bound of the 12-point
    one's for these analytic integrands) plus 2 Phi(-R) plus rounding."""
    N = W.shape[0]
    z0 = W[..., 0]
    lo = np.clip(z0.min(axis=1), -R, R)
    hi = np.clip(z0.max(axis=1), -R, R)
    grid = np.arange(-R, R + 0.5, 1.0)
    br = np.concatenate([np.clip(z0, lo[:, None], hi[:, None]), np.clip(np.broadcast_to(grid, (N, grid.size)), lo[:, None], hi[:, None])], axis=1)
    br = np.sort(br, axis=1)
    a, b = br[:, :-1], br[:, 1:]
    half = 0.5 * (b - a)
    mid = 0.5 * (a + b)
    out = []
    for x, w in (_GL3_HI, _GL3_LO):
        c = (mid[..., None] + half[..., None] * x).reshape(N, -1)  # (N, P*n)
        polys, ok = _slice_polygons(W, edges, c)
        M, Me = std_polygon_mass(polys.reshape(-1, edges.shape[0], 2))
        M = np.where(ok.reshape(-1), M, 0.0).reshape(N, -1, x.size)
        Me = np.where(ok.reshape(-1), Me, 0.0).reshape(N, -1, x.size)
        phi = np.exp(-0.5 * c.reshape(N, -1, x.size) ** 2) / math.sqrt(TWO_PI)
        wt = half[..., None] * w * phi
        out.append((np.sum(wt * M, axis=(1, 2)), np.sum(wt * Me, axis=(1, 2))))
    (q_hi, e_hi), (q_lo, _) = out
    err = np.abs(q_hi - q_lo) + e_hi + 2.0 * ndtr(-R) + 16 * EPS * np.abs(q_hi)
    return np.clip(q_hi, 0.0, 1.0), err
