# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Rigorous upper bounds on the 2D pair mass P(z in A, K z + u in B),
z, u ~ N(0, I_2), that cost one or two normal probabilities: the screens
that answer a pair before any quadrature (where a bound is within the
pair's tolerance) and the screening of obstacle pairs at consecutive steps.

* :c:func:`product_bound`: one marginal mass times the other polygon's
  largest conditional half-plane probability (one Phi per edge);
* :c:func:`halfplane_bound`: each polygon inside its edge line of
  smallest offset, so P <= a bivariate normal orthant probability.
"""

from libc.math cimport erfc, exp, fabs, hypot, sqrt

from trajrisk._ck._bvn2d cimport bvn_upper
from trajrisk._ck._inline2d cimport DBL_EPSILON, fmax2, fmin40

from trajrisk._ck._work2d import check_pairs

cdef double EPS = DBL_EPSILON
cdef double TWO_PI = 6.283185307179586
cdef double INV_SQRT2 = 0.7071067811865476

cdef double HP_BVN_ERR = 2e-15  # bvn_upper's absolute error (tests/test_ck_bvn2d.py asserts < 1e-15)
cdef double HP_RHO = 0.999  # beyond, the check is not tried (the correlation's rounding would matter)


cdef inline bint _unit_edge(const double* P, int V, int i, double* m1, double* m2, double* off) noexcept nogil:
    """Edge i of a ccw polygon P (V, 2): unit outward normal m and the offset
    off = max over the vertices v of m.v, so that P lies in {m.x <= off}
    even where rounding has made the polygon slightly non-convex; False for
    an edge of zero length."""
    cdef int j = i + 1 if i + 1 < V else 0, v
    cdef double ex = P[2 * j] - P[2 * i], ey = P[2 * j + 1] - P[2 * i + 1]
    cdef double L = hypot(ex, ey)
    if not L > 0.0:
        return False
    m1[0], m2[0] = ey / L, -ex / L
    off[0] = m1[0] * P[2 * i] + m2[0] * P[2 * i + 1]
    for v in range(V):
        off[0] = fmax2(off[0], m1[0] * P[2 * v] + m2[0] * P[2 * v + 1])
    return True


cdef void _best_halfplane(const double* P, int V, double* n1, double* n2, double* d) noexcept nogil:
    """The edge line of a ccw convex polygon P (V, 2) whose half-plane
    {x : n.x <= d} (n the unit outward normal) contains P and has the
    smallest offset d, d = max over the vertices of n.v (containment even
    where rounding has made P slightly non-convex), padded by 8 ulps of the
    largest coordinate for the rounding of the products and of |n|; 1e308
    when no edge has positive length."""
    cdef int i, j
    cdef double ex, ey, L, c, vmax = 0.0
    d[0] = 1e308
    n1[0] = n2[0] = 0.0
    for i in range(V):
        j = i + 1 if i + 1 < V else 0
        vmax = fmax2(vmax, fmax2(fabs(P[2 * i]), fabs(P[2 * i + 1])))
        ex = P[2 * j] - P[2 * i]
        ey = P[2 * j + 1] - P[2 * i + 1]
        L = hypot(ex, ey)
        if not L > 0.0:
            continue
        c = (ey * P[2 * i] - ex * P[2 * i + 1]) / L  # (the edge's own offset chooses the line)
        if c < d[0]:
            d[0], n1[0], n2[0] = c, ey / L, -ex / L
    if d[0] < 1e300:
        for i in range(V):
            d[0] = fmax2(d[0], n1[0] * P[2 * i] + n2[0] * P[2 * i + 1])
        d[0] += 8.0 * EPS * (vmax + 1.0)


cdef double halfplane_bvn(const double* zs, int VA, const double* wt, int VB, const double* K,
                           double* berr) noexcept nogil:
    """P(n.z <= d, m.y <= e) for the edge lines of smallest offset of A and
    B, with its absolute error in berr; -1 (no bound) where a polygon has
    no edge or the correlation is beyond HP_RHO."""
    cdef double a1, a2, d, b1, b2, e, k1, k2, sb, rho, h, k, q
    _best_halfplane(zs, VA, &a1, &a2, &d)
    _best_halfplane(wt, VB, &b1, &b2, &e)
    if not (d < 1e300 and e < 1e300):
        return -1.0
    k1 = K[0] * b1 + K[2] * b2  # K^T m
    k2 = K[1] * b1 + K[3] * b2
    sb = sqrt(1.0 + k1 * k1 + k2 * k2)
    rho = (a1 * k1 + a2 * k2) / sb  # n.(K^T m) / sd(m.y) = corr(n.z, m.y)
    if not fabs(rho) <= HP_RHO:
        return -1.0
    h = fmin40(-d)
    k = fmin40(-e / sb)
    # the correlation is rounded by a few ulps: dP/drho is the density at (h, k)
    q = (h * h - 2.0 * rho * h * k + k * k) / (1.0 - rho * rho)
    berr[0] = HP_BVN_ERR + 32.0 * EPS * exp(-0.5 * q) / (TWO_PI * sqrt(1.0 - rho * rho))
    h = bvn_upper(h, k, rho)
    return h if h > 0.0 else 0.0


cdef inline double _phi_upper(double x) noexcept nogil:
    """Phi(x), padded upwards by 16 ulps (erfc's relative error is a few)."""
    if x > 40.0:
        return 1.0
    return 0.5 * erfc(-x * INV_SQRT2) * (1.0 + 16.0 * EPS)


cdef inline double _min_dot(double w1, double w2, double a1, double a2, const double* Q, int V,
                            double* size) noexcept nogil:
    """min over the vertices v of Q (V, 2) of w.v, and in size the largest
    a1 |v1| + a2 |v2|, a the sums of the magnitudes of the terms that made w
    (the scale of the rounding of w and of w.v together)."""
    cdef int v
    cdef double d, pr = 1e308
    size[0] = 0.0
    for v in range(V):
        d = w1 * Q[2 * v] + w2 * Q[2 * v + 1]
        if d < pr:
            pr = d
        size[0] = fmax2(size[0], a1 * fabs(Q[2 * v]) + a2 * fabs(Q[2 * v + 1]))
    return pr


cdef double product_bound(const double* zs, int VA, const double* wt, int VB, const double* K,
                          double ps_hi, double pt_hi) noexcept nogil:
    """A rigorous upper bound on P(z in A, K z + u in B) from one marginal
    mass and the other's largest conditional half-plane probability:

        P <= p_A max_{z in A} P(m.u <= e - m.K z) = p_A Phi(e - min_{v in A} (K^T m).v),
        P <= p_B max_{y in B} P(n.z <= d | y) = p_B Phi((d - min_{w in B} (G^T n).w) / s),

    for every edge line {m.y <= e} of B and {n.z <= d} of A (unit outward
    normals), the smallest over them; z | y ~ N(G y, C), G = K^T (I + K K^T)^-1,
    C = (I + K^T K)^-1, s^2 = n.C n. (A linear function is largest over a
    polygon at a vertex.) One Phi each, no bivariate probability: cheap.
    ps_hi, pt_hi are upper bounds of the two masses. The arguments are
    padded for rounding (64 ulps of their terms, times the condition of
    the 2x2 inverses), Phi by 16 ulps."""
    cdef int i
    cdef double m1, m2, e, w1, w2, pr, x, best = 1e308, arg, b1, b2
    cdef double s11, s12, s22, det, kap, i11, i12, i22, g00, g01, g10, g11, c00, c01, c11, sd
    # bound from p_A: the smallest e - min_v (K^T m).v over B's edges
    for i in range(VB):
        if not _unit_edge(wt, VB, i, &m1, &m2, &e):
            continue
        w1 = K[0] * m1 + K[2] * m2
        w2 = K[1] * m1 + K[3] * m2
        pr = _min_dot(w1, w2, fabs(K[0] * m1) + fabs(K[2] * m2), fabs(K[1] * m1) + fabs(K[3] * m2), zs, VA, &x)
        arg = e - pr + 64.0 * EPS * (fabs(e) + x + 1.0)
        if arg < best:
            best = arg
    b1 = ps_hi * _phi_upper(best)
    # bound from p_B: z | y, G = K^T S^-1 (S = I + K K^T), C = (I + K^T K)^-1
    s11 = 1.0 + K[0] * K[0] + K[1] * K[1]
    s12 = K[0] * K[2] + K[1] * K[3]
    s22 = 1.0 + K[2] * K[2] + K[3] * K[3]
    det = s11 * s22 - s12 * s12
    kap = s11 * s22 / det  # the 2x2 inverses lose about log2(kap) bits (of the worse of the two)
    i11, i12, i22 = s22 / det, -s12 / det, s11 / det
    g00 = K[0] * i11 + K[2] * i12  # G = K^T S^-1: G[r][c] = sum_k K[k][r] Si[k][c]
    g01 = K[0] * i12 + K[2] * i22
    g10 = K[1] * i11 + K[3] * i12
    g11 = K[1] * i12 + K[3] * i22
    c00 = 1.0 + K[0] * K[0] + K[2] * K[2]  # I + K^T K, inverted below
    c01 = K[0] * K[1] + K[2] * K[3]
    c11 = 1.0 + K[1] * K[1] + K[3] * K[3]
    det = c00 * c11 - c01 * c01
    kap = fmax2(kap, c00 * c11 / det)  # I + K^T K may be far worse conditioned than I + K K^T
    c00, c01, c11 = c11 / det, -c01 / det, c00 / det
    best = 1e308
    for i in range(VA):
        if not _unit_edge(zs, VA, i, &m1, &m2, &e):
            continue
        w1 = g00 * m1 + g10 * m2  # G^T n
        w2 = g01 * m1 + g11 * m2
        sd = sqrt(c00 * m1 * m1 + 2.0 * c01 * m1 * m2 + c11 * m2 * m2)
        pr = _min_dot(w1, w2, fabs(g00 * m1) + fabs(g10 * m2), fabs(g01 * m1) + fabs(g11 * m2), wt, VB, &x)
        # G, C and s carry a relative rounding of some ulps times kap per entry
        arg = (e - pr + 64.0 * EPS * kap * (fabs(e) + x + 1.0)) / sd
        arg += 64.0 * EPS * kap * fabs(arg)
        if arg < best:
            best = arg
    b2 = pt_hi * _phi_upper(best)
    return b1 if b1 < b2 else b2


cdef double halfplane_bound(const double* zs, int VA, const double* wt, int VB, const double* K) noexcept nogil:
    """A rigorous upper bound on P(z in A, K z + u in B): A lies in
    {n.z <= d} and B in {m.y <= e} (the edge lines of smallest offset), so
    P <= P(n.z <= d, m.y <= e), a bivariate normal probability with
    var(m.y) = 1 + |K^T m|^2 and cov(n.z, m.y) = (K n).m, plus its error.
    Where the obstacles lie on opposite sides along the motion, or a polygon
    far in a tail is met by a weak correlation, it is orders below
    min(p_A, p_B). 1.0 (no information) where the correlation is beyond
    HP_RHO."""
    cdef double berr = 0.0
    cdef double b = halfplane_bvn(zs, VA, wt, VB, K, &berr)
    return 1.0 if b < 0.0 else b + berr


def halfplane_bounds(zs, wt, K):
    """:c:func:`halfplane_bound` for each of N pairs: zs (N, VA, 2), wt
    (N, VB, 2), K (N, 2, 2); an array (N,)."""
    import numpy as np

    zs, wt, K, _, _ = check_pairs(zs, wt, K, 0.0, ())
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1]
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    out = np.empty(N)
    cdef double[::1] O = out
    with nogil:
        for n in range(N):
            O[n] = halfplane_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0])
    return out


def product_bounds(zs, wt, K, ps_hi, pt_hi):
    """:c:func:`product_bound` for each of N pairs: zs (N, VA, 2), wt
    (N, VB, 2), K (N, 2, 2), upper bounds of the two masses (N,); an array
    (N,). (:func:`pair_bounds` with an infinite share: never the bivariate one.)"""
    return pair_bounds(zs, wt, K, ps_hi, pt_hi, float("inf"))


def pair_bounds(zs, wt, K, ps_hi, pt_hi, share):
    """min(:c:func:`product_bound`, :c:func:`halfplane_bound`) for each of N
    pairs: zs (N, VA, 2), wt (N, VB, 2), K (N, 2, 2), upper bounds of the
    two masses (N,); the bivariate one only where the product bound exceeds
    ``share`` (N,) (a caller skipping the pairs within ``share`` needs no
    more). An array (N,)."""
    import numpy as np

    zs, wt, K, _, (a, b, sh) = check_pairs(zs, wt, K, 0.0, (ps_hi, pt_hi, share))
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1]
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] A = a
    cdef const double[::1] Bb = b
    cdef const double[::1] Sh = sh
    cdef double u, h
    out = np.empty(N)
    cdef double[::1] O = out
    with nogil:
        for n in range(N):
            u = product_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], A[n], Bb[n])
            if u > Sh[n]:
                h = halfplane_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0])
                u = h if h < u else u
            O[n] = u
    return out
