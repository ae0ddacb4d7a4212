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


cdef int _grow(void** buf, int have, int n, size_t size) noexcept nogil:
    """buf[0] reallocated to n elements of ``size`` bytes if it holds fewer
    (``have``); -1 when out of memory (buf[0] then unchanged and valid)."""
    cdef void* q
    if n > have:
        q = realloc(buf[0], n * size)
        if q == NULL:
            return -1
        buf[0] = q
    return 0


cdef int grow_edges(PairWork* w, int n) noexcept nogil:
    if _grow(<void**> &w.edges, w.cap_edges, n, sizeof(double)):
        return -1
    w.cap_edges = n if n > w.cap_edges else w.cap_edges
    return 0


cdef int grow_idx(PairWork* w, int n) noexcept nogil:
    if _grow(<void**> &w.idx, w.cap_idx, n, sizeof(int)):
        return -1
    w.cap_idx = n if n > w.cap_idx else w.cap_idx
    return 0


cdef int grow_iv(PairWork* w, int n) noexcept nogil:
    # the two interval arrays (this level's and the next's) share one capacity,
    # at least doubled so that the levels' growth costs few reallocations
    if n > w.cap_iv:
        n = n if n > 2 * w.cap_iv else 2 * w.cap_iv
        if _grow(<void**> &w.iv, w.cap_iv, n, sizeof(Interval)):
            return -1
        if _grow(<void**> &w.iv_next, w.cap_iv, n, sizeof(Interval)):
            return -1
        w.cap_iv = n
    return 0


cdef int grow_mom(PairWork* w, int n) noexcept nogil:
    if _grow(<void**> &w.mom, w.cap_mom, n, sizeof(double)):
        return -1
    w.cap_mom = n if n > w.cap_mom else w.cap_mom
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


def kernel_target(tol, ps, pse, pt, pte):
    """The error a pair kernel may spend of a value asked within ``tol``.

    Every pair kernel (Mehler's series, Kibble's on shared tables,
    Plackett's identity; in 2D and 3D) starts from the product p_s p_t, whose
    error pse pt + pte ps + pse pte + 4 eps its own quadrature or truncation
    cannot lower: that part comes off ``tol`` first, so that the value's
    whole error stays within ``tol``. At least a tenth of ``tol`` is left
    (where the marginals' part alone is near ``tol``, no kernel can meet it).

    Parameters
    ----------
    tol, ps, pse, pt, pte : ndarray, shape (N,)
        Tolerances; the two marginal masses and their error bounds.

    Returns
    -------
    ktol : ndarray, shape (N,)
    """
    import numpy as np

    tol = np.asarray(tol, dtype=np.float64)
    part = np.asarray(pse) * pt + np.asarray(pte) * ps + np.asarray(pse) * pte + 4.0 * 2.220446049250313e-16
    return np.maximum(tol - part, 0.1 * tol)
