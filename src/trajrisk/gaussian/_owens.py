"""Owen's T function and the sector masses of the standard bivariate normal,
with full relative accuracy far in the tail.

Owen (1956), "Tables for computing bivariate normal probabilities",
Ann. Math. Stat. 27: T(h, a) = 1/(2 pi) int_0^a exp(-h^2 (1 + x^2)/2) / (1 + x^2) dx
is the standard normal mass of {z1 > h, 0 < z2 < a z1}. The polygon mass
(:mod:`._polygon`) is a signed sum of such sectors, one pair per edge.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erfcx, ndtr, owens_t

from ._frames import TWO_PI

_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)
_TAU = 1.5

# Gauss-Legendre rule for the corner-wedge integral: 28 nodes agree with 40 to
# 2e-13 relative over h, t in [0, 40] (values above 1e-300), and with mpmath
# (tests/test_gaussian.py).
_GL_CORNER = np.polynomial.legendre.leggauss(28)
# scipy's owens_t loses relative accuracy for large h (1e-6 at h = 20, a = 1):
# past _T_H use the scaled integral below.
_T_H = 7.0
_GL_T = np.polynomial.legendre.leggauss(28)


def owens_t_rel(h, a):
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
        out[big] = np.exp(-0.5 * hb * hb) / (TWO_PI * hb) * (0.5 * ymax * (f @ w))
    return out



# ------------------------------------------------------- edge terms (Owen's T)
def mills(x):
    """Mills ratio m(x) = Phi(-x) / phi(x) = sqrt(pi/2) erfcx(x / sqrt 2), x >= 0."""
    return _SQRT_HALF_PI * erfcx(x * (1.0 / math.sqrt(2.0)))


def corner_wedge(h, t):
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
    quad = (np.minimum(h, t) > _TAU) | (t > 8.0)
    low = (t <= h) & ~quad
    high = (t > h) & ~quad
    if low.any():
        hl, tl = h[low], t[low]
        out[low] = 0.5 * ndtr(-hl) - owens_t_rel(hl, tl / hl)
    if high.any():
        hh, th = h[high], t[high]
        # Phi(h) - 1/2 = erf(h / sqrt 2) / 2, accurate for small h
        out[high] = owens_t_rel(th, hh / th) - ndtr(-th) * (ndtr(hh) - 0.5)
    if quad.any():
        hq, tq = h[quad], t[quad]
        r = np.hypot(hq, tq)
        smax = np.sqrt(tq * tq + 80.0) - tq
        x, w = _GL_CORNER
        s = 0.5 * smax[:, None] * (x + 1.0)
        f = np.exp(-tq[:, None] * s - 0.5 * s * s) * mills(r[:, None] + (tq / r)[:, None] * s)
        integral = 0.5 * smax * (f @ w)
        out[quad] = hq * np.exp(-0.5 * r * r) / (TWO_PI * r) * integral
    return out


def sector_mass(h, t1, t2):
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
        a = owens_t_rel(hd, t2[direct] / hd)
        b = owens_t_rel(hd, t1[direct] / hd)
        out[direct] = a - b
        mag[direct] = a + b
    other = ~direct
    if other.any():
        ho = h[other]
        g = corner_wedge(np.concatenate([ho, ho]), np.concatenate([t1[other], t2[other]]))
        g1, g2 = g[: ho.size], g[ho.size:]
        out[other] = g1 - g2
        mag[other] = g1 + g2
    return np.maximum(out, 0.0), mag

