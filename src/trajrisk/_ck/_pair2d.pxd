# cython: language_level=3
"""C-level entry points of the compiled 2D pair mass (see _pair2d.pyx);
the scratch memory they take is ``_work2d.PairWork``."""

from trajrisk._ck._work2d cimport PairWork

cdef int pair_mass_2d(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                      double ps, double pse, double pt, double pte, PairWork* w,
                      double* val, double* err) noexcept nogil
cdef int pair_mass_screened(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                            double ps, double pse, double pt, double pte, PairWork* w,
                            double* val, double* err) noexcept nogil
