"""Small geometry and linear algebra of 2D Gaussians and convex polygons.

Closed forms over stacks of 2x2 matrices (Cholesky factors, eigenvalues,
rank), whitening of polygon vertices, and vectorized polygon operations
(half-planes, clipping, point-in-polygon, edge frames). Shared by the mass
kernels of this package.
"""

from __future__ import annotations

import math

import numpy as np

from .._exact import det2_accurate, solve2_accurate
from .._linalg import PSD_TOL, RANK_TOL

EPS = float(np.finfo(float).eps)
TWO_PI = 2.0 * math.pi

def chol2(S):
    """Lower Cholesky factors of a stack of SPD 2x2 matrices, closed form.

    l22 = sqrt(det / s11) with the determinant from :func:`det2_accurate`
    (not s22 - l21^2, which loses digits in proportion to the condition
    number): every factor within 4 ulps, so that the whitening's rounding is
    as :func:`whitening_shift` bounds it."""
    s11, s21 = S[..., 0, 0], S[..., 1, 0]
    l11 = np.sqrt(s11)
    l21 = s21 / l11
    det = det2_accurate(s11, S[..., 1, 1], s21, s21)
    with np.errstate(divide="ignore", invalid="ignore"):
        l22 = np.sqrt(np.maximum(det, 0.0) / s11)
    return l11, l21, np.where(s11 > 0, l22, 0.0)


def bracket(lo, elo, hi, ehi, tail):
    """The value and error of a mass known to lie between the masses lo and
    hi (errors elo, ehi; ``tail`` the probability left out): the midpoint,
    and half the gap plus the larger error and the tail (the dropped thin
    directions of ``._degenerate``)."""
    hi = np.maximum(hi, lo)
    return 0.5 * (lo + hi), 0.5 * (hi - lo) + np.maximum(elo, ehi) + tail


def small_eig2(S):
    """The small eigenvalue of 2x2 symmetric PSD S (N, 2, 2) from the accurate
    determinant (det / hi: a few ulps of itself, however small, where
    :func:`eig2_values` is within eps of hi), clipped at 0; the large one;
    and the unit eigenvector of the small one (N, 2)."""
    _, hi, v = eig2(S)
    det = det2_accurate(S[:, 0, 0], S[:, 1, 1], S[:, 0, 1], S[:, 1, 0])
    lo = np.where(hi > 0, np.maximum(det, 0.0) / np.where(hi > 0, hi, 1.0), 0.0)
    return lo, hi, np.stack([-v[:, 1], v[:, 0]], axis=1)


def whiten2(pts, m, l11, l21, l22):
    """L^-1 (pts - m) for pts (N, V, 2), m (N, 2)."""
    d = pts - m[:, None, :]
    z1 = d[..., 0] / l11[:, None]
    z2 = (d[..., 1] - l21[:, None] * z1) / l22[:, None]
    return np.stack([z1, z2], axis=-1)


def whiten2_accurate(pts, m, l11, l21, l22):
    """:func:`whiten2` compensated (``_exact.solve2_accurate``): each whitened
    coordinate within a few ulps however ill-conditioned L is (the pairs'
    whitening, which counts no shift)."""
    c = lambda x: x[:, None]  # noqa: E731
    z1, z2 = solve2_accurate(pts[..., 0], pts[..., 1], c(m[:, 0]), c(m[:, 1]), c(l11), c(l21), c(l22))
    return np.stack([z1, z2], axis=-1)


def whitening_shift(pts, m, l21, l22, w):
    """Bound on how far the computed whitened points w = whiten2(pts, m,
    *chol2(S)) (N, V, 2) lie from the exact L^-1 (pts - m), per polygon
    (N,): the largest over its vertices.

    First-order rounding analysis (unit roundoff u = EPS / 2), with
    chol2's factors within 4 ulps: z1 = d1 / l11 errs by 3u |z1| (d = pts -
    m, l11, the division), z2 = (d2 - l21 z1) / l22 by u (|d2| + 6 |l21 z1|)
    / l22 + 6u |z2|; the bound doubles that (for the second-order terms
    and this computation's own rounding). The (|d2| + |l21 z1|) / l22 term
    grows like the square root of the condition number: it is the point's
    distance from the mean over the smaller axis."""
    d2 = np.abs(pts[..., 1] - m[:, None, 1])
    z1, z2 = np.abs(w[..., 0]), np.abs(w[..., 1])
    a = np.abs(l21)[:, None] * z1
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = EPS * (3.0 * z1 + 6.0 * z2 + (d2 + 6.0 * a) / l22[:, None])
    return np.max(np.where(np.isfinite(shift), shift, np.inf), axis=1)


def eig2_values(S):
    """Eigenvalues (lo, hi) of 2x2 symmetric S."""
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    hi = 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
    pos = hi > 0
    lo = np.where(pos, (a * c - b * b) / np.where(pos, hi, 1.0), 0.0)  # product form: accurate small eigenvalue
    return lo, hi


def eig2(S):
    """Eigenvalues (lo, hi) and the unit eigenvector of hi of 2x2 symmetric S."""
    lo, hi = eig2_values(S)
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    # eigenvector of hi: (b, hi - a) or (hi - c, b), whichever is larger
    v1 = np.stack([b, hi - a], -1)
    v2 = np.stack([hi - c, b], -1)
    n1 = np.hypot(v1[..., 0], v1[..., 1])
    n2 = np.hypot(v2[..., 0], v2[..., 1])
    v = np.where((n1 >= n2)[..., None], v1, v2)
    nv = np.maximum(n1, n2)
    v = np.where((nv > 0)[..., None], v / np.where(nv > 0, nv, 1.0)[..., None], np.array([1.0, 0.0]))
    return lo, hi, v



def clip_halfplane(P, n, c):
    """Clip convex polygons to {z : n . z >= c} (Sutherland-Hodgman, vectorized).

    P (N, V, 2) ccw, n (N, 2), c (N,). Returns (Q (N, V + 1, 2), empty (N,)),
    Q ccw and padded by repeating a vertex.
    """
    N, V, _ = P.shape
    s = np.einsum("nvk,nk->nv", P, n) - c[:, None]
    Pn = np.roll(P, -1, axis=1)
    sn = np.roll(s, -1, axis=1)
    ins, insn = s >= 0, sn >= 0
    cross = ins != insn
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(cross, s / (s - sn), 0.0)
    X = P + lam[..., None] * (Pn - P)
    cand = np.stack([X, Pn], axis=2).reshape(N, 2 * V, 2)
    mask = np.stack([cross, insn], axis=2).reshape(N, 2 * V)
    order = np.argsort(~mask, axis=1, kind="stable")
    cand = np.take_along_axis(cand, order[..., None], axis=1)
    count = mask.sum(axis=1)
    k = np.arange(2 * V)[None, :]
    last = np.take_along_axis(cand, np.maximum(count - 1, 0)[:, None, None].repeat(2, -1), axis=1)
    cand = np.where((k < count[:, None])[..., None], cand, last)
    return cand[:, : V + 1], count == 0


def unit_halfplanes(w):
    """Unit inward normals (N, V, 2) and offsets (N, V) of ccw polygons w; zero
    edges get offset -inf (never active)."""
    e = np.roll(w, -1, axis=1) - w
    L = np.hypot(e[..., 0], e[..., 1])
    ok = L > 0
    Ls = np.where(ok, L, 1.0)
    nrm = np.stack([-e[..., 1] / Ls, e[..., 0] / Ls], axis=-1)
    b = np.where(ok, np.einsum("nvk,nvk->nv", nrm, w), -np.inf)
    return nrm, b


def cov_rank2(cov):
    """Classify 2x2 covariances: 0 (zero), 1 (rank one), 2 (nonsingular).

    The rank decision uses the package's one tolerance
    (:data:`trajrisk._linalg.RANK_TOL`); an eigenvalue below ``-PSD_TOL``
    times the largest is an error.

    Returns
    -------
    rank : ndarray of int, shape (N,)
    hi : ndarray, shape (N,)
        Largest eigenvalue.
    """
    lo, hi = eig2_values(cov)
    scale = np.abs(cov).max(axis=(1, 2))
    bad = (lo < -PSD_TOL * np.maximum(hi, 1e-300)) | (hi < -PSD_TOL * scale) | (np.minimum(cov[:, 0, 0], cov[:, 1, 1]) < -PSD_TOL * scale)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"cov: cov[{i}] is not positive semidefinite")
    rank = np.where(hi <= 0, 0, np.where(lo <= RANK_TOL * hi, 1, 2))
    return rank, hi


def inside_closed(m, verts):
    """Whether points m (N, 2) lie in the closed ccw polygons verts (N, V, 2)."""
    e = np.roll(verts, -1, axis=1) - verts
    r = m[:, None, :] - verts
    cross = e[..., 0] * r[..., 1] - e[..., 1] * r[..., 0]
    return np.all(cross >= 0, axis=1)


def edge_frames(P):
    """Per edge of ccw polygons P (N, V, 2): outward unit normal (N, V, 2),
    unit tangent, offset a.v, tangential range [lo, hi], and a mask of edges
    of positive length (padding repeats a vertex)."""
    q = np.roll(P, -1, axis=1)
    e = q - P
    L = np.hypot(e[..., 0], e[..., 1])
    ok = L > 0
    tau = e / np.where(ok, L, 1.0)[..., None]
    a = np.stack([tau[..., 1], -tau[..., 0]], axis=-1)
    off = np.einsum("nvk,nvk->nv", a, P)
    lo = np.einsum("nvk,nvk->nv", tau, P)
    return a, tau, off, lo, lo + L, ok
