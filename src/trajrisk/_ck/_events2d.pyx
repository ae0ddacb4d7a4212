# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled parts of the 2D pair driver (trajrisk.events._pair_values):
greedy screening of obstacle pairs and the whitening of the generic pairs,
the numpy code they replace being the reference (same formulas, same order).
"""

import numpy as np

from libc.math cimport hypot, sqrt
from libc.stdlib cimport free, malloc

from trajrisk._ck._dd cimport DD, dd, dd_add, dd_div, dd_mul, dd_sub, two_prod
from trajrisk._ck._inline2d cimport chol_l22, solve2, sort_by



cdef int _greedy(const double* a, const double* b, int L, double budget, double* key, int* idx,
                 double* skipped) noexcept nogil:
    """Greedy screening of one step pair (trajrisk.screening.greedy_skip on
    the L x L bounds u[l, m] = min(a[l], b[m])): the smallest bounds, in
    increasing order (stable), while their running sum stays <= budget.
    Only bounds <= budget can be skipped, so only those are sorted. Leaves
    in key[0..L*L) the bound of each entry, negated where skipped; returns
    the number skipped, their sum in skipped."""
    cdef int l, m, n = 0, i, j
    cdef double u, cum = 0.0
    for l in range(L):
        for m in range(L):
            u = a[l] if a[l] < b[m] else b[m]
            key[l * L + m] = u
            if u <= budget:
                idx[n] = l * L + m
                n += 1
                cum += u
    if cum <= budget * (1.0 - 1e-12):
        # all bounds <= budget fit together (with room for the rounding of
        # the sum in another order): the greedy skips exactly these, no sort
        for i in range(n):
            key[idx[i]] = -1.0 - key[idx[i]]
        skipped[0] = cum
        return n
    sort_by(key, idx, n)
    cum = 0.0
    j = 0
    for i in range(n):
        if cum + key[idx[i]] > budget:
            break
        cum += key[idx[i]]
        key[idx[i]] = -1.0 - key[idx[i]]  # mark skipped (bounds are >= 0)
        j += 1
    skipped[0] = cum
    return j


def screen_obstacle_pairs(up_obs, s_idx, t_idx, double budget):
    """Live obstacle pairs of the step pairs (s_idx[k], t_idx[k]) after greedy
    screening with the upper bounds u = min(up_obs[s, l], up_obs[t, m]).

    Parameters
    ----------
    up_obs : ndarray, shape (T+1, L)
        Upper bounds of the obstacle masses.
    s_idx, t_idx : ndarray of int, shape (n,)
    budget : float
        Per step pair, the skipped bounds add up to at most this.

    Returns
    -------
    kk, ll, mm : ndarray of intp, shape (M,)
        Step pair and obstacle pair of each live value (in the order of
        numpy.nonzero on (n, L, L)).
    skipped : ndarray, shape (n,)
        Sum of the skipped bounds per step pair.
    nlive : ndarray of intp, shape (n,)
    """
    up = np.ascontiguousarray(up_obs, dtype=np.float64)
    si = np.ascontiguousarray(s_idx, dtype=np.intp)
    ti = np.ascontiguousarray(t_idx, dtype=np.intp)
    cdef const double[:, ::1] U = up
    cdef const Py_ssize_t[::1] S = si
    cdef const Py_ssize_t[::1] T = ti
    cdef Py_ssize_t n = si.shape[0], k, M = 0, pos = 0
    cdef int L = up.shape[1], q
    skipped = np.zeros(n)
    nlive = np.zeros(n, dtype=np.intp)
    cdef double[::1] SK = skipped
    cdef Py_ssize_t[::1] NL = nlive
    cdef double* key = <double*> malloc(max(L * L, 1) * sizeof(double))
    cdef int* idx = <int*> malloc(max(L * L, 1) * sizeof(int))
    if key == NULL or idx == NULL:
        free(key)
        free(idx)
        raise MemoryError
    with nogil:
        for k in range(n):
            NL[k] = L * L - _greedy(&U[S[k], 0], &U[T[k], 0], L, budget, key, idx, &SK[k])
            M += NL[k]
    kk = np.empty(M, dtype=np.intp)
    ll = np.empty(M, dtype=np.intp)
    mm = np.empty(M, dtype=np.intp)
    cdef Py_ssize_t[::1] KK = kk
    cdef Py_ssize_t[::1] LL = ll
    cdef Py_ssize_t[::1] MM = mm
    cdef double dummy
    with nogil:
        for k in range(n):
            if NL[k] == 0:
                continue
            _greedy(&U[S[k], 0], &U[T[k], 0], L, budget, key, idx, &dummy)
            for q in range(L * L):
                if key[q] >= 0.0:
                    KK[pos] = k
                    LL[pos] = q // L
                    MM[pos] = q % L
                    pos += 1
    free(key)
    free(idx)
    return kk, ll, mm, skipped, nlive


cdef inline void _eig2(double a, double b, double c, double* lo, double* hi) noexcept nogil:
    """trajrisk.gaussian._frames.eig2_values of [[a, b], [b, c]]."""
    hi[0] = 0.5 * (a + c) + hypot(0.5 * (a - c), b)
    lo[0] = (a * c - b * b) / hi[0] if hi[0] > 0.0 else 0.0


cdef inline void _schur2(const double* Ss, const double* St, const double* X, double* c00, double* c01,
                         double* c11) noexcept nogil:
    """C = S_t - S_ts S_s^-1 S_st for 2x2 blocks (row-major; X = S_st), each
    entry within a few ulps: S_ts adj(S_s) S_st and det(S_s) summed in
    double-double (trajrisk._exact.schur2_accurate)."""
    cdef double adj[4]
    cdef DD det, n, q
    cdef double out[3]
    cdef int r, a, b, i, j
    adj[0], adj[1], adj[2], adj[3] = Ss[3], -Ss[2], -Ss[2], Ss[0]
    det = dd_sub(two_prod(Ss[0], Ss[3]), two_prod(Ss[2], Ss[2]))
    for r in range(3):
        i = 0 if r < 2 else 1
        j = 0 if r == 0 else 1
        n = dd(0.0)
        for a in range(2):
            for b in range(2):
                n = dd_add(n, dd_mul(two_prod(X[2 * a + i], X[2 * b + j]), dd(adj[2 * a + b])))
        q = dd_sub(dd(St[2 * i + j]), dd_div(n, det))
        out[r] = q.hi + q.lo
    c00[0], c01[0], c11[0] = out[0], out[1], out[2]


def whiten_pairs(mean, cov, verts, s, t, l, m, cross, double rank_tol):
    """The whitening of trajrisk.gaussian._pair2d._polygon_pair_mass for the generic
    pairs (both marginal and the conditional covariance nonsingular).

    x_s = m_s + L_s z; B = S_ts L_s^-T, C = S_t - B B^T = L_c L_c^T,
    K = L_c^-1 B; zs = L_s^-1 (P_s - m_s), wt = L_c^-1 (P_t - m_t).

    Parameters
    ----------
    mean : ndarray, shape (T+1, 2)
    cov : ndarray, shape (T+1, 2, 2)
    verts : ndarray, shape (L, V, 2)
        Obstacle polygons, ccw, padded.
    s, t, l, m : ndarray of int, shape (n,)
        Steps and obstacles of each pair.
    cross : ndarray, shape (n, 2, 2)
        E[(x_s - m_s)(x_t - m_t)^T] of each pair.
    rank_tol : float
        Eigenvalues at most this fraction of the largest count as zero
        (:data:`trajrisk._linalg.RANK_TOL`): such pairs are not generic.

    Returns
    -------
    zs, wt : ndarray, shape (n, V, 2)
    K : ndarray, shape (n, 2, 2)
    ok : ndarray of bool, shape (n,)
        Generic pairs; the others (singular covariances, or inputs the
        numpy path rejects) are left to it, and their rows here are zero.
    C : ndarray, shape (n, 2, 2)
        E[z_s z_t^T] = L_s^-1 S_st L_t^-T, the cross-covariance of the two
        steps' own whitened frames z = L^-1 (x - m) (zero where not generic).
    polys : ndarray, shape ((T+1) L, V, 2)
        The polygons in those frames, step j and obstacle o at j L + o
        (zs[k] is polys[s[k] L + l[k]]; zero at singular steps).
    """
    M_ = np.ascontiguousarray(mean, dtype=np.float64)
    C_ = np.ascontiguousarray(cov, dtype=np.float64)
    P_ = np.ascontiguousarray(verts, dtype=np.float64)
    X_ = np.ascontiguousarray(cross, dtype=np.float64)
    idx = [np.ascontiguousarray(a, dtype=np.intp) for a in (s, t, l, m)]
    cdef const double[:, ::1] Mn = M_
    cdef const double[:, :, ::1] Cv = C_
    cdef const double[:, :, ::1] Pv = P_
    cdef const double[:, :, ::1] Xc = X_
    cdef const Py_ssize_t[::1] S = idx[0]
    cdef const Py_ssize_t[::1] T = idx[1]
    cdef const Py_ssize_t[::1] Ll = idx[2]
    cdef const Py_ssize_t[::1] Mm = idx[3]
    cdef Py_ssize_t n = idx[0].shape[0], k, T1 = M_.shape[0], j
    cdef int V = P_.shape[1], L = P_.shape[0], v, o
    zs = np.zeros((n, V, 2))
    wt = np.zeros((n, V, 2))
    K = np.zeros((n, 2, 2))
    Cf = np.zeros((n, 2, 2))
    ok = np.zeros(n, dtype=bool)
    # per step: nonsingular, Cholesky factor, largest eigenvalue; per step and
    # obstacle: the whitened polygon (zs of every pair is one of these)
    step = np.zeros((T1, 5))
    ztab = np.zeros((T1, L, V, 2))
    cdef double[:, ::1] ST = step
    cdef double[:, :, :, ::1] ZT = ztab
    cdef double[:, :, ::1] Z = zs
    cdef double[:, :, ::1] W = wt
    cdef double[:, :, ::1] KK = K
    cdef double[:, :, ::1] CF = Cf
    cdef unsigned char[::1] OK = ok.view(np.uint8)
    cdef double l11, l21, l22, t11, t21, t22, b00, b01, b10, b11, c00, c01, c11, lo, hi, scale, m11, m21, m22, d0, d1, z1
    cdef const double* St
    with nogil:
        for j in range(T1):
            St = &Cv[j, 0, 0]
            _eig2(St[0], St[1], St[3], &lo, &hi)
            ST[j, 4] = hi
            if not (hi > 0.0 and lo > rank_tol * hi):
                continue
            ST[j, 0] = 1.0
            l11 = sqrt(St[0])
            l21 = St[2] / l11
            l22 = chol_l22(St[0], St[3], St[2])
            ST[j, 1], ST[j, 2], ST[j, 3] = l11, l21, l22
            # compensated solves (the pairs count no shift of their whitening)
            for o in range(L):
                for v in range(V):
                    solve2(Pv[o, v, 0], Pv[o, v, 1], Mn[j, 0], Mn[j, 1], l11, l21, l22, &ZT[j, o, v, 0], &ZT[j, o, v, 1])
        for k in range(n):
            if ST[S[k], 0] == 0.0 or ST[T[k], 0] == 0.0:
                continue
            l11, l21, l22 = ST[S[k], 1], ST[S[k], 2], ST[S[k], 3]
            St = &Cv[T[k], 0, 0]
            # B[i][0] = cross[0][i] / l11, B[i][1] = (cross[1][i] - l21 B[i][0]) / l22
            solve2(Xc[k, 0, 0], Xc[k, 1, 0], 0.0, 0.0, l11, l21, l22, &b00, &b01)
            solve2(Xc[k, 0, 1], Xc[k, 1, 1], 0.0, 0.0, l11, l21, l22, &b10, &b11)
            # S_t - B B^T loses digits like 1 / (1 - r^2) near full correlation: in
            # double-double, once per step pair (its obstacle pairs come in a run)
            if not (k > 0 and S[k] == S[k - 1] and T[k] == T[k - 1] and Xc[k, 0, 0] == Xc[k - 1, 0, 0]
                    and Xc[k, 0, 1] == Xc[k - 1, 0, 1] and Xc[k, 1, 0] == Xc[k - 1, 1, 0] and Xc[k, 1, 1] == Xc[k - 1, 1, 1]):
                _schur2(&Cv[S[k], 0, 0], St, &Xc[k, 0, 0], &c00, &c01, &c11)
            scale = ST[T[k], 4] if ST[T[k], 4] > 1e-300 else 1e-300
            _eig2(c00, c01, c11, &lo, &hi)
            if hi <= rank_tol * scale or lo <= rank_tol * scale:
                continue
            m11 = sqrt(c00)
            m21 = c01 / m11
            m22 = chol_l22(c00, c11, c01)
            for v in range(V):
                Z[k, v, 0] = ZT[S[k], Ll[k], v, 0]
                Z[k, v, 1] = ZT[S[k], Ll[k], v, 1]
                solve2(Pv[Mm[k], v, 0], Pv[Mm[k], v, 1], Mn[T[k], 0], Mn[T[k], 1], m11, m21, m22, &W[k, v, 0], &W[k, v, 1])
            solve2(b00, b10, 0.0, 0.0, m11, m21, m22, &KK[k, 0, 0], &KK[k, 1, 0])
            solve2(b01, b11, 0.0, 0.0, m11, m21, m22, &KK[k, 0, 1], &KK[k, 1, 1])
            # C^T = L_t^-1 B (B[i][j] = bij), stored as C
            t11, t21, t22 = ST[T[k], 1], ST[T[k], 2], ST[T[k], 3]
            solve2(b00, b10, 0.0, 0.0, t11, t21, t22, &CF[k, 0, 0], &CF[k, 0, 1])
            solve2(b01, b11, 0.0, 0.0, t11, t21, t22, &CF[k, 1, 0], &CF[k, 1, 1])
            OK[k] = 1
    return zs, wt, K, ok, Cf, ztab.reshape(T1 * L, V, 2)
