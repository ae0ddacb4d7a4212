"""The Gaussian mass of a convex 3D polytope.

Whitened, P(z in P) = int phi(z_0) M_2(section at z_0) dz_0 with the exact 2D
mass M_2 of each section (:mod:`._polygon`); degenerate covariances reduce
to the section by the Gaussian's plane or line.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from .._linalg import psd_eig
from .._validate import check_batch
from ..geometry import Polytope
from ._frames import EPS, TWO_PI
from ._polygon import std_polygon_mass

__all__ = ["polytope_mass_3d", "as_polytope"]


def as_polytope(polytope, d: int):
    """A :class:`~trajrisk.geometry.Polytope` of dimension ``d`` from a
    Polytope or its vertices (V, d)."""
    if isinstance(polytope, Polytope):
        if polytope.dim != d:
            raise ValueError(f"polytope: has dimension {polytope.dim}, expected {d}")
        return polytope
    return Polytope.from_vertices(polytope)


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


def _whiten_nd(X, mean, cov):
    """Eigen-whitening of vertices X (N, V, d) for N(mean, cov).

    Returns Z (N, V, d) in the eigenbasis of cov (ascending eigenvalues),
    scaled to unit variance along the positive eigen-directions (the null
    directions, first, unscaled), and the rank (N,)."""
    lam, U = psd_eig(cov, "cov")
    pos = lam > 0
    scale = np.where(pos, 1.0 / np.sqrt(np.where(pos, lam, 1.0)), 1.0)
    Z = np.einsum("nvk,nkj->nvj", X - mean[:, None, :], U) * scale[:, None, :]
    return Z, pos.sum(axis=1)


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


def polytope_mass_3d(mean, cov, polytope):
    """Gaussian mass of one convex 3D polytope for a batch of Gaussians.

    Slicing along a whitened axis with Gauss-Legendre on each piece of
    phi(z_0) times the exact 2D mass of the section (the paper's p_{t,l},
    Appendix). A zero covariance gives the
    indicator of the closed polytope; a rank-2 covariance the exact 2D mass
    of the section by the plane of the Gaussian; a rank-1 covariance the mass
    of the 1D interval.

    Parameters
    ----------
    mean : array_like, shape (N, 3)
    cov : array_like, shape (N, 3, 3)
    polytope : Polytope or array_like, shape (V, 3)
        The polytope (or its vertices), shared by the batch.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    polytope = as_polytope(polytope, 3)
    mean, cov, _ = check_batch(mean, cov, polytope.vertices, 3)
    return _polytope_mass_3d(mean, cov, polytope)


def _polytope_mass_3d(mean, cov, polytope):
    """:func:`polytope_mass_3d` on checked arrays."""
    verts, edges, A, b = polytope.vertices, polytope.facets.edges, polytope.A, polytope.b
    N = mean.shape[0]
    X = np.broadcast_to(verts, (N,) + verts.shape)
    Z, rank = _whiten_nd(X, mean, cov)
    p = np.zeros(N)
    err = np.zeros(N)
    r0 = rank == 0
    if r0.any():
        p[r0] = np.all(mean[r0] @ A.T >= b - 1e-12 * (1 + np.abs(b)), axis=1).astype(float)
    r3 = rank == 3
    if r3.any():
        p[r3], err[r3] = _std_polytope_mass_3d(Z[r3], edges)
    r2 = rank == 2
    if r2.any():
        # eigh is ascending: axis 0 is the null direction; section at z_0 = 0
        polys, ok = _slice_polygons(Z[r2], edges, np.zeros((int(r2.sum()), 1)))
        M, Me = std_polygon_mass(polys[:, 0])
        p[r2], err[r2] = np.where(ok[:, 0], M, 0.0), np.where(ok[:, 0], Me, 0.0)
    r1 = rank == 1
    if r1.any():
        lam, U = psd_eig(cov[r1])
        u = U[:, :, -1] * np.sqrt(lam[:, -1:])
        c = b[None, :] - mean[r1] @ A.T  # need (A u) z >= c
        dd = u @ A.T
        par = np.abs(dd) <= 1e-14 * np.linalg.norm(u, axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            bnd = c / dd
        lo = np.max(np.where(~par & (dd > 0), bnd, -np.inf), axis=1)
        hi = np.min(np.where(~par & (dd < 0), bnd, np.inf), axis=1)
        okk = np.all(~par | (c <= 0), axis=1) & (hi > lo)
        pp = np.where(lo >= 0, ndtr(-lo) - ndtr(-hi), ndtr(hi) - ndtr(lo))
        p[r1] = np.where(okk, np.maximum(pp, 0.0), 0.0)
        err[r1] = 1e-15
    return p, err
