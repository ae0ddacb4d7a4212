# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Mehler's series for the 2D pair mass on shared moment tables, with a
proven error bound: the weakly correlated pairs of a batch at a fraction
of ``_mehler2d``'s cost.

``_mehler2d`` computes both polygons' Hermite moments afresh for every
pair, in the pair's own singular frames. Here each (step, obstacle)
polygon has one table of moments, in its step's own whitened frame (z =
L^-1 (x - m), L the Cholesky factor), shared by every pair it is in, and
the pair's cross-covariance C = E[z_s z_t^T] = L_s^-1 S_st L_t^-T enters
through Kibble's multivariate form of Mehler's formula (Kibble 1945):

    P = sum_n Hn_A(n)^T M_n(C) Hn_B(n),
    M_n(C)[alpha, beta] = E[h_alpha(z_s) h_beta(z_t)]   (|alpha| = |beta| = n),

h_alpha = He_a1 He_a2 / sqrt(a1! a2!) the orthonormal Hermite basis and
Hn_P(n) the degree-n moments int_P phi_2 h_alpha (``_mehler2d``'s
recurrences, in the identity frame). The generating function
E[exp(s.z - |s|^2/2) exp(t.y - |t|^2/2)] = exp(s^T C t) gives, with a1 >= 1,

    M_n[alpha, beta] = sum_j C_1j sqrt(beta_j / a1) M_{n-1}[alpha - e1, beta - e_j]

(in the second row of C where a1 = 0): each degree's matrix from the last
one in 2 (n + 1)^2 products (computed as G_n = M_n / sqrt(alpha! beta!),
whose recurrence a1 G_n = sum_j C_1j G_{n-1} has no square roots, on the
moments times sqrt(alpha!)). M_n(C) is the n-th symmetric power of C in
the orthonormal basis, so |M_n|_2 = |C|_2^n = r1^n and, with the pairs'
canonical correlations r1 >= r2, the truncation bound of ``_mehler2d``
holds as it is: |sum_{n > N} term_n| <= r1^(N+1) sqrt(tail_A tail_B), the
tails by Parseval from the tables.

Rounding: the tables carry ``_mehler2d``'s running error bounds (e per
moment); a pair's degree-n term errs by at most
r1^n (|e_A| |H_B| + (|H_A| + |e_A|) |e_B|) from them (Cauchy-Schwarz), and
by at most (11 n + 14) ulps of rho^n |H_A| |H_B| from its own arithmetic
(the scalings included), rho = | |C| |_2 the norm of C's entrywise
absolute value (the recurrence run on |C| bounds every rounding of the one
run on C, and |M_n(|C|)|_2 = rho^n);
the sum is doubled for the neglected second-order terms, as in
``_mehler2d``, whose bound for the rounding of the frames (vertices and
correlations) is taken over unchanged.
"""

from libc.math cimport fabs, sqrt
from libc.stdlib cimport free, malloc

from trajrisk._ck._inline2d cimport DBL_EPSILON, pq_upper, spectral_norm
from trajrisk._ck._mehler2d cimport NMAX, Poly, _poly_degree, _poly_moments, _poly_setup, _poly_size

cdef double EPS = DBL_EPSILON
cdef double TWO_PI = 6.283185307179586
# share of tol for truncation and rounding: _mehler2d's, which its series_need
# (the tables' orders) assumes; were they to differ, pairs would only fall back
cdef double MEHLER_FRAC = 0.5

# 1 / k, sqrt(k!) (each within 2 k ulps)
cdef double INV[NMAX + 2]
cdef double SQF[NMAX + 2]
SQF[0] = 1.0
INV[0] = 0.0
for _k in range(1, NMAX + 2):
    INV[_k] = 1.0 / _k
    SQF[_k] = SQF[_k - 1] * sqrt(<double>_k)

# layout of one table (doubles): a header, four per-degree arrays, then the
# packed moments He_a He_c (not normalized: Hn(a, c) sqrt(a! c!)), degree n
# at offset n (n + 1) / 2, index c
DEF HEAD = 4  # order, vmax, sE00, number of edges


cdef Py_ssize_t table_size(int N) noexcept nogil:
    return HEAD + 4 * (N + 1) + (N + 1) * (N + 2) // 2


cdef int table_fill(double* T, const double* verts, int V, int N, double* scratch) noexcept nogil:
    """The moment table of the ccw polygon verts (V, 2) up to order N
    (1 <= N <= NMAX) into T (table_size(N) doubles), with scratch of
    _mehler2d._poly_size(V, N) doubles. Per degree n: the Parseval sum
    cum[n] = sum_{1 <= k <= n} |Hn(k)|^2 with the bound slk[n] of its
    inputs' errors, the norm |Hn(n)| (rounded up) and the norm of its error
    bounds; then the moments times sqrt(a! c!) (within 2 n + 3 ulps of
    their computed values), what :c:func:`kibble_pair` multiplies."""
    cdef Poly P
    cdef int n, c
    cdef double* cum = T + HEAD
    cdef double* slk = cum + (N + 1)
    cdef double* nrm = slk + (N + 1)
    cdef double* enr = nrm + (N + 1)
    cdef double* H = enr + (N + 1)
    cdef double s2, e2, cb = 0.0, sl = 0.0, h, e
    _poly_setup(&P, scratch, verts, V, 1.0, 0.0, 0.0, 1.0, N)
    T[0] = N
    T[1] = P.vmax
    T[2] = P.sE00
    T[3] = P.ne
    cum[0] = slk[0] = nrm[0] = enr[0] = 0.0
    H[0] = 0.0  # degree 0 is the mass, given with the pair
    for n in range(1, N + 1):
        if n >= 2:
            _poly_degree(&P, n - 1)
        _poly_moments(&P, n)
        s2 = 0.0
        e2 = 0.0
        for c in range(n + 1):
            h = P.H[c]
            e = P.eH[c]
            H[n * (n + 1) // 2 + c] = h * (SQF[n - c] * SQF[c])
            s2 += h * h
            e2 += e * e
            sl += e * (2.0 * fabs(h) + e)
        cb += s2
        cum[n] = cb
        slk[n] = sl
        nrm[n] = sqrt(s2) * (1.0 + (n + 4) * EPS)
        enr[n] = sqrt(e2) * (1.0 + (n + 4) * EPS)
    return 0


cdef inline double abs_norm(const double* C) noexcept nogil:
    """| |C| |_2 of a row-major 2x2 matrix's entrywise absolute value."""
    cdef double A[4]
    A[0] = fabs(C[0])
    A[1] = fabs(C[1])
    A[2] = fabs(C[2])
    A[3] = fabs(C[3])
    return spectral_norm(A)


cdef int kibble_pair(const double* TA, const double* TB, const double* C, const double* K, int nmax, double tol,
                     double ps, double pse, double pt, double pte, double* M0, double* M1,
                     double* val, double* err) noexcept nogil:
    """One pair by the series on the tables TA, TB (table_fill), C (2, 2)
    the cross-covariance of the tables' frames, K (2, 2) the pair's
    ``_pair2d`` matrix (its r1 bounds C's, padded for rounding), at most
    nmax orders (and the tables' own), M0, M1
    scratch of (NMAX + 1)^2 doubles. Returns 1 when the series met
    MEHLER_FRAC tol within the tables' orders (val, err set, err rigorous),
    0 when it did not (val, err undefined)."""
    cdef int NA = <int> TA[0], NB = <int> TB[0], N = NA if NA < NB else NB, n, c, d, a1, row
    cdef int S = NMAX + 1
    cdef bint diag
    cdef const double* cumA = TA + HEAD
    cdef const double* slkA = cumA + (NA + 1)
    cdef const double* nrmA = slkA + (NA + 1)
    cdef const double* enrA = nrmA + (NA + 1)
    cdef const double* HA = enrA + (NA + 1)
    cdef const double* cumB = TB + HEAD
    cdef const double* slkB = cumB + (NB + 1)
    cdef const double* nrmB = slkB + (NB + 1)
    cdef const double* enrB = nrmB + (NB + 1)
    cdef const double* HB = enrB + (NB + 1)
    cdef const double* hA
    cdef const double* hB
    cdef const double* prev
    cdef double* cur
    cdef double* Mp = M0
    cdef double* Mc = M1
    cdef double* tmp
    cdef double puA = pq_upper(ps, pse), puB = pq_upper(pt, pte), budget = MEHLER_FRAC * tol
    cdef double kn = spectral_norm(K), rb, rho, pr, pho, x0, x1, v, v1, term, ssum = 0.0, sabs = 0.0, rnd = 0.0
    cdef double tailA, tailB, trunc, frame, g
    N = N if N < nmax else nmax
    val[0] = ps * pt
    err[0] = pse * pt + pte * ps + pse * pte + 4.0 * EPS
    rb = kn / sqrt(1.0 + kn * kn)
    v = spectral_norm(C)
    rb = (v if v > rb else rb) * (1.0 + 16.0 * EPS)
    trunc = rb * sqrt(puA * puB)
    if trunc <= budget:  # order 0: p_s p_t
        err[0] += trunc
        return 1
    if rb >= 1.0 or N < 1 or rb ** (N + 1) * sqrt(puA * puB) > budget:
        return 0
    rho = abs_norm(C) * (1.0 + 16.0 * EPS)
    # _mehler2d's bound for the rounding of the frames (vertices, correlations)
    frame = (8.0 * EPS * (TA[1] * TA[2] + TB[1] * TB[2])
             + 32.0 * EPS * rb * TA[2] * TB[3] / sqrt(TWO_PI * (1.0 - rb * rb)))
    diag = C[1] == 0.0 and C[2] == 0.0
    Mp[0] = 1.0
    pr = 1.0
    pho = 1.0
    for n in range(1, N + 1):
        pr *= rb
        pho *= rho
        hA = HA + n * (n + 1) // 2
        hB = HB + n * (n + 1) // 2
        term = 0.0
        if diag:
            # C diagonal (decoupled axes): so is G_n, G_n[alpha, alpha] =
            # C_11^a1 C_22^a2 / (a1! a2!), each degree from the last in n + 1 products
            Mc[n] = C[3] * INV[n] * Mp[n - 1]
            for c in range(n - 1, -1, -1):
                Mc[c] = C[0] * INV[n - c] * Mp[c]
            for c in range(n + 1):
                term += hA[c] * Mc[c] * hB[c]
        else:
            # row c of G_n = M_n scaled by 1 / sqrt(alpha! beta!) (alpha = (n - c, c)):
            # a1 G_n[alpha, beta] = sum_j C_1j G_{n-1}[alpha - e1, beta - e_j], from
            # row c (or, where a1 = 0, row n - 1 and C's second row) of G_{n-1},
            # applied to the scaled moments of B as it is made
            for c in range(n + 1):
                a1 = n - c
                if a1 >= 1:
                    x0 = C[0] * INV[a1]
                    x1 = C[1] * INV[a1]
                    row = c
                else:
                    x0 = C[2] * INV[n]
                    x1 = C[3] * INV[n]
                    row = n - 1
                prev = Mp + row * S
                cur = Mc + c * S
                cur[0] = x0 * prev[0]
                for d in range(1, n):
                    cur[d] = x0 * prev[d] + x1 * prev[d - 1]
                cur[n] = x1 * prev[n - 1]
                v = 0.0
                v1 = 0.0
                for d in range(0, n, 2):  # two sums, for the pipeline
                    v += cur[d] * hB[d]
                    v1 += cur[d + 1] * hB[d + 1]
                if not n & 1:
                    v += cur[n] * hB[n]
                term += hA[c] * (v + v1)
        ssum += term
        sabs += fabs(term)
        # the tables' errors through |M_n| <= r1^n, and this pair's arithmetic
        rnd += (pr * (enrA[n] * nrmB[n] + (nrmA[n] + enrA[n]) * enrB[n])
                + (11 * n + 14) * EPS * pho * (nrmA[n] + enrA[n]) * (nrmB[n] + enrB[n]))
        # Parseval: the tails of sum_n |Hn(n)|^2 = p (1 - p), less the rounding of the sums
        g = (n * (n + 3) // 2 + 4) * EPS
        tailA = puA - cumA[n] * (1.0 - g) + slkA[n]
        tailB = puB - cumB[n] * (1.0 - g) + slkB[n]
        tailA = tailA if tailA > 0.0 else 0.0
        tailB = tailB if tailB > 0.0 else 0.0
        trunc = pr * rb * sqrt(tailA * tailB) * (1.0 + 8.0 * EPS)
        if trunc + 2.0 * rnd <= budget:
            val[0] += ssum
            err[0] += trunc + 2.0 * rnd + (n + 2) * EPS * sabs + frame
            return 1
        tmp = Mp
        Mp = Mc
        Mc = tmp
    return 0


# ------------------------------------------------------------ Python level
def table_layout(orders):
    """Where the tables of the orders (NT,) (0: no table) go in one float64
    buffer: (off, size), table i at buf[off[i]:] (off[i] = -1 where none),
    the orders clipped to NMAX."""
    import numpy as np

    o = np.minimum(np.asarray(orders, dtype=np.intp), NMAX)
    sizes = np.where(o >= 1, HEAD + 4 * (o + 1) + (o + 1) * (o + 2) // 2, 0)
    off = np.where(o >= 1, np.cumsum(sizes) - sizes, -1)
    return off, int(sizes.sum())


def fill_tables(polys, orders, off, buf, rows):
    """The moment tables ``rows`` of the ccw polygons polys (NT, V, 2) to
    the orders (NT,) into buf at off (:func:`table_layout`). Threads may
    fill disjoint rows of one buffer at once (the loop releases the GIL)."""
    import numpy as np

    P = np.ascontiguousarray(polys, dtype=np.float64)
    o = np.ascontiguousarray(np.minimum(orders, NMAX), dtype=np.intc)
    if P.ndim != 3 or P.shape[2] != 2 or o.shape != (P.shape[0],):
        raise ValueError(f"expected polys (NT, V, 2) and orders (NT,); got {P.shape}, {o.shape}")
    R = np.ascontiguousarray(rows, dtype=np.intp)
    cdef const double[:, :, ::1] PP = P
    cdef const int[::1] OR = o
    cdef const Py_ssize_t[::1] OF = np.ascontiguousarray(off, dtype=np.intp)
    cdef const Py_ssize_t[::1] RR = R
    cdef double[::1] B = buf
    cdef Py_ssize_t i, j
    cdef int V = P.shape[1], nmx = 0
    for j in range(R.shape[0]):
        i = RR[j]
        if OR[i] >= 1 and (OF[i] < 0 or OF[i] + table_size(OR[i]) > B.shape[0]):
            raise ValueError(f"fill_tables: table {i} does not fit the buffer")
        nmx = OR[i] if OR[i] > nmx else nmx
    cdef double* scratch = <double*> malloc(max(_poly_size(V, nmx), 1) * sizeof(double))
    if scratch == NULL:
        raise MemoryError("fill_tables: out of memory")
    with nogil:
        for j in range(RR.shape[0]):
            i = RR[j]
            if OR[i] >= 1:
                table_fill(&B[OF[i]], &PP[i, 0, 0], V, OR[i], scratch)
    free(scratch)


def hermite_tables(polys, orders):
    """Moment tables of the ccw polygons polys (NT, V, 2) to the orders
    (NT,) (0: no table), in one thread: (buf, off), the tables packed in
    one float64 array, table i at buf[off[i]:] (off[i] = -1 where none)."""
    import numpy as np

    off, size = table_layout(orders)
    buf = np.empty(max(size, 1))
    fill_tables(polys, orders, off, buf, np.arange(len(off)))
    return buf, off
