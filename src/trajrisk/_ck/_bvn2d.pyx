# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Standard bivariate normal probabilities by Owen's T function (compiled).

Owen's formula (Owen 1956, "Tables for computing bivariate normal
probabilities", Ann. Math. Stat. 27, eq. 2.1 and sec. 3) for the upper
orthant of a standard bivariate normal of correlation rho,

    P(X > h, Y > k) = Q(h)/2 + Q(k)/2 - T(h, a_h) - T(k, a_k) - beta,
    a_h = (k - rho h) / (h s),  a_k = (h - rho k) / (k s),  s = sqrt(1 - rho^2),

(Q(x) = P(X > x); beta = 1/2 where h k < 0, or h k = 0 and h + k < 0),
with Owen's T(h, a) = 1/(2 pi) int_0^a exp(-h^2 (1 + x^2)/2) / (1 + x^2) dx
by Patefield and Tandy (2000, "Fast and accurate calculation of Owen's T
function", J. Stat. Softw. 5(5)): one of six series or quadratures chosen
by (h, a) from their table for double precision, each of them one or two
exponentials or error functions plus a short polynomial, instead of the
12 to 40 exponentials of Genz's BVND per corner.

Owen's formula is used for |rho| >= GL_TO = 0.925, where it replaces Genz's
asymptotic expansion (40 exponentials per corner); below, Genz's
Gauss-Legendre form of Drezner and Wesolowsky's integral is cheaper and is
kept (:c:func:`_gl_corners`).

The formula loses accuracy as |rho| -> 1 with k ~ rho h when the numerator
k - rho h is formed naively (its rounding, eps |h|, is divided by s): it is
formed as (k - h) + (1 - rho) h for rho > 1/2 (and (k + h) - (1 + rho) h
for rho < -1/2), where 1 -+ rho and, in the cancelling case, k -+ h are
exact (Sterbenz), so that a_h keeps a few ulps of relative accuracy for
every rho. The absolute error of one rectangle probability (four corners)
is measured against mpmath and Owen's formula on scipy's owens_t in
tests/test_ck_bvn2d.py (below RECT_ERR of the Plackett path).
"""

from libc.math cimport asin, atan, atan2, cos, erf, erfc, exp, expm1, fabs, hypot, sin, sqrt

cdef double TWO_PI = 6.283185307179586
cdef double INV_TWO_PI = 0.15915494309189535
cdef double INV_SQRT_TWO_PI = 0.3989422804014327
cdef double INV_SQRT2 = 0.7071067811865476
cdef double BIG = 9.0  # Q(9) = 1.1e-19: a limit beyond counts as infinite (rect_q)
cdef double GL_TO = 0.925  # Genz's Gauss-Legendre form below (cheaper there), Owen's formula above
# rect_q sums the tetrachoric series for |r| < 0.6 (cheaper there than Gauss-Legendre) to the
# caller's allowance, at least 1e-17: _bvn2d.pxd's tail_allowance, which the callers count
DEF TET_N = 160  # the series' largest order (|r| < 0.6 needs at most 80 at the least bound, 1e-17)
cdef double CRAMER = 0.4334178408720567  # Cramer's constant 1.086435 / sqrt(2 pi)

# Patefield and Tandy (2000), Table 4 for double precision: the (h, a) grid,
# the method code of each cell, and per code the method (T1..T6) and order
cdef double HRANGE[14]
cdef double ARANGE[7]
cdef int SELECT[8][15]
cdef int METH[18]
cdef int ORD[18]
# T3's Chebyshev-economized coefficients (their C2) and T5's 13-point
# Gauss-Legendre rule on [0, 1] in x^2 (squared nodes, weights / (2 pi))
cdef double C2[21]
cdef double PTS[13]
cdef double WTS[13]

for _i, _x in enumerate((0.02, 0.06, 0.09, 0.125, 0.26, 0.4, 0.6, 1.6, 1.7, 2.33, 2.4, 3.36, 3.4, 4.8)):
    HRANGE[_i] = _x
for _i, _x in enumerate((0.025, 0.09, 0.15, 0.36, 0.5, 0.9, 0.99999)):
    ARANGE[_i] = _x
_sel = (
    (1, 1, 2, 13, 13, 13, 13, 13, 13, 13, 13, 16, 16, 16, 9),
    (1, 2, 2, 3, 3, 5, 5, 14, 14, 15, 15, 16, 16, 16, 9),
    (2, 2, 3, 3, 3, 5, 5, 15, 15, 15, 15, 16, 16, 16, 10),
    (2, 2, 3, 5, 5, 5, 5, 7, 7, 16, 16, 16, 16, 16, 10),
    (2, 3, 3, 5, 5, 6, 6, 8, 8, 17, 17, 17, 12, 12, 11),
    (2, 3, 5, 5, 5, 6, 6, 8, 8, 17, 17, 17, 12, 12, 12),
    (2, 3, 4, 4, 6, 6, 8, 8, 17, 17, 17, 17, 17, 12, 12),
    (2, 3, 4, 4, 6, 6, 18, 18, 18, 18, 17, 17, 17, 12, 12),
)
for _i in range(8):
    for _j in range(15):
        SELECT[_i][_j] = _sel[_i][_j] - 1
for _i, (_m, _o) in enumerate(zip((1, 1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 3, 4, 4, 4, 4, 5, 6),
                                  (2, 3, 4, 5, 7, 10, 12, 18, 10, 20, 30, 0, 4, 7, 8, 20, 0, 0))):
    METH[_i] = _m
    ORD[_i] = _o
for _i, _x in enumerate((
        0.99999999999999987510, -0.99999999999988796462, 0.99999999998290743652,
        -0.99999999896282500134, 0.99999996660459362918, -0.99999933986272476760,
        0.99999125611136965852, -0.99991777624463387686, 0.99942835555870132569,
        -0.99697311720723000295, 0.98751448037275303682, -0.95915857980572882813,
        0.89246305511006708555, -0.76893425990463999675, 0.58893528468484693250,
        -0.38380345160440256652, 0.20317601701045299653, -0.82813631607004984866e-1,
        0.24167984735759576523e-1, -0.44676566663971825242e-2, 0.39141169402373836468e-3)):
    C2[_i] = _x
for _i, (_p, _w) in enumerate(zip(
        (0.35082039676451715489e-2, 0.31279042338030753740e-1, 0.85266826283219451090e-1,
         0.16245071730812277011, 0.25851196049125434828, 0.36807553840697533536,
         0.48501092905604697475, 0.60277514152618576821, 0.71477884217753226516,
         0.81475510988760098605, 0.89711029755948965867, 0.95723808085944261843,
         0.99178832974629703586),
        (0.18831438115323502887e-1, 0.18567086243977649478e-1, 0.18042093461223385584e-1,
         0.17263829606398753364e-1, 0.16243219975989856730e-1, 0.14994592034116704829e-1,
         0.13535474469662088392e-1, 0.11886351605820165233e-1, 0.10070377242777431897e-1,
         0.81130545742299586629e-2, 0.60419009528470238773e-2, 0.38862217010742057883e-2,
         0.16793031084546090448e-2))):
    PTS[_i] = _p
    WTS[_i] = _w

# Gauss-Legendre half rules of Genz's BVND (6, 12 and 20 points; nodes negative)
cdef double GX[3][10]
cdef double GW[3][10]
for _r, (_xs, _ws) in enumerate((
        ((-0.9324695142031522, -0.6612093864662647, -0.2386191860831970),
         (0.1713244923791705, 0.3607615730481384, 0.4679139345726904)),
        ((-0.9815606342467191, -0.9041172563704750, -0.7699026741943050, -0.5873179542866171,
          -0.3678314989981802, -0.1252334085114692),
         (0.04717533638651177, 0.1069393259953183, 0.1600783285433464, 0.2031674267230659,
          0.2334925365383547, 0.2491470458134029)),
        ((-0.9931285991850949, -0.9639719272779138, -0.9122344282513259, -0.8391169718222188,
          -0.7463319064601508, -0.6360536807265150, -0.5108670019508271, -0.3737060887154196,
          -0.2277858511416451, -0.07652652113349733),
         (0.01761400713915212, 0.04060142980038694, 0.06267204833410906, 0.08327674157670475,
          0.1019301198172404, 0.1181945319615184, 0.1316886384491766, 0.1420961093183821,
          0.1491729864726037, 0.1527533871307259)))):
    for _i in range(len(_xs)):
        GX[_r][_i] = _xs[_i]
        GW[_r][_i] = _ws[_i]

# sqrt(k) and 1 / sqrt(k) for the tetrachoric series
cdef double SQ[TET_N + 1]
cdef double ISQ[TET_N + 1]
for _i in range(TET_N + 1):
    SQ[_i] = _i ** 0.5
    ISQ[_i] = 1.0 / SQ[_i] if _i else 0.0


cdef double owens_t_core(double h, double a, double ah) noexcept nogil:
    """Owen's T(h, a) for h >= 0, 0 <= a <= 1, ah = a h (Patefield and Tandy
    2000, sec. 2: T1 the series in a with incomplete-exponential
    coefficients, T2 and T3 the series in 1/h^2 (T3 economized), T4 the
    series in a after the exponential, T5 Gauss-Legendre in x^2, T6 the
    expansion around a = 1)."""
    cdef int i, j, m, code, meth, ii, maxii
    cdef double hs, as_, aj, dj, gj, val, jj, y, vi, z, yi, ai, r, qh
    if h == 0.0:
        return atan(a) * INV_TWO_PI
    if a == 0.0:
        return 0.0
    if a == 1.0:
        qh = Q(h)
        return 0.5 * qh * (1.0 - qh)
    i = 0
    while i < 14 and h > HRANGE[i]:
        i += 1
    j = 0
    while j < 7 and a > ARANGE[j]:
        j += 1
    code = SELECT[j][i]
    meth = METH[code]
    m = ORD[code]
    if meth == 1:
        hs = -0.5 * h * h
        as_ = a * a
        aj = a * INV_TWO_PI
        dj = expm1(hs)
        gj = hs * exp(hs)
        val = atan(a) * INV_TWO_PI
        jj = 1.0
        j = 1
        while True:
            val += dj * aj / jj
            if m <= j:
                break
            j += 1
            jj += 2.0
            aj *= as_
            dj = gj - dj
            gj *= hs / j
        return val
    if meth == 2 or meth == 3:
        hs = h * h
        y = 1.0 / hs
        vi = a * exp(-0.5 * ah * ah) * INV_SQRT_TWO_PI
        z = 0.5 * erf(ah * INV_SQRT2) / h
        val = 0.0
        ii = 1
        if meth == 2:
            maxii = m + m + 1
            as_ = -a * a
            while True:
                val += z
                if maxii <= ii:
                    break
                z = y * (vi - ii * z)
                vi *= as_
                ii += 2
        else:
            as_ = a * a
            for i in range(21):
                val += z * C2[i]
                z = y * (ii * z - vi)
                vi *= as_
                ii += 2
        return val * exp(-0.5 * hs) * INV_SQRT_TWO_PI
    if meth == 4:
        maxii = m + m + 1
        hs = h * h
        as_ = -a * a
        ai = a * exp(-0.5 * hs * (1.0 - as_)) * INV_TWO_PI
        yi = 1.0
        val = 0.0
        ii = 1
        while True:
            val += ai * yi
            if maxii <= ii:
                break
            ii += 2
            yi = (1.0 - hs * yi) / ii
            ai *= as_
        return val
    if meth == 5:
        as_ = a * a
        hs = -0.5 * h * h
        val = 0.0
        for i in range(13):
            r = 1.0 + as_ * PTS[i]
            val += WTS[i] * exp(hs * r) / r
        return val * a
    qh = Q(h)
    y = 1.0 - a
    r = atan2(y, 1.0 + a)
    val = 0.5 * qh * (1.0 - qh)
    if r != 0.0:
        val -= r * exp(-0.5 * y * h * h / r) * INV_TWO_PI
    return val


cdef inline double _t_num(double h, double num, double s, double qh) noexcept nogil:
    """T(h, num / (h s)) for h >= 0, num >= 0, s > 0, given qh = Q(h); a > 1
    by Owen's identity T(h, a) = Q(h)/2 + Q(a h)/2 - Q(h) Q(a h) - T(a h, 1/a)
    (Owen 1956, eq. 2.3, in the tail form of Patefield and Tandy)."""
    cdef double ah = num / s, qah
    if num <= h * s:
        return owens_t_core(h, num / (h * s), ah)
    qah = Q(ah)
    return 0.5 * (qh + qah) - qh * qah - owens_t_core(ah, h * s / num, h)


cdef inline double _numerator(double k, double h, double r, double omr, double opr) noexcept nogil:
    """k - r h without the cancellation near |r| = 1 (omr = 1 - r, opr = 1 + r, exact)."""
    if r > 0.5:
        return (k - h) + omr * h
    if r < -0.5:
        return (k + h) - opr * h
    return k - r * h


cdef double _owen_t2(double h, double k, double r, double s, double omr, double opr,
                     double qh, double qk) noexcept nogil:
    """T(h, a_h) + T(k, a_k) + beta of Owen's formula at the corner (h, k)
    (qh = Q(|h|), qk = Q(|k|)), so that P(X > h, Y > k) = Q(h)/2 + Q(k)/2
    minus this; h = k = 0 is the limit 1/4 - asin(r) / (2 pi)."""
    cdef double nh, nk, ah = fabs(h), ak = fabs(k), t, out, beta = 0.0
    if h == 0.0 and k == 0.0:
        return 0.25 - asin(r) * INV_TWO_PI
    nh = _numerator(k, h, r, omr, opr)
    nk = _numerator(h, k, r, omr, opr)
    # T(h, a) = sign(a) T(|h|, |a|), a_h = nh / (h s); T(0, +-inf) = +-1/4
    t = _t_num(ah, fabs(nh), s, qh)
    out = t if (nh >= 0.0) == (h >= 0.0) else -t
    t = _t_num(ak, fabs(nk), s, qk)
    out += t if (nk >= 0.0) == (k >= 0.0) else -t
    if h * k < 0.0 or (h * k == 0.0 and h + k < 0.0):
        beta = 0.5
    return out + beta


cdef inline double _qs(double x, double qx) noexcept nogil:
    """Q(x) from qx = Q(|x|)."""
    return qx if x >= 0.0 else 1.0 - qx


cdef double phi_diff(double a, double b, double qa, double qb) noexcept nogil:
    """Phi(b) - Phi(a), a <= b, from qa = Q(|a|), qb = Q(|b|), on the side
    of the smaller tails."""
    if a >= 0.0:
        return qa - qb
    if b <= 0.0:
        return qb - qa
    return 1.0 - (qb + qa)


cdef double _gl_corners(const double* hh, const double* kk, const double* sg, int m, double r) noexcept nogil:
    """sum_i sg[i] (P(X > h_i, Y > k_i) - Q(h_i) Q(k_i)) for |r| < GL_TO by
    Genz's BVND (Genz 2004, "Numerical computation of rectangular bivariate
    and trivariate normal and t probabilities", Stat. Comput. 14, sec. 2.2):
    Drezner and Wesolowsky's integral over asin(r) by 6 or 12-point
    Gauss-Legendre (|r| < 0.3, 0.75, 0.925), its nodes computed once for all
    corners."""
    cdef int i, q, ng, lg
    cdef double out = 0.0, bvn, h, k, hk, hs, asr = asin(r), ar = fabs(r), sa, ca, sx, cx, c
    cdef double sn[20]
    cdef double isn[20]
    if ar < 0.3:
        ng, lg = 0, 3
    elif ar < 0.75:
        ng, lg = 1, 6
    else:
        ng, lg = 2, 10
    # nodes al (1 +- x_q), al = asin(r) / 2, by the angle-addition formulas:
    # one sin and cos of al x_q per pair of nodes, and 1 - sin^2 as cos^2
    sa = sin(0.5 * asr)
    ca = cos(0.5 * asr)
    for q in range(lg):
        sx = sin(0.5 * asr * GX[ng][q])
        cx = cos(0.5 * asr * GX[ng][q])
        sn[2 * q] = sa * cx + ca * sx
        sn[2 * q + 1] = sa * cx - ca * sx
        c = ca * cx - sa * sx
        isn[2 * q] = 1.0 / (c * c)
        c = ca * cx + sa * sx
        isn[2 * q + 1] = 1.0 / (c * c)
    for i in range(m):
        h, k = hh[i], kk[i]
        hk = h * k
        hs = 0.5 * (h * h + k * k)
        bvn = 0.0
        for q in range(lg):
            bvn += GW[ng][q] * (exp((sn[2 * q] * hk - hs) * isn[2 * q]) + exp((sn[2 * q + 1] * hk - hs) * isn[2 * q + 1]))
        out += sg[i] * bvn
    return out * asr / (2.0 * TWO_PI)


cdef double bvn_upper(double h, double k, double r) noexcept nogil:
    """P(X > h, Y > k) for a standard bivariate normal of correlation r:
    Genz's Gauss-Legendre form (:c:func:`_gl_corners`) for |r| < GL_TO,
    Owen's formula (module docstring) above, r = +-1 the degenerate limits.
    Absolute accuracy about 1e-16 (tests/test_ck_bvn2d.py)."""
    cdef double qh, qk, d, one = 1.0
    if r >= 1.0:
        return Q(h if h > k else k)
    if r <= -1.0:
        d = Q(h) - Q(-k)
        return d if d > 0.0 else 0.0
    qh = Q(fabs(h))
    qk = Q(fabs(k))
    if fabs(r) < GL_TO:
        return _gl_corners(&h, &k, &one, 1, r) + _qs(h, qh) * _qs(k, qk)
    return (0.5 * (_qs(h, qh) + _qs(k, qk))
            - _owen_t2(h, k, r, sqrt((1.0 - r) * (1.0 + r)), 1.0 - r, 1.0 + r, qh, qk))


cdef double _tetrachoric(double a1, double b1, double a2, double b2, double r, double P1, double P2,
                         double tail) noexcept nogil:
    """P(a1 < W1 < b1, a2 < W2 < b2) for |r| < 0.6 by the tetrachoric
    series (Pearson 1900; Mehler's expansion of the bivariate density
    integrated over the rectangle, Kendall and Stuart, "The Advanced Theory
    of Statistics" I, sec. 10.5): with g_k(x) = phi(x) He_k(x) / sqrt(k!)
    (0 at an infinite limit),

        P = P1 P2 + sum_{n >= 1} r^n / n (g_{n-1}(a1) - g_{n-1}(b1)) (g_{n-1}(a2) - g_{n-1}(b2)).

    Cramer's inequality |He_k(x)| exp(-x^2 / 4) <= 1.086435 sqrt(k!)
    (Abramowitz and Stegun 22.14.17) bounds |g_k(x)| by CRAMER exp(-x^2 / 4),
    so the terms after order N add up to at most
    C1 C2 |r|^(N+1) / ((N + 1) (1 - |r|)), C_i = CRAMER (exp(-a_i^2 / 4) +
    exp(-b_i^2 / 4)): the order grows until that is below ``tail``. Four
    exponentials and a short recurrence instead of 24 to 48 of Genz's.
    """
    cdef double x[4]
    cdef double g0[4]
    cdef double g1[4]
    cdef double e2, c1, c2, u, v, t, rn, ar = fabs(r), sum_ = 0.0, pw = 1.0
    cdef int i, n
    x[0], x[1], x[2], x[3] = a1, b1, a2, b2
    for i in range(4):
        if fabs(x[i]) < BIG:
            e2 = exp(-0.5 * x[i] * x[i])
            g0[i] = e2 * INV_SQRT_TWO_PI
            g1[i] = sqrt(e2)  # exp(-x^2 / 4), for the bound
        else:
            g0[i] = 0.0
            g1[i] = 0.0
    c1 = CRAMER * (g1[0] + g1[1])
    c2 = CRAMER * (g1[2] + g1[3])
    # g_{-1} = 0, g_0 = phi
    for i in range(4):
        g1[i] = 0.0
    rn = ar * c1 * c2 / (1.0 - ar)  # bound of the tail after order 0, times (N + 1)
    for n in range(1, TET_N):
        if rn <= tail * n:
            break
        pw *= r
        u = g0[0] - g0[1]
        v = g0[2] - g0[3]
        sum_ += pw * ISQ[n] * ISQ[n] * u * v
        # g_n = (x g_{n-1} - sqrt(n - 1) g_{n-2}) / sqrt(n)
        for i in range(4):
            t = (x[i] * g0[i] - SQ[n - 1] * g1[i]) * ISQ[n]
            g1[i] = g0[i]
            g0[i] = t
        rn *= ar
    return P1 * P2 + sum_


cdef double rect_q(double a1, double b1, double a2, double b2, double r,
                   double qa1, double qb1, double qa2, double qb2, double tail) noexcept nogil:
    """P(a1 < W1 < b1, a2 < W2 < b2), standard bivariate normal of correlation
    r, given the tail masses qx = Q(|x|) of the four limits, within
    tail_allowance(r, tail) more (the truncation bound of the tetrachoric
    series where |r| < 0.6), which the caller counts in its error.

    Inclusion-exclusion over the corners, by Genz's Gauss-Legendre form for
    |r| < GL_TO (cheaper there: 6 or 12 exponentials per corner, and the
    corners' Q(h) Q(k) terms add up to the product of the two interval
    masses) and by Owen's formula above (whose Q(h)/2 + Q(k)/2 terms cancel
    over the four corners of a bounded rectangle). A limit beyond +-BIG
    counts as infinite, which changes the probability by at most Q(BIG) =
    1.1e-19 per limit: a lower one is turned into an upper one by reflecting
    that coordinate (W -> -W, r -> -r), an upper one drops its corners.
    """
    cdef bint hi1, hi2
    cdef int i, m
    cdef double s, omr, opr, d
    cdef double h[4]
    cdef double k[4]
    cdef double sg[4]
    cdef double qh[4]
    cdef double qk[4]
    if a1 >= b1 or a2 >= b2 or a1 >= BIG or a2 >= BIG or b1 <= -BIG or b2 <= -BIG:
        return 0.0
    s = tail_allowance(r, tail)
    if s > 0.0:
        return _tetrachoric(a1, b1, a2, b2, r, phi_diff(a1, b1, qa1 if a1 > -BIG else 0.0, qb1 if b1 < BIG else 0.0),
                            phi_diff(a2, b2, qa2 if a2 > -BIG else 0.0, qb2 if b2 < BIG else 0.0), s)
    if a1 <= -BIG:
        if b1 >= BIG:
            return phi_diff(a2, b2, qa2, qb2)
        return rect_q(-b1, BIG, a2, b2, -r, qb1, 0.0, qa2, qb2, tail)
    if a2 <= -BIG:
        if b2 >= BIG:
            return phi_diff(a1, b1, qa1, qb1)
        return rect_q(a1, b1, -b2, BIG, -r, qa1, qb1, qb2, 0.0, tail)
    hi1 = b1 < BIG
    hi2 = b2 < BIG
    if r >= 1.0 or r <= -1.0:
        return (bvn_upper(a1, a2, r) - (bvn_upper(b1, a2, r) if hi1 else 0.0)
                - (bvn_upper(a1, b2, r) if hi2 else 0.0) + (bvn_upper(b1, b2, r) if hi1 and hi2 else 0.0))
    h[0], k[0], sg[0], qh[0], qk[0] = a1, a2, 1.0, qa1, qa2
    m = 1
    if hi1:
        h[m], k[m], sg[m], qh[m], qk[m] = b1, a2, -1.0, qb1, qa2
        m += 1
    if hi2:
        h[m], k[m], sg[m], qh[m], qk[m] = a1, b2, -1.0, qa1, qb2
        m += 1
    if hi1 and hi2:
        h[m], k[m], sg[m], qh[m], qk[m] = b1, b2, 1.0, qb1, qb2
        m += 1
    if fabs(r) < GL_TO:
        return (_gl_corners(h, k, sg, m, r)
                + phi_diff(a1, b1, qa1, qb1 if hi1 else 0.0) * phi_diff(a2, b2, qa2, qb2 if hi2 else 0.0))
    omr = 1.0 - r
    opr = 1.0 + r
    s = sqrt(omr * opr)
    d = 0.0
    for i in range(m):
        d -= sg[i] * _owen_t2(h[i], k[i], r, s, omr, opr, qh[i], qk[i])
        if m < 4:
            d += sg[i] * 0.5 * (_qs(h[i], qh[i]) + _qs(k[i], qk[i]))
    return d


cdef double bvn_rect(double a1, double b1, double a2, double b2, double r) noexcept nogil:
    """P(a1 < W1 < b1, a2 < W2 < b2), standard bivariate normal of correlation r
    (:c:func:`rect_q` with the four tail masses computed here)."""
    return rect_q(a1, b1, a2, b2, r, Q(fabs(a1)), Q(fabs(b1)), Q(fabs(a2)), Q(fabs(b2)), 0.0)  # the least bound


# ------------------------------------------------------------ Python level
def owens_t_array(h, a):
    """Owen's T(h, a) elementwise for 1D float arrays (any h, a; for the tests)."""
    import numpy as np

    h, a = (np.ascontiguousarray(x, dtype=np.float64) for x in np.broadcast_arrays(h, a))
    out = np.empty(h.shape[0])
    cdef const double[::1] H = h
    cdef const double[::1] A = a
    cdef double[::1] O = out
    cdef Py_ssize_t i
    cdef double hh, aa, t
    with nogil:
        for i in range(H.shape[0]):
            hh, aa = fabs(H[i]), fabs(A[i])
            t = _t_num(hh, aa * hh, 1.0, Q(hh)) if hh > 0.0 else atan(aa) * INV_TWO_PI
            O[i] = t if A[i] >= 0.0 else -t
    return out


def bvn_upper_array(h, k, r):
    """P(X > h, Y > k) elementwise (:c:func:`bvn_upper`) for 1D float arrays."""
    import numpy as np

    h, k, r = (np.ascontiguousarray(x, dtype=np.float64) for x in np.broadcast_arrays(h, k, r))
    out = np.empty(h.shape[0])
    cdef const double[::1] H = h
    cdef const double[::1] Kk = k
    cdef const double[::1] R = r
    cdef double[::1] O = out
    cdef Py_ssize_t i
    with nogil:
        for i in range(H.shape[0]):
            O[i] = bvn_upper(H[i], Kk[i], R[i])
    return out


def bvn_rect_array(a1, b1, a2, b2, r, tail=None):
    """P(a1 < W1 < b1, a2 < W2 < b2) elementwise (:c:func:`bvn_rect`), or
    :c:func:`rect_q` with the truncation allowance ``tail`` (an array too)."""
    import numpy as np

    a1, b1, a2, b2, r, tl = (np.ascontiguousarray(x, dtype=np.float64)
                             for x in np.broadcast_arrays(a1, b1, a2, b2, r, 0.0 if tail is None else tail))
    out = np.empty(a1.shape[0])
    cdef const double[::1] TL = tl
    cdef const double[::1] A1 = a1
    cdef const double[::1] B1 = b1
    cdef const double[::1] A2 = a2
    cdef const double[::1] B2 = b2
    cdef const double[::1] R = r
    cdef double[::1] O = out
    cdef Py_ssize_t i
    with nogil:
        for i in range(A1.shape[0]):
            O[i] = rect_q(A1[i], B1[i], A2[i], B2[i], R[i], Q(fabs(A1[i])), Q(fabs(B1[i])), Q(fabs(A2[i])), Q(fabs(B2[i])),
                          TL[i])
    return out
