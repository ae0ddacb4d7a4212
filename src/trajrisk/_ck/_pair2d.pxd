# cython: language_level=3
"""C-level entry points of the compiled 2D pair kernel (see _pair2d.pyx).

Another compiled module (a 3D kernel using the 2D pair mass as its inner
kernel) can ``cimport`` these::

    from trajrisk._ck._pair2d cimport PairWork, work_init, work_free, pair_mass_2d

    cdef PairWork w
    work_init(&w)
    cert = pair_mass_2d(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, &w, &val, &err)
    work_free(&w)
"""

cdef struct Interval:
    int e          # live edge pair
    int stage      # 0: (3, 7) rule, 1: (7, 15) rule
    double lo, hi  # in theta = asin(rho)
    double target  # share of the tolerance
    double vK, est # Kronrod value and error estimate
    double floor   # the part of est that halving cannot reduce (rounding, rectangle errors)


cdef struct PairWork:
    # growable scratch memory of one thread; work_init before use, work_free after
    int cap_edges
    double* edges      # per polygon pair: edge frames, edge-pair constants and bounds
    int cap_iv
    Interval* iv       # intervals of the current level
    Interval* iv_next  # and of the next
    int cap_mom
    double* mom        # Mehler moment recurrences of the two polygons
    int cap_idx
    int* idx           # sort order of the edge-pair bounds


cdef void work_init(PairWork* w) noexcept nogil
cdef void work_free(PairWork* w) noexcept nogil

cdef double bvn_upper(double h, double k, double r) noexcept nogil
cdef double bvn_rect(double a1, double b1, double a2, double b2, double r) noexcept nogil

cdef int pair_mass_2d(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                      double ps, double pse, double pt, double pte, PairWork* w,
                      double* val, double* err) noexcept nogil
cdef int pair_mass_screened(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                            double ps, double pse, double pt, double pte, PairWork* w,
                            double* val, double* err) noexcept nogil
cdef double product_bound(const double* zs, int VA, const double* wt, int VB, const double* K,
                          double ps_hi, double pt_hi) noexcept nogil
cdef double halfplane_bound(const double* zs, int VA, const double* wt, int VB, const double* K) noexcept nogil
cdef int plackett_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                       double ps, double pse, double pt, double pte, PairWork* w,
                       double* val, double* err) noexcept nogil
cdef int mehler_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                     double ps, double pse, double pt, double pte, int nmax, PairWork* w,
                     double* val, double* err) noexcept nogil
