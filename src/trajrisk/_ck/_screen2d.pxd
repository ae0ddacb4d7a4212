# cython: language_level=3
"""C-level entry points of the pair-mass bounds (see _screen2d.pyx)."""

cdef double halfplane_bvn(const double* zs, int VA, const double* wt, int VB, const double* K,
                          double* berr) noexcept nogil
cdef double product_bound(const double* zs, int VA, const double* wt, int VB, const double* K,
                          double ps_hi, double pt_hi) noexcept nogil
cdef double halfplane_bound(const double* zs, int VA, const double* wt, int VB, const double* K) noexcept nogil
