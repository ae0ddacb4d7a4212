"""Special functions and Gauss-Kronrod panels for the 3D kernels (C level).

* ``phi``, ``phic``, ``phi_diff``: the normal density, upper tail
  Phi(-x) = erfc(x / sqrt 2) / 2, and differences Phi(x2) - Phi(x1) taken
  from whichever tail keeps relative accuracy.
* ``owens_t``: Owen's T function (Owen 1956, "Tables for computing bivariate
  normal probabilities", Ann. Math. Stat. 27, eq. 2.1) by Gauss-Legendre on
  its defining integral, in the scaled variable y = h x for h > 1 (the
  integrand is then exp(-y^2/2) / (1 + y^2/h^2), whose poles +-i h stay a
  half-length away from [0, min(a h, 9.5)]); checked against mpmath and
  scipy.special.owens_t in tests/test_ck3.py (relative error < 1e-14).
* ``gk15``: one Gauss-Kronrod (7, 15) panel with QUADPACK's error estimate
  (Piessens et al. 1983, QUADPACK, routine qk15).
"""

from libc.math cimport exp, erfc, erf, fabs, M_PI, fmin, fmax, pow

import numpy as np

cdef double SQRT1_2 = 0.7071067811865476
cdef double INV_SQRT_2PI = 0.3989422804014327
cdef double EPS = 2.220446049250313e-16

# Gauss-Kronrod (7, 15) on [-1, 1] (QUADPACK qk15)
cdef double XGK[8]
cdef double WGK[8]
cdef double WG[4]
XGK[:] = [0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
          0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
          0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
          0.207784955007898467600689403773245, 0.0]
WGK[:] = [0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
          0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
          0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
          0.204432940075298892414161999234649, 0.209482141084727828012999174891714]
# Gauss weights of the nodes XGK[1], XGK[3], XGK[5], XGK[7]
WG[:] = [0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
         0.381830050505118944950369775488975, 0.417959183673469387755102040816327]

# Gauss-Legendre rules for Owen's T (nodes and weights on [0, 1])
cdef int NG0 = 14
cdef int NG1 = 20
cdef int NG2 = 40
cdef double GX0[14]
cdef double GW0[14]
cdef double GX1[20]
cdef double GW1[20]
cdef double GX2[40]
cdef double GW2[40]


def _init_rules():
    cdef int i
    x, w = np.polynomial.legendre.leggauss(14)
    for i in range(14):
        GX0[i] = 0.5 * (x[i] + 1.0)
        GW0[i] = 0.5 * w[i]
    x, w = np.polynomial.legendre.leggauss(20)
    for i in range(20):
        GX1[i] = 0.5 * (x[i] + 1.0)
        GW1[i] = 0.5 * w[i]
    x, w = np.polynomial.legendre.leggauss(40)
    for i in range(40):
        GX2[i] = 0.5 * (x[i] + 1.0)
        GW2[i] = 0.5 * w[i]


_init_rules()


cdef double phi(double x) noexcept nogil:
    return INV_SQRT_2PI * exp(-0.5 * x * x)


cdef double phic(double x) noexcept nogil:
    """Phi(-x), relative accuracy in both tails (erfc)."""
    return 0.5 * erfc(x * SQRT1_2)


cdef double phi_diff(double x1, double x2, double* mag) noexcept nogil:
    """Phi(x2) - Phi(x1) for x1 <= x2 from the tail both lie in (or erf when
    they straddle 0), so that only the difference of the two terms is lost
    to rounding; ``mag`` gets the larger term (for the rounding bound)."""
    cdef double a, b
    if x1 >= 0.0:
        a = erfc(x1 * SQRT1_2)
        b = erfc(x2 * SQRT1_2)
    elif x2 <= 0.0:
        a = erfc(-x2 * SQRT1_2)
        b = erfc(-x1 * SQRT1_2)
    else:
        a = erf(x2 * SQRT1_2)
        b = erf(x1 * SQRT1_2)
        mag[0] = 0.5 * fmax(fabs(a), fabs(b))
        return 0.5 * (a - b)
    mag[0] = 0.5 * a
    return 0.5 * (a - b)


cdef double _owens_t_core(double h, double a) noexcept nogil:
    """T(h, a) for h >= 0, 0 <= a <= 1."""
    cdef double s = 0.0, x, L
    cdef int i
    if a <= 0.0 or h > 38.5:
        return 0.0
    if h <= 1.0:
        # exp(-h^2 x^2 / 2) / (1 + x^2) on [0, a]: poles at +-i, at least 4.6
        # half-lengths (Bernstein ellipse) away, entire otherwise
        for i in range(NG0):
            x = a * GX0[i]
            s += GW0[i] * exp(-0.5 * h * h * x * x) / (1.0 + x * x)
        return exp(-0.5 * h * h) * a * s / (2.0 * M_PI)
    L = fmin(a * h, 9.5)  # exp(-9.5^2 / 2) < 2e-20: the rest of [0, a h] is below rounding
    if L <= 1.5:
        for i in range(NG0):
            x = L * GX0[i]
            s += GW0[i] * exp(-0.5 * x * x) / (1.0 + x * x / (h * h))
    elif L <= 3.5:
        for i in range(NG1):
            x = L * GX1[i]
            s += GW1[i] * exp(-0.5 * x * x) / (1.0 + x * x / (h * h))
    else:
        for i in range(NG2):
            x = L * GX2[i]
            s += GW2[i] * exp(-0.5 * x * x) / (1.0 + x * x / (h * h))
    return exp(-0.5 * h * h) * L * s / (2.0 * M_PI * h)


cdef double owens_t(double h, double a) noexcept nogil:
    """Owen's T(h, a) for all real h, a; even in h, odd in a. For |a| > 1 by
    T(h, a) = (Phi(-h) + Phi(-a h)) / 2 - Phi(-h) Phi(-a h) - T(a h, 1 / a)
    (h >= 0, a > 0; Owen 1956, eq. 2.3), so the core needs |a| <= 1 only."""
    cdef double sg = 1.0, ph, pah
    h = fabs(h)
    if a < 0.0:
        sg = -1.0
        a = -a
    if a <= 1.0:
        return sg * _owens_t_core(h, a)
    ph = phic(h)
    pah = phic(a * h)
    return sg * (0.5 * (ph + pah) - ph * pah - _owens_t_core(a * h, 1.0 / a))


cdef void gk15(integrand f, void* data, double lo, double hi, double* kron, double* err, double* mag) noexcept nogil:
    """One (7, 15) panel on [lo, hi]: the Kronrod value, QUADPACK's error
    estimate (qk15: |K15 - G7| min(1, (200 |K15 - G7| / resasc)^1.5), resasc
    the Kronrod integral of |f - K15 / (hi - lo)|) and the Kronrod integral
    of the integrand's magnitude (the size of the terms it is a difference
    of: its rounding is for the caller to bound)."""
    cdef double c = 0.5 * (lo + hi), hw = 0.5 * (hi - lo)
    cdef double k, g, m, dx, mean, asc, e
    cdef double fv[15]
    cdef double mv
    cdef int j
    fv[7] = f(c, data, &mv)
    k = WGK[7] * fv[7]
    g = WG[3] * fv[7]
    m = WGK[7] * mv
    for j in range(7):
        dx = hw * XGK[j]
        fv[j] = f(c - dx, data, &mv)
        m += WGK[j] * mv
        fv[14 - j] = f(c + dx, data, &mv)
        m += WGK[j] * mv
        k += WGK[j] * (fv[j] + fv[14 - j])
        if j % 2 == 1:
            g += WG[j // 2] * (fv[j] + fv[14 - j])
    mean = 0.5 * k
    asc = WGK[7] * fabs(fv[7] - mean)
    for j in range(7):
        asc += WGK[j] * (fabs(fv[j] - mean) + fabs(fv[14 - j] - mean))
    e = fabs((k - g) * hw)
    asc *= hw
    if asc > 0.0 and e > 0.0:
        e = e * fmin(1.0, pow(200.0 * e / asc, 1.5))
    kron[0] = k * hw
    mag[0] = m * hw
    err[0] = e


# ---------------------------------------------------------------- Python access (tests)
def owens_t_py(double h, double a):
    """Owen's T(h, a) (the C function, for tests)."""
    return owens_t(h, a)

