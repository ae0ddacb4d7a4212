# cython: language_level=3
"""Inline arithmetic shared by the 2D kernels (``_plackett2d``, ``_mehler2d``,
``_screen2d``, ``_pair2d``)."""

from libc.math cimport fabs, frexp, ldexp, sqrt

from trajrisk._ck._dd cimport DD, two_prod, two_sum

cdef extern from "float.h":
    double DBL_EPSILON

# pointers the compiler may take as not aliasing each other (C99 restrict),
# so that the moment recurrences' loops vectorize
cdef extern from *:
    ctypedef double* dptr "double * __restrict__"
    ctypedef const double* cdptr "const double * __restrict__"


cdef inline void sort_by(const double* key, int* idx, int n) noexcept nogil:
    """idx[0..n) reordered so that key[idx] increases (insertion sort, stable:
    the batches are short, mostly under 50 entries)."""
    cdef int i, j, t
    for i in range(1, n):
        t = idx[i]
        j = i - 1
        while j >= 0 and key[idx[j]] > key[t]:
            idx[j + 1] = idx[j]
            j -= 1
        idx[j + 1] = t


cdef inline double fmax2(double a, double b) noexcept nogil:
    return a if a > b else b


cdef inline double fmin2(double a, double b) noexcept nogil:
    return a if a < b else b


cdef inline double fmin40(double x) noexcept nogil:
    """x clipped to [-40, 40] (beyond, every normal tail is below 1e-300)."""
    return 40.0 if x > 40.0 else (-40.0 if x < -40.0 else x)


cdef inline double spectral_norm(const double* K) noexcept nogil:
    """|K|_2 of a row-major 2x2 matrix, in closed form."""
    cdef double fro = K[0] * K[0] + K[1] * K[1] + K[2] * K[2] + K[3] * K[3]
    cdef double det = K[0] * K[3] - K[1] * K[2]
    cdef double disc = fro * fro - 4.0 * det * det
    return sqrt(0.5 * (fro + sqrt(disc if disc > 0.0 else 0.0)))


cdef inline double pq_upper(double p, double e) noexcept nogil:
    """Upper bound of q (1 - q) over q in [p - e, p + e] intersected with [0, 1]."""
    cdef double lo = p - e, hi = p + e
    lo = lo if lo > 0.0 else 0.0
    hi = hi if hi < 1.0 else 1.0
    if lo <= 0.5 <= hi:
        return 0.25
    if hi < 0.5:
        return hi * (1.0 - hi) * (1.0 + 4.0 * DBL_EPSILON)
    return lo * (1.0 - lo) * (1.0 + 4.0 * DBL_EPSILON)


cdef inline double chol_l22(double s11, double s22, double s21) noexcept nogil:
    """l22 = sqrt(det / s11) of a 2x2 SPD matrix, det = s11 s22 - s21^2
    from error-free products (trajrisk._exact.det2_accurate, bit for bit;
    trajrisk.gaussian._frames.chol2): within a few ulps however
    ill-conditioned, where s22 - l21^2 loses digits with the condition number."""
    cdef double m = fabs(s11), det
    cdef DD p1, p2
    cdef int k
    if fabs(s22) > m:
        m = fabs(s22)
    if fabs(s21) > m:
        m = fabs(s21)
    frexp(m if m > 0.0 else 1.0, &k)
    p1 = two_prod(ldexp(s11, -k), ldexp(s22, -k))
    p2 = two_prod(ldexp(s21, -k), ldexp(s21, -k))
    det = ldexp((p1.hi - p2.hi) + (p1.lo - p2.lo), 2 * k)
    return sqrt((det if det > 0.0 else 0.0) / s11)


cdef inline void solve2(double a1, double a2, double m1, double m2, double l11, double l21, double l22,
                        double* y1, double* y2) noexcept nogil:
    """(y1, y2) = L^-1 (a - m) for L = [[l11, 0], [l21, l22]]. Where L is
    ill-conditioned (8 l22 < l11 + |l21|) compensated: the differences and
    the product l21 y1 error-free, y1's own rounding carried into y2, so
    that each is within a few ulps of its value however small l22 is
    (plain double loses digits like (l11 + |l21|) / l22 in y2, at most 8
    here otherwise). Bit for bit ``trajrisk._exact.solve2_accurate``."""
    if 8.0 * l22 >= l11 + fabs(l21):
        y1[0] = (a1 - m1) / l11
        y2[0] = ((a2 - m2) - l21 * y1[0]) / l22
        return
    cdef DD d1 = two_sum(a1, -m1)
    cdef DD d2 = two_sum(a2, -m2)
    cdef DD q, p, n
    cdef double r1
    y1[0] = d1.hi / l11
    q = two_prod(y1[0], l11)
    r1 = (((d1.hi - q.hi) - q.lo) + d1.lo) / l11  # y1's rounding: y1 + r1 = (a1 - m1) / l11
    p = two_prod(l21, y1[0])
    n = two_sum(d2.hi, -p.hi)
    y2[0] = (n.hi + (((n.lo + d2.lo) - p.lo) - l21 * r1)) / l22
