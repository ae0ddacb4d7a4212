# cython: language_level=3
"""C-level entry point of Plackett's identity for the 2D pair mass (see _plackett2d.pyx)."""

from trajrisk._ck._work2d cimport PairWork

cdef int plackett_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                       double ps, double pse, double pt, double pte, PairWork* w,
                       double* val, double* err) noexcept nogil
