# cython: language_level=3
"""Double-double arithmetic (inline): a value as an unevaluated sum hi + lo
with |lo| <= ulp(hi) / 2, about 106 bits (Dekker 1971, "A floating-point
technique for extending the available precision", Numer. Math. 18;
Veltkamp's split, so no fused multiply-add is needed). For the whitening
of ill-conditioned covariances (``_ck3._mass3.chol3``, ``_events2d``), where double precision
loses digits in proportion to the condition number. Exact barring over-
and underflow (entries within about 1e-290 to 1e290)."""

from libc.math cimport sqrt

cdef struct DD:
    double hi
    double lo


cdef inline DD _fast_two_sum(double a, double b) noexcept nogil:
    """a + b exactly, |a| >= |b| (or a = 0)."""
    cdef DD r
    r.hi = a + b
    r.lo = b - (r.hi - a)
    return r


cdef inline DD two_sum(double a, double b) noexcept nogil:
    """a + b exactly (Knuth)."""
    cdef DD r
    cdef double bb
    r.hi = a + b
    bb = r.hi - a
    r.lo = (a - (r.hi - bb)) + (b - bb)
    return r


cdef inline DD two_prod(double a, double b) noexcept nogil:
    """a b exactly (Dekker, with Veltkamp's split into 26-bit halves)."""
    cdef DD r
    cdef double c, ah, al, bh, bl
    r.hi = a * b
    c = 134217729.0 * a  # 2^27 + 1
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    r.lo = ((ah * bh - r.hi) + ah * bl + al * bh) + al * bl
    return r


cdef inline DD dd(double a) noexcept nogil:
    cdef DD r
    r.hi = a
    r.lo = 0.0
    return r


cdef inline DD dd_add(DD a, DD b) noexcept nogil:
    cdef DD s = two_sum(a.hi, b.hi)
    return _fast_two_sum(s.hi, s.lo + (a.lo + b.lo))


cdef inline DD dd_neg(DD a) noexcept nogil:
    a.hi = -a.hi
    a.lo = -a.lo
    return a


cdef inline DD dd_sub(DD a, DD b) noexcept nogil:
    return dd_add(a, dd_neg(b))


cdef inline DD dd_mul(DD a, DD b) noexcept nogil:
    cdef DD p = two_prod(a.hi, b.hi)
    return _fast_two_sum(p.hi, p.lo + (a.hi * b.lo + a.lo * b.hi))


cdef inline DD dd_div(DD a, DD b) noexcept nogil:
    """a / b: a quotient and one correction from the remainder."""
    cdef double q1 = a.hi / b.hi
    cdef DD r = dd_sub(a, dd_mul(dd(q1), b))
    return _fast_two_sum(q1, r.hi / b.hi)


cdef inline DD dd_sqrt(DD a) noexcept nogil:
    """sqrt(a), a > 0: one Newton step from the double square root."""
    cdef double x = sqrt(a.hi)
    cdef DD r = dd_sub(a, two_prod(x, x))
    return _fast_two_sum(x, r.hi / (2.0 * x))
