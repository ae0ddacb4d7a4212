"""Gaussian expectations of the Brownian-bridge half-plane crossing, with error bounds.

For a closed half-plane {n^T x >= h} and a bridge over one step with ends
at distances D0, D1 outside it (D = h - n^T x, Gaussian), the bridge touches
it with probability c(D0, D1) = 1 if D0 <= 0 or D1 <= 0, else
exp(-2 D0 D1 / sigma^2), sigma^2 = n^T W n (:func:`.bridge.crossing`).
Conditioning on one end, Y = D0 ~ N(m, s^2), the other is N(mu(y), s_c^2)
with mu linear in y (slope beta), and

    E[c(D0, D1)] = P(Y <= 0) + int_0^inf phi_Y(y) h(y) dy,   h(y) = G(y, mu(y)),

with G(y, mu) = E[c(y, N(mu, s_c^2))] in closed form
(:func:`.bridge.expected_crossing`: P(D1 <= 0) + exp(-mu^2 / (2 s_c^2))
erfcx((2 y s_c^2 / sigma^2 - mu) / (s_c sqrt 2)) / 2). The 1D integral is
computed on panels (a geometric grid at the bridge's length scale
l = sigma^2 / (2 (|mu(0)| + s_c + sigma)) near 0, where h falls from 1, and
panels of 4 s over m +- 8 s) by the 15-point Gauss-Kronrod rule, with two
error bounds from the same evaluations:

* **estimated**: the sum over panels of |Kronrod - Gauss| (7 points), plus
  the proven mass of Y outside the panels (below 1e-15);
* **proven**: G is non-increasing in y and in mu (c is non-increasing in both
  ends; N(mu, s_c^2) increases stochastically with mu). Where beta >= 0, h
  is therefore non-increasing, and for the sorted nodes y_0 = 0 < ... < y_N,
  sum_k w_k h(y_{k+1}) <= int phi_Y h <= sum_k w_k h(y_k) + P(Y > y_N) with
  w_k = P(y_k < Y <= y_{k+1}) in closed form; where beta < 0 the upper end
  uses G(y_k, mu(y_{k+1})) and the lower G(y_{k+1}, mu(y_k)) (two more
  evaluations). A first-order bracket: wider than the estimate, but a proof.

Both also carry :data:`ROUNDING` for erfcx, ndtr and the sums.

Two consecutive bridges (distances D0, D1, D2 of x_{t-1}, x_t, x_{t+1}):
given D1 = y > 0 the bridges are independent and
E[c(D0, y) c(y, D2) | y] = E[g0(D0) g2(D2) | y] with g0, g2 non-increasing.
Where (D0, D2) given D1 are non-negatively correlated they are positively
associated (Pitt, "Positively correlated normal variables are associated",
Ann. Probab. 10 (1982) 496-499), so that expectation is at least
f(y) = G0(y) G2(y), the product of the one-bridge closed forms; otherwise at
least f(y) = max(0, G0 + G2 - 1) (Frechet). The lower bound
P(D1 <= 0) + int phi f is integrated as above; f is non-increasing in y and
in both conditional means, so the proven bracket applies to it as well.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from .bridge import expected_crossing

__all__ = ["line_crossing", "line_pair_lower", "ROUNDING", "Integral"]

#: added to every error bound for the rounding of erfcx, ndtr and the sums
ROUNDING = 1e-13
_TINY = 1e-300
_REACH = 8.0  # panels cover m +- 8 s: the mass beyond is ndtr(-8) < 7e-16 on each side

# Gauss-Kronrod 15 (QUADPACK qk15): Kronrod nodes on [0, 1) of [-1, 1] and weights; the
# 7-point Gauss rule uses the odd-indexed nodes
_XGK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                 0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                 0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                 0.207784955007898467600689403773245, 0.0])
_WGK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                 0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                 0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                 0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG = np.array([0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
                0.381830050505118944950369775488975, 0.417959183673469387755102040816327])
_X = np.concatenate([-_XGK[:-1], _XGK[::-1]])  # ascending, 15
_WK = np.concatenate([_WGK[:-1], _WGK[::-1]])
_WG15 = np.zeros(15)
_WG15[1::2] = np.concatenate([_WG[:-1], _WG[::-1]])


class Integral(tuple):
    """(value, err, lo, up): the Gauss-Kronrod value and its estimated error,
    and the proven bracket lo <= exact <= up; each array of shape (K,)."""

    __slots__ = ()

    def __new__(cls, value, err, lo, up):
        return super().__new__(cls, (value, err, lo, up))

    value = property(lambda self: self[0])
    err = property(lambda self: self[1])
    lo = property(lambda self: self[2])
    up = property(lambda self: self[3])


def _nodes(m, s, ell):
    """Panel nodes (K, P, 15) and half-widths (K, P, 1) on [0, inf) for Y ~ N(m, s^2)."""
    lo, hi = np.maximum(m - _REACH * s, 0.0), np.maximum(m + _REACH * s, 0.0)
    layer = ell[:, None] * np.array([0.0, 0.125, 1.0, 8.0])[None]
    bulk = m[:, None] + s[:, None] * np.linspace(-_REACH, _REACH, 5)[None]
    edges = np.sort(np.clip(np.concatenate([layer, bulk], axis=1), lo[:, None], hi[:, None]), axis=1)
    a, b = edges[:, :-1, None], edges[:, 1:, None]
    half = 0.5 * (b - a)
    return 0.5 * (a + b) + half * _X, half


def _density(y, m, s):
    s = np.maximum(s, _TINY)[:, None, None]
    return np.exp(-0.5 * ((y - m[:, None, None]) / s) ** 2) / (s * np.sqrt(2 * np.pi))


def _outside(m, s):
    """P(Y in (0, inf) outside the panels): below the panels' lower end (when > 0) and above the upper."""
    s = np.maximum(s, _TINY)
    low = np.where(m - _REACH * s > 0, ndtr(-_REACH) - ndtr(-m / s), 0.0)
    return np.maximum(low, 0.0) + np.where(m + _REACH * s > 0, ndtr(-_REACH), 0.0)


def _integrate(y, half, m, s, h, cell_up, cell_lo, tail_up, base):
    """The estimate and the proven bracket of base + int_0^inf phi_Y h.

    Parameters
    ----------
    y, half : ndarray, shapes (K, P, 15), (K, P, 1)
        Panel nodes (ascending when flattened) and half-widths.
    h : ndarray, shape (K, P, 15)
        The integrand's factor at the nodes.
    cell_up, cell_lo : ndarray, shape (K, N)
        Bounds of h on the cells [y_{k-1}, y_k] of the flattened nodes, y_0 = 0.
    tail_up : ndarray, shape (K,)
        Bound of h beyond the last node.
    base : ndarray, shape (K,)
        Added to every value (P(Y <= 0)).
    """
    K = y.shape[0]
    f = _density(y, m, s) * h
    kron = half[..., 0] * (f * _WK).sum(axis=-1)  # (K, P)
    gauss = half[..., 0] * (f * _WG15).sum(axis=-1)
    value = base + kron.sum(axis=1)
    err = np.abs(kron - gauss).sum(axis=1) + _outside(m, s) + ROUNDING  # panel by panel: no cancellation
    yy = np.concatenate([np.zeros((K, 1)), y.reshape(K, -1)], axis=1)
    sf = ndtr((m[:, None] - yy) / np.maximum(s, _TINY)[:, None])  # P(Y > node)
    sf = np.where(s[:, None] > 0, sf, (m[:, None] > yy).astype(float))
    w = np.maximum(sf[:, :-1] - sf[:, 1:], 0.0)
    lo = base + (w * cell_lo).sum(axis=1)
    up = base + (w * cell_up).sum(axis=1) + sf[:, -1] * tail_up
    return Integral(np.clip(value, 0.0, 1.0), err, np.clip(lo - ROUNDING, 0.0, 1.0),
                    np.clip(up + ROUNDING, 0.0, 1.0))


def _regress(y, m_y, v_y, m_o, v_o, c_oy):
    """Mean (K, ...) at y, sd (K,) and slope (K,) of another coordinate given Y = y."""
    beta = np.where(v_y > 0, c_oy / np.where(v_y > 0, v_y, 1.0), 0.0)
    sd = np.sqrt(np.maximum(v_o - beta * c_oy, 0.0))
    shape = (-1,) + (1,) * (np.ndim(y) - 1)
    return m_o.reshape(shape) + beta.reshape(shape) * (y - m_y.reshape(shape)), sd, beta


def _base(m, s):
    """P(Y <= 0)."""
    return np.where(s > 0, ndtr(-m / np.maximum(s, _TINY)), (m <= 0).astype(float))


def _cells(F, y, hy, args_lo, args_hi, slopes_neg):
    """Cell bounds of h(y) = F(y, *args(y)), F non-increasing in each argument.

    ``args_lo``/``args_hi`` are callables giving, for rows ``r`` and cells, the
    arguments' smallest/largest values on each cell; rows with all slopes >= 0
    reuse the node values ``hy``."""
    K = y.shape[0]
    flat = y.reshape(K, -1)
    hflat = hy.reshape(K, -1)
    up = np.concatenate([np.ones((K, 1)), hflat[:, :-1]], axis=1)
    lo = hflat.copy()
    tail = hflat[:, -1].copy()
    r = np.flatnonzero(slopes_neg)
    if r.size:
        left = np.concatenate([np.zeros((r.size, 1)), flat[r, :-1]], axis=1)
        up[r] = F(left, *args_lo(r, left, flat[r]))
        lo[r] = F(flat[r], *args_hi(r, left, flat[r]))
        tail[r] = 1.0
    return up, lo, tail


def line_crossing(mean, cov, sigma2) -> Integral:
    """E[c(D0, D1)] for Gaussian (D0, D1) with both error bounds (module notes).

    Parameters
    ----------
    mean : ndarray, shape (K, 2)
        Means of the two ends' distances outside the half-plane.
    cov : ndarray, shape (K, 2, 2)
        Their covariance.
    sigma2 : ndarray, shape (K,)
        n^T W n of the bridge (> 0).

    Returns
    -------
    Integral
        Arrays of shape (K,).
    """
    mean, cov, s2 = (np.asarray(x, float) for x in (mean, cov, sigma2))
    k = np.arange(mean.shape[0])
    iy = (cov[:, 1, 1] > cov[:, 0, 0]).astype(int)  # condition on the end with the larger variance
    io = 1 - iy
    m_y, m_o, v_y, v_o, c = mean[k, iy], mean[k, io], cov[k, iy, iy], cov[k, io, io], cov[:, 0, 1]
    s_y = np.sqrt(np.maximum(v_y, 0.0))
    mu0, sd, beta = _regress(np.zeros(k.size), m_y, v_y, m_o, v_o, c)
    ell = s2 / (2.0 * (np.abs(mu0) + sd + np.sqrt(s2)))
    y, half = _nodes(m_y, s_y, ell)
    mu, _, _ = _regress(y, m_y, v_y, m_o, v_o, c)
    sd3, s23 = sd[:, None, None], s2[:, None, None]
    h = expected_crossing(y, mu, sd3, s23)
    mu_at = lambda r, yv: m_o[r, None] + beta[r, None] * (yv - m_y[r, None])  # noqa: E731
    neg = beta < 0
    rows = np.flatnonzero(neg)
    cu, cl, tail = _cells(
        lambda yv, muv: expected_crossing(yv, muv, sd[rows, None], s2[rows, None]), y, h,
        lambda r, left, right: (mu_at(r, right),), lambda r, left, right: (mu_at(r, left),), neg)
    return _integrate(y, half, m_y, s_y, h, cu, cl, tail, _base(m_y, s_y))


def line_pair_lower(mean, cov, sigma2_a, sigma2_b) -> Integral:
    """A lower bound on E[c(D0, D1) c(D1, D2)] for Gaussian (D0, D1, D2)
    (module notes: positive association or Frechet given D1), integrated
    with both error bounds; read ``value - err`` or ``lo``.

    Parameters
    ----------
    mean : ndarray, shape (K, 3)
    cov : ndarray, shape (K, 3, 3)
    sigma2_a, sigma2_b : ndarray, shape (K,)
        n^T W n of the first and of the second bridge.

    Returns
    -------
    Integral
        Of the lower bound; arrays of shape (K,).
    """
    mean, cov, sa, sb = (np.asarray(x, float) for x in (mean, cov, sigma2_a, sigma2_b))
    K = mean.shape[0]
    m_y, v_y = mean[:, 1], cov[:, 1, 1]
    s_y = np.sqrt(np.maximum(v_y, 0.0))
    z = np.zeros(K)
    mu00, sd0, b0 = _regress(z, m_y, v_y, mean[:, 0], cov[:, 0, 0], cov[:, 0, 1])
    mu20, sd2, b2 = _regress(z, m_y, v_y, mean[:, 2], cov[:, 2, 2], cov[:, 2, 1])
    assoc = (cov[:, 0, 2] - b0 * cov[:, 1, 2]) >= 0  # conditional covariance of D0, D2 given D1
    ell = np.minimum(sa, sb) / (2.0 * (np.abs(mu00) + np.abs(mu20) + sd0 + sd2 + np.sqrt(np.maximum(sa, sb))))
    y, half = _nodes(m_y, s_y, ell)

    def F(rows):
        def f(yv, mu0v, mu2v):
            g0 = expected_crossing(yv, mu0v, sd0[rows].reshape((-1,) + (1,) * (yv.ndim - 1)),
                                   sa[rows].reshape((-1,) + (1,) * (yv.ndim - 1)))
            g2 = expected_crossing(yv, mu2v, sd2[rows].reshape((-1,) + (1,) * (yv.ndim - 1)),
                                   sb[rows].reshape((-1,) + (1,) * (yv.ndim - 1)))
            a = assoc[rows].reshape((-1,) + (1,) * (yv.ndim - 1))
            return np.where(a, g0 * g2, np.maximum(g0 + g2 - 1.0, 0.0))
        return f

    mu0, _, _ = _regress(y, m_y, v_y, mean[:, 0], cov[:, 0, 0], cov[:, 0, 1])
    mu2, _, _ = _regress(y, m_y, v_y, mean[:, 2], cov[:, 2, 2], cov[:, 2, 1])
    h = F(slice(None))(y, mu0, mu2)
    at = lambda r, b, m0, yv: m0[r, None] + b[r, None] * (yv - m_y[r, None])  # noqa: E731

    def args(pick):
        def g(r, left, right):
            out = []
            for b, mo in ((b0, mean[:, 0]), (b2, mean[:, 2])):
                a1, a2 = at(r, b, mo, left), at(r, b, mo, right)
                out.append(pick(a1, a2))
            return out
        return g

    neg = (b0 < 0) | (b2 < 0)
    cu, cl, tail = _cells(F(np.flatnonzero(neg)), y, h, args(np.minimum), args(np.maximum), neg)
    return _integrate(y, half, m_y, s_y, h, cu, cl, tail, _base(m_y, s_y))
