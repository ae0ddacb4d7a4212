"""Exact Gaussian masses of convex polytopes, per step and per pair of steps.

Kernels (all vectorized over a batch; no Python loop over the batch):

* :func:`polygon_mass` -- P(x in P) for x ~ N(mean, cov) in 2D and a convex
  polygon P, exact up to rounding via Owen's T function (Owen 1956, "Tables
  for computing bivariate normal probabilities", Ann. Math. Stat. 27) on the
  whitened polygon (DESIGN.md sec. 3, "p_t in 2D").
* :func:`polygon_pair_mass` -- P(x_s in P_l, x_t in P_m) for jointly Gaussian
  2D points: Plackett's identity reduces it to p_s p_t plus a 1D integral
  over the correlation of closed-form terms (:mod:`trajrisk._plackett`).
* :func:`polytope_mass_3d` -- 3D mass by slicing along a whitened axis
  (DESIGN.md sec. 3, "p_t in 3D"); :func:`polytope_pair_mass_3d` -- the same
  identity over facet pairs, each term a 2D pair mass.
* :func:`polytope_mass`, :func:`polytope_pair_mass` dispatch by dimension.

These replace the paper's ``mvncdf`` of the constraint Gaussian
h = A x - b ~ N(A m - b, A X A^T) (paper, Appendix, eqs. p_tl final and
p_stlm final): the same integrals, computed exactly instead of by a
randomized lattice rule.

Every mass comes with ``err``, a bound on its absolute error.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erfcx, ndtr, owens_t

from ._validate import as_array

__all__ = [
    "polygon_mass",
    "std_polygon_mass",
    "polygon_pair_mass",
    "polytope_mass",
    "polytope_pair_mass",
    "polytope_mass_3d",
    "polytope_pair_mass_3d",
]

_EPS = np.finfo(float).eps
_TWO_PI = 2.0 * math.pi
_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)
# Below this relative size an eigenvalue of a covariance counts as zero: the
# matrix is then treated as exactly singular (its factor would be ill-posed).
_SINGULAR_RTOL = 1e-13
# Branch threshold of _corner_wedge: the two Owen's T forms lose a factor
# about exp(min(h, t)^2 / 2) of relative accuracy, so past it use quadrature.
_TAU = 1.5

# Gauss-Legendre rule for the corner-wedge integral: 28 nodes agree with 40 to
# 2e-13 relative over h, t in [0, 40] (values above 1e-300), and with mpmath
# (tests/test_gaussian.py).
_GL_CORNER = np.polynomial.legendre.leggauss(28)
# scipy's owens_t loses relative accuracy for large h (1e-6 at h = 20, a = 1):
# past _T_H use the scaled integral below.
_T_H = 7.0
_GL_T = np.polynomial.legendre.leggauss(28)


def _owens_t(h, a):
    """Owen's T(h, a) for h >= 0, 0 <= a <= 1 with full relative accuracy.

    T(h, a) = 1/(2 pi) int_0^a exp(-h^2 (1 + x^2)/2) / (1 + x^2) dx (Owen 1956,
    eq. 2.1). For h <= _T_H scipy.special.owens_t; beyond, with x = y / h,

        T = exp(-h^2/2) / (2 pi h) int_0^{a h} exp(-y^2/2) / (1 + y^2/h^2) dy,

    integrated by 28-point Gauss-Legendre on [0, min(a h, 9)] (the integrand
    is entire in exp and has poles at +-i h, far from [0, 9]; the neglected
    tail beyond y = 9 is < 1e-18 relative).
    """
    h = np.asarray(h, dtype=float)
    a = np.asarray(a, dtype=float)
    out = np.empty(np.broadcast(h, a).shape)
    h, a = np.broadcast_arrays(h, a)
    big = h > _T_H
    if (~big).any():
        out[~big] = owens_t(h[~big], a[~big])
    if big.any():
        hb, ab = h[big], a[big]
        ymax = np.minimum(ab * hb, 9.0)
        x, w = _GL_T
        y = 0.5 * ymax[:, None] * (x + 1.0)
        f = np.exp(-0.5 * y * y) / (1.0 + (y / hb[:, None]) ** 2)
        out[big] = np.exp(-0.5 * hb * hb) / (_TWO_PI * hb) * (0.5 * ymax * (f @ w))
    return out


# ---------------------------------------------------------------- validation
def _arr(x, name: str, shape_tail: tuple, ndim: int | None = None) -> np.ndarray:
    a = as_array(x, name, ndim)
    if shape_tail and a.shape[a.ndim - len(shape_tail):] != shape_tail:
        raise ValueError(f"{name}: expected trailing shape {shape_tail}, got shape {a.shape}")
    return a


def _check_batch(mean, cov, vertices, d: int, prefix: str = ""):
    mean = _arr(mean, prefix + "mean", (d,), ndim=2)
    N = mean.shape[0]
    cov = _arr(cov, prefix + "cov", (d, d), ndim=3)
    if cov.shape[0] != N:
        raise ValueError(f"{prefix}cov: expected shape ({N}, {d}, {d}), got {cov.shape}")
    if not np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-10, atol=1e-14 * max(1.0, float(np.abs(cov).max(initial=0.0)))):
        raise ValueError(f"{prefix}cov: not symmetric")
    vertices = _arr(vertices, prefix + "vertices", (d,))
    if vertices.ndim == 2:
        vertices = np.broadcast_to(vertices, (N,) + vertices.shape)
    if vertices.ndim != 3 or vertices.shape[0] != N or vertices.shape[1] < d + 1:
        raise ValueError(f"{prefix}vertices: expected shape ({N}, V, {d}) with V >= {d + 1}, got {vertices.shape}")
    if d == 2:
        x, y = vertices[..., 0], vertices[..., 1]
        area2 = np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
        if np.any(area2 <= 0):
            i = int(np.flatnonzero(area2 <= 0)[0])
            raise ValueError(f"{prefix}vertices[{i}]: not a counter-clockwise polygon of positive area")
    return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2)), vertices


# ------------------------------------------------------- edge terms (Owen's T)
def _mills(x):
    """Mills ratio m(x) = Phi(-x) / phi(x) = sqrt(pi/2) erfcx(x / sqrt 2), x >= 0."""
    return _SQRT_HALF_PI * erfcx(x * (1.0 / math.sqrt(2.0)))


def _corner_wedge(h, t, fast=False):
    """G(h, t): standard 2D normal mass of {z1 > h, z2 > (t / h) z1}, h > 0, t >= 0.

    The region beyond the line z1 = h and beyond the ray from the origin
    through (h, t): a wedge with apex (h, t). In terms of Owen's T
    (Owen 1956, eqs. 2.1 and 2.3; T is even in h, odd in a),

        G = Phi(-h)/2 - T(h, t/h)                                  (t <= h)
          = T(t, h/t) - Phi(-t) (Phi(h) - 1/2)                      (t > h)

    using T(h, a) = (Phi(-h) + Phi(-a h))/2 - Phi(-h) Phi(-a h) - T(a h, 1/a)
    for a > 1, so T is only called with |a| <= 1. Both forms lose relative
    accuracy by about exp(min(h, t)^2 / 2) (the second also by t^2); when
    min(h, t) > _TAU or t > 8 we use the
    exact representation (apex coordinates, r^2 = h^2 + t^2)

        G = h exp(-r^2/2) / (2 pi r) * int_0^inf exp(-t s - s^2/2) m(r + t s / r) ds

    (m the Mills ratio), whose integrand is positive, smooth and dominated by
    exp(-t s - s^2 / 2), integrated by 28-point Gauss-Legendre on
    [0, s_max] with t s_max + s_max^2/2 = 40 (truncation < exp(-40) relative).
    """
    h = np.asarray(h, dtype=float)
    t = np.asarray(t, dtype=float)
    out = np.empty(np.broadcast(h, t).shape)
    h, t = np.broadcast_arrays(h, t)
    quad = ((np.minimum(h, t) > _TAU) | (t > 8.0)) & (not fast)
    low = (t <= h) & ~quad
    high = (t > h) & ~quad
    T = owens_t if fast else _owens_t
    if low.any():
        hl, tl = h[low], t[low]
        out[low] = 0.5 * ndtr(-hl) - T(hl, tl / hl)
    if high.any():
        hh, th = h[high], t[high]
        # Phi(h) - 1/2 = erf(h / sqrt 2) / 2, accurate for small h
        out[high] = T(th, hh / th) - ndtr(-th) * (ndtr(hh) - 0.5)
    if quad.any():
        hq, tq = h[quad], t[quad]
        r = np.hypot(hq, tq)
        smax = np.sqrt(tq * tq + 80.0) - tq
        x, w = _GL_CORNER
        s = 0.5 * smax[:, None] * (x + 1.0)
        f = np.exp(-tq[:, None] * s - 0.5 * s * s) * _mills(r[:, None] + (tq / r)[:, None] * s)
        integral = 0.5 * smax * (f @ w)
        out[quad] = hq * np.exp(-0.5 * r * r) / (_TWO_PI * r) * integral
    return out


def _sector_mass(h, t1, t2, fast=False):
    """F(h, t1, t2) = T(h, t2/h) - T(h, t1/h) for h > 0 and 0 <= t1 <= t2.

    The mass beyond the line at distance h within the sector of rays through
    the segment from (h, t1) to (h, t2) (Owen 1956: T(h, a) is the mass of
    {z1 > h, 0 < z2 < a z1}). Near the foot of the perpendicular it is the
    difference of two T's with a <= 1; elsewhere the difference of two
    corner wedges, so that the edge-constant Phi(-h)/2 cancels analytically
    and the result keeps full relative accuracy far in the tail.
    Returns (F, magnitude of the terms subtracted) for the error bound.
    """
    direct = (t2 <= h) & (t1 <= 1.0)
    out = np.empty(h.shape)
    mag = np.empty(h.shape)
    if direct.any():
        hd = h[direct]
        T = owens_t if fast else _owens_t
        a = T(hd, t2[direct] / hd)
        b = T(hd, t1[direct] / hd)
        out[direct] = a - b
        mag[direct] = a + b
    other = ~direct
    if other.any():
        ho = h[other]
        g = _corner_wedge(np.concatenate([ho, ho]), np.concatenate([t1[other], t2[other]]), fast)
        g1, g2 = g[: ho.size], g[ho.size:]
        out[other] = g1 - g2
        mag[other] = g1 + g2
    return np.maximum(out, 0.0), mag


def std_polygon_mass(w: np.ndarray, fast: bool = False):
    """Standard normal mass of convex polygons, exact via Owen's T.

    Fan the polygon into triangles from the origin (DESIGN.md sec. 3): each
    edge with outward offset h and tangent coordinates t1 < t2 of its ends
    contributes T(h, t2/h) - T(h, t1/h), and P = W - sum of contributions,
    W = 1 (origin inside), 0 (outside), interior angle / 2 pi (on the
    boundary, where edges with h = 0 are dropped). Each edge term is split at
    the foot of the perpendicular into non-negative sector masses
    (:func:`_sector_mass`), so the only subtractions left are between
    magnitudes of the size of the result (Owen 1956 for T).

    Parameters
    ----------
    w : ndarray, shape (N, V, 2)
        Counter-clockwise vertices (padding by repeating a vertex is fine).

    fast : bool
        Absolute instead of relative accuracy in the far tail: scipy's
        owens_t and the closed forms only (error a few ulps of Phi(-dist),
        about 3x faster). Used for the inner probabilities of pairs.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the rounding error: a few hundred ulps of the terms summed
        (fast: plus 1e-15, scipy's owens_t absolute accuracy).
    """
    w = np.asarray(w, dtype=float)
    # Polygons beyond an edge line at distance > _UNDERFLOW_H have a mass
    # below Phi(-37.5) = 4.6e-308, under the smallest normal double: return 0
    # with that bound as the error, without the tail quadrature.
    _, off = _unit_halfplanes(w)
    far = np.max(off, axis=1) > _UNDERFLOW_H
    if far.any():
        p = np.zeros(w.shape[0])
        err = np.where(far, _PHI_UNDERFLOW, 0.0)
        if (~far).any():
            p[~far], err[~far] = std_polygon_mass(w[~far], fast)
        return p, err
    q = np.roll(w, -1, axis=1)
    e = q - w
    elen = np.hypot(e[..., 0], e[..., 1])
    valid = elen > 0
    safe = np.where(valid, elen, 1.0)
    tx, ty = e[..., 0] / safe, e[..., 1] / safe
    # outward normal of a ccw polygon is the right normal (ty, -tx)
    h = w[..., 0] * ty - w[..., 1] * tx  # > 0 when the origin is on the inner side
    t1 = w[..., 0] * tx + w[..., 1] * ty
    t2 = q[..., 0] * tx + q[..., 1] * ty
    use = valid & (h != 0)
    ha = np.abs(h[use])
    a1, a2 = t1[use], t2[use]
    # pieces on each side of the foot, mirrored to t >= 0
    lo = np.concatenate([np.maximum(a1, 0.0), np.maximum(-a2, 0.0)])
    hi = np.concatenate([np.maximum(a2, 0.0), np.maximum(-a1, 0.0)])
    F, mag = _sector_mass(np.concatenate([ha, ha]), lo, hi, fast)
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
        W[boundary] = np.sum(np.where(use[boundary], ang, 0.0), axis=1) / _TWO_PI
    S = terms.sum(axis=1)
    p = W - S
    err = 400.0 * _EPS * mags.sum(axis=1) + 4.0 * _EPS * W + (1e-15 if fast else 0.0)
    return np.clip(p, 0.0, 1.0), err


_H_SKIP = 9.0
_UNDERFLOW_H = 37.5
_PHI_UNDERFLOW = float(ndtr(-_UNDERFLOW_H))  # 4.6e-308
_PHI_H_SKIP = float(ndtr(-_H_SKIP))  # 1.1e-19


def _fast_std_polygon_mass(w: np.ndarray):
    """Standard normal mass of convex polygons to absolute accuracy ~1e-15.

    The same fan of Owen's T terms as :func:`std_polygon_mass` (Owen 1956;
    DESIGN.md sec. 3), T(h, t2/h) - T(h, t1/h) per edge with |a| <= 1 via
    T(h, a) = (Phi(-h) + Phi(-a h))/2 - Phi(-h) Phi(-a h) - T(a h, 1/a), but
    without the splitting that keeps relative accuracy in the far tail: one
    owens_t call on the whole (N, V, 2) array. Used for the inner
    probabilities of pairs, where only absolute accuracy matters.
    """
    q = np.roll(w, -1, axis=1)
    e = q - w
    elen = np.hypot(e[..., 0], e[..., 1])
    valid = elen > 0
    safe = np.where(valid, elen, 1.0)
    tx, ty = e[..., 0] / safe, e[..., 1] / safe
    h = w[..., 0] * ty - w[..., 1] * tx
    use = valid & (h != 0)
    ha = np.where(use, np.abs(h), 1.0)
    # An edge at distance |h| from the origin contributes at most 2 Phi(-|h|)
    # (each T term below is at most Phi(-|h|)): beyond _H_SKIP it is dropped,
    # with that bound added to the error. Most edges of an inner polygon are
    # far from the conditional mean, so this saves most owens_t calls.
    near = use & (ha <= _H_SKIP)
    hn = ha[near]
    tn = np.stack([w[..., 0] * tx + w[..., 1] * ty, q[..., 0] * tx + q[..., 1] * ty], axis=-1)[near]  # (k, 2)
    at = np.abs(tn)
    small = at <= hn[:, None]
    hh = np.where(small, hn[:, None], at)
    aa = np.where(small, at / hn[:, None], hn[:, None] / np.where(at > 0, at, 1.0))
    Tv = owens_t(hh, aa)
    Ph = ndtr(-hn)[:, None]
    Pt = ndtr(-at)
    T = np.sign(tn) * np.where(small, Tv, 0.5 * (Ph + Pt) - Ph * Pt - Tv)
    terms = np.zeros(h.shape)
    terms[near] = np.sign(h[near]) * (T[:, 1] - T[:, 0])
    skipped = np.sum(use & ~near, axis=1)
    # a polygon with no edge of positive length (a point: e.g. a clip that emptied it) has no mass
    strict_in = np.all(np.where(valid, h > 0, True), axis=1) & valid.any(axis=1)
    outside = np.any(valid & (h < 0), axis=1)
    W = np.where(strict_in, 1.0, 0.0)
    boundary = ~strict_in & ~outside
    if boundary.any():
        wb, qb = w[boundary], q[boundary]
        ang = np.arctan2(wb[..., 0] * qb[..., 1] - wb[..., 1] * qb[..., 0], np.einsum("nvk,nvk->nv", wb, qb))
        W[boundary] = np.sum(np.where(use[boundary], ang, 0.0), axis=1) / _TWO_PI
    p = W - terms.sum(axis=1)
    return np.clip(p, 0.0, 1.0), 1e-15 + 64 * _EPS + 2.0 * _PHI_H_SKIP * skipped


# ---------------------------------------------------------- 2D factorizations
def _chol2(S):
    """Lower Cholesky factors of a stack of SPD 2x2 matrices, closed form."""
    l11 = np.sqrt(S[..., 0, 0])
    l21 = S[..., 1, 0] / l11
    l22 = np.sqrt(np.maximum(S[..., 1, 1] - l21 * l21, 0.0))
    return l11, l21, l22


def _whiten2(pts, m, l11, l21, l22):
    """L^-1 (pts - m) for pts (N, V, 2), m (N, 2)."""
    d = pts - m[:, None, :]
    z1 = d[..., 0] / l11[:, None]
    z2 = (d[..., 1] - l21[:, None] * z1) / l22[:, None]
    return np.stack([z1, z2], axis=-1)


def _eig2_values(S):
    """Eigenvalues (lo, hi) of 2x2 symmetric S."""
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    hi = 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
    pos = hi > 0
    lo = np.where(pos, (a * c - b * b) / np.where(pos, hi, 1.0), 0.0)  # product form: accurate small eigenvalue
    return lo, hi


def _eig2(S):
    """Eigenvalues (lo, hi) and the unit eigenvector of hi of 2x2 symmetric S."""
    lo, hi = _eig2_values(S)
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


def _inside_closed(m, verts):
    """Whether points m (N, 2) lie in the closed ccw polygons verts (N, V, 2)."""
    e = np.roll(verts, -1, axis=1) - verts
    r = m[:, None, :] - verts
    cross = e[..., 0] * r[..., 1] - e[..., 1] * r[..., 0]
    return np.all(cross >= 0, axis=1)


def _interval_mass(m, sigma_u, verts):
    """P(m + s Z in polygon), Z ~ N(0, 1), s u = sigma_u (N, 2): a 1D interval.

    Each edge v_i -> v_{i+1} with (unnormalized) inward normal n_i gives
    n_i.(m - v_i) + (n_i.sigma_u) Z >= 0; the mass is Phi(hi) - Phi(lo),
    evaluated on the side of the smaller tail.
    """
    e = np.roll(verts, -1, axis=1) - verts
    n = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    c = np.einsum("nvk,nvk->nv", n, m[:, None, :] - verts)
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


def _cov_rank2(cov):
    """Classify 2x2 covariances: 0 (zero), 1 (rank one), 2 (nonsingular).
    Returns (rank, largest eigenvalue)."""
    lo, hi = _eig2_values(cov)
    scale = np.abs(cov).max(axis=(1, 2))
    bad = (lo < -1e-10 * np.maximum(hi, 1e-300)) | (hi < -1e-12 * scale) | (np.minimum(cov[:, 0, 0], cov[:, 1, 1]) < -1e-12 * scale)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"cov: cov[{i}] is not positive semidefinite")
    rank = np.where(hi <= 0, 0, np.where(lo <= _SINGULAR_RTOL * hi, 1, 2))
    return rank, hi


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
        W = _whiten2(vertices[pd], mean[pd], *_chol2(cov[pd]))
        _, off = _unit_halfplanes(W)
        h = np.max(off, axis=1)  # > 0: the mean violates that edge by h
        ub[pd] = np.where(h > 0, ndtr(-h), 1.0)
    return ub


def polygon_mass(mean, cov, vertices):
    """Gaussian mass of convex polygons, P(x in P_i) for x ~ N(mean_i, cov_i).

    Exact via Owen's T on the whitened polygon (Owen 1956; DESIGN.md sec. 3;
    it computes the paper's p_{t,l}, Appendix eq. p_tl final). A zero
    covariance gives the indicator of the closed polygon; a rank-one
    covariance (smallest eigenvalue <= 1e-13 times the largest) the exact
    mass of the 1D interval cut out of the line m + sigma u Z.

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
        Bound on the absolute error (rounding; relative ~1e-13 far in the tail).
    """
    mean, cov, vertices = _check_batch(mean, cov, vertices, 2)
    return _polygon_mass(mean, cov, vertices)


def _polygon_mass(mean, cov, vertices):
    """:func:`polygon_mass` on checked arrays (vertices (N, V, 2))."""
    N = mean.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    rank, hi = _cov_rank2(cov)
    r0 = rank == 0
    if r0.any():
        p[r0] = _inside_closed(mean[r0], vertices[r0]).astype(float)
    r1 = rank == 1
    if r1.any():
        _, _, v = _eig2(cov[r1])
        p[r1] = _interval_mass(mean[r1], np.sqrt(hi[r1])[:, None] * v, vertices[r1])
        err[r1] = 1e-15 + 64 * _EPS * p[r1]
    r2 = rank == 2
    if r2.any():
        l11, l21, l22 = _chol2(cov[r2])
        w = _whiten2(vertices[r2], mean[r2], l11, l21, l22)
        p[r2], err[r2] = std_polygon_mass(w)
    return p, err


# ------------------------------------------------------------ polygon helpers
def _clip_halfplane(P, n, c):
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


def _unit_halfplanes(w):
    """Unit inward normals (N, V, 2) and offsets (N, V) of ccw polygons w; zero
    edges get offset -inf (never active)."""
    e = np.roll(w, -1, axis=1) - w
    L = np.hypot(e[..., 0], e[..., 1])
    ok = L > 0
    Ls = np.where(ok, L, 1.0)
    nrm = np.stack([-e[..., 1] / Ls, e[..., 0] / Ls], axis=-1)
    b = np.where(ok, np.einsum("nvk,nvk->nv", nrm, w), -np.inf)
    return nrm, b


def _pair_kernel(zs, wt, K, tol, marginals=None):
    """The kernel behind :func:`polygon_pair_mass`: Plackett's 1D integral
    over the correlation (:mod:`trajrisk._plackett`, imported here because
    it builds on this module). Tests swap in the independent oracle
    (tests/oracles/cell_pairs.py) at this one seam."""
    from ._plackett import std_pair_mass_plackett

    return std_pair_mass_plackett(zs, wt, K, tol, marginals)


def polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol=1e-10, marginals=None):
    """Joint mass P(x_s in P_s, x_t in P_t) of jointly Gaussian 2D points.

    The paper's p_{st,lm} (Appendix, eq. p_stlm final). With
    x_s = m_s + L_s z (z ~ N(0, I)), x_t | z ~ N(m_t + B z, C),
    B = S_ts L_s^-T, C = S_t - B B^T = L_c L_c^T, both polygons are whitened
    (P_s' in z, P_t' in the conditional frame y = L_c^-1 (x_t - m_t) =
    K z + u, K = L_c^-1 B, u ~ N(0, I)) and the kernel computes
    P(z in P_s', K z + u in P_t').

    Kernel (:mod:`trajrisk._plackett`): Plackett's identity turns the 4D
    integral into p_s p_t plus a 1D integral over the correlation, whose
    integrand is a sum over edge pairs of a bivariate density times a
    bivariate rectangle probability (both closed form). Gauss-Kronrod on a
    mesh graded towards full correlation, adaptive bisection; edge pairs and
    nodes that provably cannot matter are skipped with their bound in the
    error. About ten times faster than trajrisk's first kernel, a 2D
    conditioned quadrature (now the test oracle tests/oracles/cell_pairs.py),
    on strongly correlated consecutive steps, with errors around 1e-13.

    Error bound. Rigorous parts: the skipped edge pairs (an a-priori bound
    of the bivariate density over the whole correlation path), skipped
    nodes, and rounding. The quadrature part is the a-posteriori estimate
    |K15 - G7| (or |K7 - G3|) per interval: the error of the lower rule,
    far above that of the Kronrod value returned for an analytic integrand,
    but an estimate, not a proof. In the tests (random pairs from |K| = 0.01
    to 60 against the cell quadrature at 1e-14, separable boxes against
    scipy.integrate, 300 pairs up to correlation 0.9995 against dblquad) the
    measured error never exceeded the reported one.

    Degenerate cases exactly: a zero covariance at either step factorizes
    (indicator times the other mass); a zero conditional covariance makes
    x_t an affine function of z, and p the exact mass of the polygon
    {z in P_s', m_t + B z in P_t} (clipping). Rank-one covariances (marginal
    or conditional) are not integrated: they get the free interval
    [max(0, p_s + p_t - 1), min(p_s, p_t)] as value (midpoint) and error
    (half-width), which is valid but loose.

    Parameters
    ----------
    mean_s, mean_t : array_like, shape (N, 2)
    cov_s, cov_t : array_like, shape (N, 2, 2)
    verts_s, verts_t : array_like, shape (N, V, 2) or (V, 2)
        Counter-clockwise convex polygons (padded by repeating a vertex).
    cross : array_like, shape (N, 2, 2)
        E[(x_s - m_s)(x_t - m_t)^T].
    tol : float or array_like, shape (N,)
        Target absolute error per value; the bound reported is what is
        achieved (normally well below tol).
    marginals : tuple of 4 array_like, shape (N,), optional
        (p_s, err_s, p_t, err_t): the two marginal masses and their error
        bounds, when the caller has them already (saves two polygon masses
        per pair).

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error.
    """
    mean_s, cov_s, verts_s = _check_batch(mean_s, cov_s, verts_s, 2, prefix="s: ")
    mean_t, cov_t, verts_t = _check_batch(mean_t, cov_t, verts_t, 2, prefix="t: ")
    N = mean_s.shape[0]
    if mean_t.shape[0] != N:
        raise ValueError(f"mean_t: expected {N} rows like mean_s, got {mean_t.shape[0]}")
    cross = _arr(cross, "cross", (2, 2), ndim=3)
    if cross.shape[0] != N:
        raise ValueError(f"cross: expected shape ({N}, 2, 2), got {cross.shape}")
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (N,))
    if not np.all((tol > 0) & np.isfinite(tol)):
        raise ValueError("tol: must be positive numbers")
    if marginals is not None:
        marginals = tuple(np.asarray(m, dtype=float) for m in marginals)
        if len(marginals) != 4 or any(m.shape != (N,) for m in marginals):
            raise ValueError(f"marginals: expected 4 arrays of shape ({N},) (p_s, err_s, p_t, err_t)")
    return _polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol, marginals)


def _polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol, marginals=None):
    """:func:`polygon_pair_mass` on checked arrays (symmetric covariances,
    ccw polygons (N, V, 2), tol (N,)): what event_probabilities calls, its
    inputs validated once upstream."""
    N = mean_s.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    rs, _ = _cov_rank2(cov_s)
    rt, hit = _cov_rank2(cov_t)
    done = np.zeros(N, dtype=bool)
    # zero covariance at s: x_s = m_s, independent of x_t
    z = rs == 0
    if z.any():
        ind = _inside_closed(mean_s[z], verts_s[z]).astype(float)
        pm, pe = polygon_mass(mean_t[z], cov_t[z], verts_t[z])
        p[z], err[z] = ind * pm, ind * pe
        done |= z
    z = (rt == 0) & ~done
    if z.any():
        ind = _inside_closed(mean_t[z], verts_t[z]).astype(float)
        pm, pe = polygon_mass(mean_s[z], cov_s[z], verts_s[z])
        p[z], err[z] = ind * pm, ind * pe
        done |= z
    gen = ~done & (rs == 2) & (rt == 2)
    if gen.any():
        idx = np.flatnonzero(gen)
        l11, l21, l22 = _chol2(cov_s[idx])
        zs = _whiten2(verts_s[idx], mean_s[idx], l11, l21, l22)
        # B = S_ts L_s^-T: solve L_s B^T = S_st
        Sst = cross[idx]
        bt1 = Sst[:, 0, :] / l11[:, None]
        bt2 = (Sst[:, 1, :] - l21[:, None] * bt1) / l22[:, None]
        B = np.stack([bt1, bt2], axis=1).transpose(0, 2, 1)
        C = cov_t[idx] - B @ np.swapaxes(B, 1, 2)
        C = 0.5 * (C + np.swapaxes(C, 1, 2))
        lo, hi = _eig2_values(C)
        scale = np.maximum(hit[idx], 1e-300)
        badc = (lo < -1e-8 * scale) | (hi < -1e-8 * scale)
        if np.any(badc):
            i = int(idx[np.flatnonzero(badc)[0]])
            raise ValueError(f"cross: cross[{i}] is inconsistent with cov_s and cov_t (joint covariance not PSD)")
        crank = np.where(hi <= _SINGULAR_RTOL * scale, 0, np.where(lo <= _SINGULAR_RTOL * scale, 1, 2))
        g2 = crank == 2
        if g2.any():
            c11, c21, c22 = _chol2(C[g2])
            wt = _whiten2(verts_t[idx[g2]], mean_t[idx[g2]], c11, c21, c22)
            Bg = B[g2]
            k1 = Bg[:, 0, :] / c11[:, None]
            k2 = (Bg[:, 1, :] - c21[:, None] * k1) / c22[:, None]
            K = np.stack([k1, k2], axis=1)
            sel = idx[g2]
            v2, e2 = _pair_kernel(zs[g2], wt, K, tol[sel], None if marginals is None else tuple(m[sel] for m in marginals))
            p[idx[g2]], err[idx[g2]] = v2, e2
            done[idx[g2]] = True
        g0 = crank == 0
        if g0.any():
            # x_t = m_t + B z exactly: clip P_s' by A_t (m_t + B z) >= b_t
            Q = zs[g0]
            nrm_t, off_t = _unit_halfplanes(verts_t[idx[g0]])
            Bg = B[g0]
            for j in range(verts_t.shape[1]):
                okj = np.isfinite(off_t[:, j])
                nz = np.einsum("nk,nkl->nl", nrm_t[:, j], Bg)
                cz = np.where(okj, off_t[:, j] - np.einsum("nk,nk->n", nrm_t[:, j], mean_t[idx[g0]]), -1.0)
                nz = np.where(okj[:, None], nz, 0.0)
                Q, _ = _clip_halfplane(Q, nz, cz)
            p[idx[g0]], err[idx[g0]] = std_polygon_mass(Q)
            done[idx[g0]] = True
    rest = ~done
    if rest.any():
        ps, pse = polygon_mass(mean_s[rest], cov_s[rest], verts_s[rest])
        pt, pte = polygon_mass(mean_t[rest], cov_t[rest], verts_t[rest])
        lo_b = np.maximum(0.0, ps + pt - 1.0)
        hi_b = np.minimum(ps, pt)
        p[rest] = 0.5 * (lo_b + hi_b)
        err[rest] = 0.5 * (hi_b - lo_b) + pse + pte
    return np.clip(p, 0.0, 1.0), err


# ------------------------------------------------------------------------ 3D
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


def _whiten_nd(X, mean, cov, what="cov"):
    """Eigen-whitening: returns (Z (N, V, d) of the positive directions
    first-axis-last ordering, rank (N,)). Z[..., :r] are whitened coordinates
    along the positive eigen-directions, the rest are coordinates (unscaled)
    along null directions."""
    lam, U = np.linalg.eigh(cov)  # ascending
    top = lam[:, -1:]
    if np.any(lam < -1e-10 * np.maximum(top, 1e-300)):
        i = int(np.flatnonzero(np.any(lam < -1e-10 * np.maximum(top, 1e-300), axis=1))[0])
        raise ValueError(f"{what}: {what}[{i}] is not positive semidefinite")
    pos = lam > _SINGULAR_RTOL * np.maximum(top, 1e-300)
    scale = np.where(pos, 1.0 / np.sqrt(np.where(pos, lam, 1.0)), 1.0)
    Z = np.einsum("nvk,nkj->nvj", X - mean[:, None, :], U) * scale[:, None, :]
    return Z, pos.sum(axis=1), pos


_GL3_HI = np.polynomial.legendre.leggauss(12)
_GL3_LO = np.polynomial.legendre.leggauss(8)


def _std_polytope_mass_3d(W, edges, R=9.0):
    """Standard normal mass of hull(W), W (N, V, 3), by slicing along z_0
    (DESIGN.md sec. 3, "p_t in 3D"): P = int phi(z_0) M_2(section(z_0)) dz_0,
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
        phi = np.exp(-0.5 * c.reshape(N, -1, x.size) ** 2) / math.sqrt(_TWO_PI)
        wt = half[..., None] * w * phi
        out.append((np.sum(wt * M, axis=(1, 2)), np.sum(wt * Me, axis=(1, 2))))
    (q_hi, e_hi), (q_lo, _) = out
    err = np.abs(q_hi - q_lo) + e_hi + 2.0 * ndtr(-R) + 16 * _EPS * np.abs(q_hi)
    return np.clip(q_hi, 0.0, 1.0), err


def _vertices_and_edges(polytope, d):
    verts = getattr(polytope, "vertices", polytope)
    verts = _arr(verts, "polytope", (d,), ndim=2)
    if verts.shape[0] < d + 1:
        raise ValueError(f"polytope: needs at least {d + 1} vertices, got {verts.shape[0]}")
    return verts, _polytope_edges(verts)


def polytope_mass_3d(mean, cov, polytope):
    """Gaussian mass of one convex 3D polytope for a batch of Gaussians.

    Slicing along a whitened axis with Gauss-Legendre on each piece of
    phi(z_0) times the exact 2D mass of the section (DESIGN.md sec. 3,
    "p_t in 3D"; the paper's p_{t,l}, Appendix). A zero covariance gives the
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
    verts, edges = _vertices_and_edges(polytope, 3)
    mean, cov, _ = _check_batch(mean, cov, verts, 3)
    N = mean.shape[0]
    X = np.broadcast_to(verts, (N,) + verts.shape)
    Z, rank, pos = _whiten_nd(X, mean, cov)
    p = np.zeros(N)
    err = np.zeros(N)
    A, b = _hull_halfspaces(verts)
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
        lam, U = np.linalg.eigh(cov[r1])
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


def _hull_halfspaces(verts):
    from scipy.spatial import ConvexHull

    hull = ConvexHull(verts)
    A = -hull.equations[:, :-1]
    b = hull.equations[:, -1]
    return A, b


_CHUNK_3D = 32  # values per call of the 3D pair kernel


def polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=1e-10):
    """Joint mass P(x_s in P_s, x_t in P_t) of jointly Gaussian 3D points.

    Plackett's identity as in 2D (:mod:`trajrisk._plackett`), one dimension
    up: p_s p_t plus a 1D integral over the correlation of a sum over facet
    pairs of a bivariate density times the 2D pair mass
    (:func:`polygon_pair_mass`) of the two facet polygons under the
    conditional law of their tangential coordinates. Error: the a-priori
    bound of the skipped facet pairs, the inner errors, and the
    a-posteriori Gauss-Kronrod estimate. Where a marginal covariance is
    singular the free (Frechet) interval [max(0, p_s + p_t - 1), min(p_s, p_t)]
    is returned instead (value its midpoint, error its half-width): valid for
    any correlation, but loose.

    Cost: the inner pair masses make this a nested quadrature: per pair of
    steps, from 0.02 s (the 3D ground robot of benchmarks/bench_3d.py, tol
    1e-10) to 1.5 s (its wide, strongly correlated hard case; 0.4 s at 1e-6),
    against milliseconds for a whole 2D trajectory.

    Parameters
    ----------
    mean_s, mean_t : array_like, shape (N, 3)
    cov_s, cov_t : array_like, shape (N, 3, 3)
    polytope_s, polytope_t : Polytope or array_like, shape (V, 3)
    cross : array_like, shape (N, 3, 3)
        E[(x_s - m_s)(x_t - m_t)^T].
    tol : float or array_like, shape (N,)
        Target absolute error per value.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    from ._plackett import facets_3d, pair_mass_plackett_3d

    ps, es = polytope_mass_3d(mean_s, cov_s, polytope_s)
    pt, et = polytope_mass_3d(mean_t, cov_t, polytope_t)
    N = ps.shape[0]
    cross = _arr(cross, "cross", (3, 3), ndim=3)
    if cross.shape[0] != N:
        raise ValueError(f"cross: expected shape ({N}, 3, 3), got {cross.shape}")
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (N,))
    if not np.all((tol > 0) & np.isfinite(tol)):
        raise ValueError("tol: must be positive numbers")
    vs, _ = _vertices_and_edges(polytope_s, 3)
    vt, _ = _vertices_and_edges(polytope_t, 3)
    mean_s, cov_s, _ = _check_batch(mean_s, cov_s, vs, 3, prefix="s: ")
    mean_t, cov_t, _ = _check_batch(mean_t, cov_t, vt, 3, prefix="t: ")
    lo = np.maximum(0.0, ps + pt - 1.0)
    hi = np.minimum(ps, pt)
    p = 0.5 * (lo + hi)
    err = 0.5 * (hi - lo) + es + et

    def pd(S):
        lam = np.linalg.eigvalsh(S)
        return lam[:, 0] > _SINGULAR_RTOL * np.maximum(lam[:, -1], 1e-300)

    ok = pd(cov_s) & pd(cov_t)
    if ok.any():
        joint = np.block([[cov_s[ok], cross[ok]], [np.swapaxes(cross[ok], 1, 2), cov_t[ok]]])
        jl = np.linalg.eigvalsh(0.5 * (joint + np.swapaxes(joint, 1, 2)))
        if np.any(jl[:, 0] < -1e-8 * np.maximum(jl[:, -1], 1e-300)):
            i = int(np.flatnonzero(ok)[np.flatnonzero(jl[:, 0] < -1e-8 * np.maximum(jl[:, -1], 1e-300))[0]])
            raise ValueError(f"cross: cross[{i}] is inconsistent with cov_s and cov_t (joint covariance not PSD)")
        fs, ft = facets_3d(vs), facets_3d(vt)
        idx = np.flatnonzero(ok)
        # in chunks of _CHUNK_3D values: the kernel's work arrays grow with
        # values x facet pairs x nodes (x the inner 2D kernel's)
        for k in range(0, idx.size, _CHUNK_3D):
            i = idx[k : k + _CHUNK_3D]
            v, e = pair_mass_plackett_3d(
                mean_s[i], cov_s[i], fs, mean_t[i], cov_t[i], ft, cross[i], tol[i], (ps[i], es[i], pt[i], et[i]), polygon_pair_mass,
            )
            p[i], err[i] = np.clip(v, 0.0, 1.0), e
    return p, err


def polytope_mass(mean, cov, polytope):
    """P(x in polytope) by dimension: :func:`polygon_mass` in 2D (``polytope``
    (N, V, 2) or (V, 2) vertices, or a Polytope), :func:`polytope_mass_3d` in 3D.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    verts = getattr(polytope, "vertices", polytope)
    d = np.shape(mean)[-1] if np.ndim(mean) == 2 else None
    if d == 2:
        return polygon_mass(mean, cov, verts)
    if d == 3:
        return polytope_mass_3d(mean, cov, polytope)
    raise ValueError(f"mean: expected shape (N, 2) or (N, 3), got {np.shape(mean)}")


def polytope_pair_mass(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=1e-10, marginals=None):
    """P(x_s in P_s, x_t in P_t) by dimension: :func:`polygon_pair_mass` in 2D
    (``marginals`` passed on), :func:`polytope_pair_mass_3d` in 3D.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    d = np.shape(mean_s)[-1] if np.ndim(mean_s) == 2 else None
    if d == 2:
        vs = getattr(polytope_s, "vertices", polytope_s)
        vt = getattr(polytope_t, "vertices", polytope_t)
        return polygon_pair_mass(mean_s, cov_s, vs, mean_t, cov_t, vt, cross, tol=tol, marginals=marginals)
    if d == 3:
        return polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=tol)
    raise ValueError(f"mean_s: expected shape (N, 2) or (N, 3), got {np.shape(mean_s)}")
