# cython: language_level=3
"""C-level entry points of the standard bivariate normal probabilities (see _bvn2d.pyx)."""

from libc.math cimport erfc, fabs


cdef inline double Q(double x) noexcept nogil:
    """P(X > x), X ~ N(0, 1)."""
    return 0.5 * erfc(x * 0.7071067811865476)


cdef double owens_t_core(double h, double a, double ah) noexcept nogil
cdef double bvn_upper(double h, double k, double r) noexcept nogil
cdef double bvn_rect(double a1, double b1, double a2, double b2, double r) noexcept nogil
cdef double phi_diff(double a, double b, double qa, double qb) noexcept nogil
cdef double rect_q(double a1, double b1, double a2, double b2, double r,
                   double qa1, double qb1, double qa2, double qb2, double tail) noexcept nogil


cdef inline double tail_allowance(double r, double tail) noexcept nogil:
    """What :c:func:`rect_q` may add to its error at correlation r given
    ``tail``: the tetrachoric series' truncation where |r| < 0.6 (where
    rect_q sums that series), at least 1e-17 (its least bound, which
    bvn_rect takes), and 0 elsewhere."""
    if fabs(r) < 0.6:
        return tail if tail > 1e-17 else 1e-17
    return 0.0
