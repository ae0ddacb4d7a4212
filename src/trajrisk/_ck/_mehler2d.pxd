# cython: language_level=3
"""C-level entry points of Mehler's series for the 2D pair mass (see _mehler2d.pyx)."""

from trajrisk._ck._work2d cimport PairWork

cdef enum:
    NMAX = 64  # the largest order mehler_pair takes (its buffers' size)

cdef struct Poly:
    int V, ne, hdeg, S
    double vmax    # largest |vertex coordinate| in the moment frame
    double sE00    # sum over the edges of int_e phi_2 ds = En(0, 0)
    double* vx
    double* vy
    double* ph     # phi_2 at the vertices
    double* eph    # its relative error bound
    double* hx     # He_k(vx) / sqrt(k!), (V, S)
    double* ehx
    double* hy
    double* ehy
    double* nu1    # per edge of positive length: outward normal, tangent, offset, first vertex
    double* nu2
    double* ta1
    double* ta2
    double* hh
    double* iv0
    double* E      # En(a, c) of the last three degrees d: slot d % 3, (ne, S), index c
    double* eE
    double* H      # Hn(a, c) of the current degree n, index c
    double* eH
    double* Bv     # phi_2 He_a He_c / sqrt(a! c!) at the vertices, a + c = d - 1: (V, S), index c
    double* eBv


# the moment recurrences of one polygon (shared with _kibble2d's tables)
cdef int _poly_size(int V, int nmax) noexcept nogil
cdef void _poly_setup(Poly* P, double* buf, const double* verts, int V, double m00, double m01,
                      double m10, double m11, int nmax) noexcept nogil
cdef void _poly_degree(Poly* P, int d) noexcept nogil
cdef void _poly_moments(Poly* P, int n) noexcept nogil

cdef double series_need(const double* K, double tol, double ps, double pse, double pt, double pte,
                        double r1_max) noexcept nogil
cdef double mehler_need(const double* K, double tol, double ps, double pse, double pt, double pte) noexcept nogil
cdef int mehler_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                     double ps, double pse, double pt, double pte, int nmax, PairWork* w,
                     double* val, double* err) noexcept nogil
