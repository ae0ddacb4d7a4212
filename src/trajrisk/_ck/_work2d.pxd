# cython: language_level=3
"""The scratch memory of the 2D pair kernel (see _work2d.pyx). Another
compiled module using the pair mass as its inner kernel (a 3D kernel)
holds one per thread::

    from trajrisk._ck._work2d cimport PairWork, work_init, work_free
    from trajrisk._ck._pair2d cimport pair_mass_2d

    cdef PairWork w
    work_init(&w)
    cert = pair_mass_2d(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, &w, &val, &err)
    work_free(&w)
"""

cdef struct Interval:
    int e          # live edge pair
    int stage      # 0: (3, 7) rule, 1: (7, 15), 2: (15, 31) on the (7, 15) nodes, 3: (7, 15) on a half
    double lo, hi  # in theta = asin(rho)
    double target  # share of the tolerance
    double vK, est # the value of the interval's highest rule and its error estimate
    double floor   # the part of est that halving cannot reduce (rounding, rectangle errors)
    # after the (7, 15) rule, its 15 nodes' part of the (15, 31) rule: value,
    # node errors, sum of |g| w, rectangle errors (what stage 2 adds to)
    double pv, pe, psg, pfl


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
cdef int grow_edges(PairWork* w, int n) noexcept nogil
cdef int grow_idx(PairWork* w, int n) noexcept nogil
cdef int grow_iv(PairWork* w, int n) noexcept nogil
cdef int grow_mom(PairWork* w, int n) noexcept nogil
