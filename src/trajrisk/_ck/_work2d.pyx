# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The scratch memory of the 2D pair kernel: growable buffers, one
:c:type:`PairWork` per thread (``work_init`` before use, ``work_free``
after), and the input check of the Python-level batches."""

from libc.stdlib cimport free, realloc


cdef void work_init(PairWork* w) noexcept nogil:
    w.cap_edges = 0
    w.edges = NULL
    w.cap_iv = 0
    w.iv = NULL
    w.iv_next = NULL
    w.cap_mom = 0
    w.mom = NULL
    w.cap_idx = 0
    w.idx = NULL


cdef void work_free(PairWork* w) noexcept nogil:
    free(w.edges)
    free(w.iv)
    free(w.iv_next)
    free(w.mom)
    free(w.idx)
    work_init(w)


cdef int grow_edges(PairWork* w, int n) noexcept nogil:
    cdef double* p
    if n > w.cap_edges:
        p = <double*> realloc(w.edges, n * sizeof(double))
        if p == NULL:
            return -1
        w.edges, w.cap_edges = p, n
    return 0


cdef int grow_idx(PairWork* w, int n) noexcept nogil:
    cdef int* q
    if n > w.cap_idx:
        q = <int*> realloc(w.idx, n * sizeof(int))
        if q == NULL:
            return -1
        w.idx, w.cap_idx = q, n
    return 0


cdef int grow_iv(PairWork* w, int n) noexcept nogil:
    cdef Interval* p
    cdef Interval* q
    if n > w.cap_iv:
        n = n if n > 2 * w.cap_iv else 2 * w.cap_iv
        p = <Interval*> realloc(w.iv, n * sizeof(Interval))
        if p == NULL:
            return -1
        w.iv = p
        q = <Interval*> realloc(w.iv_next, n * sizeof(Interval))
        if q == NULL:
            return -1
        w.iv_next, w.cap_iv = q, n
    return 0


cdef int grow_mom(PairWork* w, int n) noexcept nogil:
    cdef double* p
    if n > w.cap_mom:
        p = <double*> realloc(w.mom, n * sizeof(double))
        if p == NULL:
            return -1
        w.mom, w.cap_mom = p, n
    return 0


def check_pairs(zs, wt, K, tol, marginals):
    """The arrays of a batch of N pairs, contiguous float64, the tolerances
    and marginals broadcast to (N,); a ValueError naming the shapes if they
    do not fit."""
    import numpy as np

    zs = np.ascontiguousarray(zs, dtype=np.float64)
    wt = np.ascontiguousarray(wt, dtype=np.float64)
    K = np.ascontiguousarray(K, dtype=np.float64)
    if (zs.ndim != 3 or zs.shape[2] != 2 or wt.ndim != 3 or wt.shape[2] != 2 or wt.shape[0] != zs.shape[0]
            or K.shape != (zs.shape[0], 2, 2)):
        raise ValueError(f"expected zs (N, VA, 2), wt (N, VB, 2), K (N, 2, 2); got {zs.shape}, {wt.shape}, {K.shape}")
    N = zs.shape[0]
    tol = np.ascontiguousarray(np.broadcast_to(np.asarray(tol, dtype=np.float64), (N,)))
    ms = [np.ascontiguousarray(np.broadcast_to(np.asarray(m, dtype=np.float64), (N,))) for m in marginals]
    return zs, wt, K, tol, ms
