# cython: language_level=3
"""C-level entry points of Mehler's series for the 2D pair mass (see _mehler2d.pyx)."""

from trajrisk._ck._work2d cimport PairWork

cdef enum:
    NMAX = 64  # the largest order mehler_pair takes (its buffers' size)

cdef double mehler_need(const double* K, double tol, double ps, double pse, double pt, double pte) noexcept nogil
cdef int mehler_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                     double ps, double pse, double pt, double pte, int nmax, PairWork* w,
                     double* val, double* err) noexcept nogil
