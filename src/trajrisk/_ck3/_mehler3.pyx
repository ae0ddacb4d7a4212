"""Hermite moments of 3D polytopes and Mehler's expansion of pair masses (C level).

Moments (whitened coordinates z ~ N(0, I_3); He_n the probabilists'
Hermite polynomials, He_alpha(z) = He_a(z1) He_b(z2) He_c(z3)):

    H(alpha) = int_P phi_3(z) He_alpha(z) dz,   |alpha| <= N.

Since phi(x) He_k(x) = -d/dx [phi(x) He_{k-1}(x)], the divergence theorem
turns each volume moment into facet moments,

    H(alpha) = -sum_f n_{f,i} G_f(alpha - e_i)     (alpha_i >= 1),
    G_f(beta) = int_{F_f} phi_3 He_beta dS,

and each facet moment into edge moments: for a tangent t of the facet
(in-plane outward edge normals m_e, 2D divergence theorem) and its unit
normal n (n . z = h on the facet, He_{k+1}(x) = x He_k(x) - k He_{k-1}(x)),

    sum_i t_i G(beta + e_i) = -sum_e (t . m_e) E_e(beta),
    sum_i n_i G(beta + e_i) = h G(beta) - sum_i n_i beta_i G(beta - e_i),

three equations (t1, t2, n orthonormal) for the three moments one degree
up. On an edge z = q + s d (q its foot, s in [s1, s2]) the same with the
fundamental theorem of calculus along d and the two normals nu (nu . z =
nu . q on the line):

    sum_i d_i E(beta + e_i) = [phi_3 He_beta](start) - [phi_3 He_beta](end),
    sum_i nu_i E(beta + e_i) = (nu . q) E(beta) - sum_i nu_i beta_i E(beta - e_i),

from E(0) = exp(-|q|^2 / 2) / (2 pi) (Phi(s2) - Phi(s1)) and G_f(0) =
phi(h) M_2(F_f) (the 2D fan of _mass3). Checked against mpmath
(tests/test_ck3.py).

Mehler's expansion (Mehler 1866; multivariate form, e.g. Kibble 1945,
"An extension of a theorem of Mehler's on Hermite polynomials", Proc.
Cambridge Philos. Soc. 41): for z, y ~ N(0, I_3) with E[z y^T] = K,

    P(z in A, y in B) = sum_n sum_{|alpha| = n} H^A(alpha) [u^alpha] Q^B_n(K^T u),
    Q^B_n(v) = sum_{|beta| = n} H^B(beta) / beta! v^beta

(the degree-n term of the expansion of the density, phi(z) phi(y)
sum_n <He_n(z), K^{(x)n} He_n(y)> / n!, integrated over A x B: applying K
to every index of the symmetric tensor H^B_n is, for its ternary form, the
linear substitution v = K^T u; [u^alpha] takes a coefficient).
The substitution is factored as P^T L D U Q^T (LU with complete pivoting,
|L_ij|, |U_ij / U_ii| <= 1): permutations, six shears with factors at most
1 and a scaling.

Truncation (orthonormal basis He_alpha / sqrt(alpha!), Parseval
sum_n beta_n = p with beta_n = sum_{|alpha|=n} H(alpha)^2 / alpha!; the
degree-n part of the Mehler operator has norm r1^n, r1 = |K|_2): the
terms after order N sum to at most

    r1^(N+1) sqrt((p_A - sum_{n<=N} beta^A_n) (p_B - sum_{n<=N} beta^B_n)).
"""

from libc.math cimport sqrt, exp, fabs, M_PI

import numpy as np

from ._special cimport phi, phi_diff
from ._mass3 cimport chol3, whiten3, whitened_facets, std_polygon_mass_inplane

cdef double EPS = 2.220446049250313e-16


cdef inline Py_ssize_t tri(Py_ssize_t n) noexcept nogil:
    """Multi-indices of degree < n: n (n + 1) (n + 2) / 6."""
    return n * (n + 1) * (n + 2) // 6


cdef inline Py_ssize_t pos(Py_ssize_t j, Py_ssize_t k) noexcept nogil:
    """Position of (i, j, k) within its degree (i = n - j - k)."""
    return (j + k) * (j + k + 1) // 2 + k


def n_moments(int N):
    """Number of multi-indices of degree <= N (the length of a moment vector)."""
    return tri(N + 1)


cdef void _frame(const double* d, double* R) noexcept nogil:
    """Orthonormal rows R[0] = d, R[1], R[2] (d a unit vector)."""
    cdef double ax = fabs(d[0]), ay = fabs(d[1]), az = fabs(d[2]), e0 = 0.0, e1 = 0.0, e2 = 0.0, dot, ln
    if ax <= ay and ax <= az:
        e0 = 1.0
    elif ay <= az:
        e1 = 1.0
    else:
        e2 = 1.0
    R[0] = d[0]
    R[1] = d[1]
    R[2] = d[2]
    dot = e0 * d[0] + e1 * d[1] + e2 * d[2]
    R[3] = e0 - dot * d[0]
    R[4] = e1 - dot * d[1]
    R[5] = e2 - dot * d[2]
    ln = sqrt(R[3] * R[3] + R[4] * R[4] + R[5] * R[5])
    R[3] /= ln
    R[4] /= ln
    R[5] /= ln
    R[6] = d[1] * R[5] - d[2] * R[4]
    R[7] = d[2] * R[3] - d[0] * R[5]
    R[8] = d[0] * R[4] - d[1] * R[3]


cdef void _step_up(double* X, int n, const double* R, const double* b) noexcept nogil:
    """Given, for every beta of degree n, the right-hand sides b[3 * pos] of
    the three equations sum_i R[r, i] X(beta + e_i) = b_r (R orthonormal),
    fill X at degree n + 1 (each from its parent beta = gamma - e_i, i the
    first nonzero index of gamma: X(gamma) = sum_r R[r, i] b_r)."""
    cdef Py_ssize_t m, k, p, o1 = tri(n + 1)
    for m in range(n + 1):
        for k in range(m + 1):
            p = pos(m - k, k)
            # gamma = beta + e_0: same (j, k)
            X[o1 + p] = R[0] * b[3 * p] + R[3] * b[3 * p + 1] + R[6] * b[3 * p + 2]
    for k in range(n + 1):
        # beta = (0, n - k, k): gamma = beta + e_1 = (0, n - k + 1, k)
        p = pos(n - k, k)
        X[o1 + pos(n - k + 1, k)] = R[1] * b[3 * p] + R[4] * b[3 * p + 1] + R[7] * b[3 * p + 2]
    p = pos(0, n)
    X[o1 + pos(0, n + 1)] = R[2] * b[3 * p] + R[5] * b[3 * p + 1] + R[8] * b[3 * p + 2]


cdef void _normal_rhs(const double* X, int n, const double* nu, double c, double* b, int r) noexcept nogil:
    """b[3 pos + r] = c X(beta) - sum_i nu_i beta_i X(beta - e_i) for |beta| = n."""
    cdef Py_ssize_t m, k, j, i, p, o = tri(n), om = tri(n - 1) if n > 0 else 0
    cdef double s
    for m in range(n + 1):
        for k in range(m + 1):
            j = m - k
            i = n - m
            p = pos(j, k)
            s = c * X[o + p]
            if i > 0:
                s -= nu[0] * i * X[om + pos(j, k)]
            if j > 0:
                s -= nu[1] * j * X[om + pos(j - 1, k)]
            if k > 0:
                s -= nu[2] * k * X[om + pos(j, k - 1)]
            b[3 * p + r] = s


cdef void _edge_moments(const double* P, const double* Q, const double* hP, const double* hQ, int N1, int Nmax,
                        double* E, double* b) noexcept nogil:
    """Edge moments E(beta), |beta| <= Nmax, of the segment P -> Q; hP, hQ:
    phi_3 at the vertex times He_k of its coordinates, (3, N1) each
    (row 0 carries the factor phi_3)."""
    cdef double d[3]
    cdef double R[9]
    cdef double q[3]
    cdef double ln, s1, s2, r2, mag, c1, c2
    cdef Py_ssize_t m, k, j, i, p, o
    cdef int n
    d[0] = Q[0] - P[0]
    d[1] = Q[1] - P[1]
    d[2] = Q[2] - P[2]
    ln = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    d[0] /= ln
    d[1] /= ln
    d[2] /= ln
    s1 = P[0] * d[0] + P[1] * d[1] + P[2] * d[2]
    s2 = Q[0] * d[0] + Q[1] * d[1] + Q[2] * d[2]
    q[0] = P[0] - s1 * d[0]
    q[1] = P[1] - s1 * d[1]
    q[2] = P[2] - s1 * d[2]
    r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
    _frame(d, R)
    c1 = R[3] * q[0] + R[4] * q[1] + R[5] * q[2]
    c2 = R[6] * q[0] + R[7] * q[1] + R[8] * q[2]
    E[0] = exp(-0.5 * r2) / (2.0 * M_PI) * phi_diff(s1, s2, &mag)
    for n in range(Nmax):
        o = tri(n)
        for m in range(n + 1):
            for k in range(m + 1):
                j = m - k
                i = n - m
                p = pos(j, k)
                b[3 * p] = hP[i] * hP[N1 + j] * hP[2 * N1 + k] - hQ[i] * hQ[N1 + j] * hQ[2 * N1 + k]
        _normal_rhs(E, n, &R[3], c1, b, 1)
        _normal_rhs(E, n, &R[6], c2, b, 2)
        _step_up(E, n, R, b)


cdef void _hermite_table(const double* z, int N1, double* out) noexcept nogil:
    """out[c * N1 + k] = He_k(z_c), times phi_3(z) in row 0."""
    cdef int c, k
    cdef double x
    for c in range(3):
        x = z[c]
        out[c * N1] = 1.0
        if N1 > 1:
            out[c * N1 + 1] = x
        for k in range(2, N1):
            out[c * N1 + k] = x * out[c * N1 + k - 1] - (k - 1) * out[c * N1 + k - 2]
    x = exp(-0.5 * (z[0] * z[0] + z[1] * z[1] + z[2] * z[2])) / (2.0 * M_PI * sqrt(2.0 * M_PI))
    for k in range(N1):
        out[k] *= x


cdef void moments(const double* W, const double* nrm, const double* hh, int F, int V, int NE,
                  const int* fstart, const int* fvert, const int* fedge, const int* edges,
                  double p0, int N, double* H, double* work) noexcept nogil:
    """Volume moments H (tri(N + 1),) of the whitened polytope; p0 = H(0).
    ``work`` holds at least V * 3 * (N + 1) + NE * tri(N) + F * tri(N + 1) + 3 * (N + 2)^2 doubles."""
    cdef int N1 = N + 1, f, e, k, kk, n, r
    cdef Py_ssize_t nG = tri(N), m, j, i, p, o
    cdef double* hv = work
    cdef double* Ee = hv + V * 3 * N1
    cdef double* Gf = Ee + NE * (nG if nG > 0 else 1)
    cdef double* b = Gf + F * tri(N1)
    cdef double R[9]
    cdef double t[3]
    cdef double err, s, mx, my, mz, c1, c2
    cdef const double* nf
    for k in range(V):
        _hermite_table(&W[3 * k], N1, &hv[k * 3 * N1])
    H[0] = p0
    if N == 0:
        return
    # edges: moments of degree <= N - 2
    for e in range(NE):
        Ee[e * nG] = 0.0
        if N >= 2:
            _edge_moments(&W[3 * edges[2 * e]], &W[3 * edges[2 * e + 1]], &hv[edges[2 * e] * 3 * N1],
                          &hv[edges[2 * e + 1] * 3 * N1], N1, N - 2, &Ee[e * nG], b)
        else:
            _edge_moments(&W[3 * edges[2 * e]], &W[3 * edges[2 * e + 1]], &hv[edges[2 * e] * 3 * N1],
                          &hv[edges[2 * e + 1] * 3 * N1], N1, 0, &Ee[e * nG], b)
    # facets: moments of degree <= N - 1
    for f in range(F):
        nf = &nrm[3 * f]
        _frame(nf, R)  # rows: n, t1, t2
        Gf[f * nG] = phi(hh[f]) * std_polygon_mass_inplane(W, nf, hh[f], 0, fstart[f], fstart[f + 1], fvert, 1e-300, &err)
        for n in range(N - 1):
            o = tri(n)
            for m in range(n + 1):
                for kk in range(m + 1):
                    b[3 * pos(m - kk, kk) + 1] = 0.0
                    b[3 * pos(m - kk, kk) + 2] = 0.0
            for k in range(fstart[f], fstart[f + 1]):
                i = fvert[k]
                j = fvert[fstart[f] + (k - fstart[f] + 1) % (fstart[f + 1] - fstart[f])]
                # outward in-plane normal of the edge i -> j: tau x n
                t[0] = W[3 * j] - W[3 * i]
                t[1] = W[3 * j + 1] - W[3 * i + 1]
                t[2] = W[3 * j + 2] - W[3 * i + 2]
                s = sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                if s == 0.0:
                    continue
                mx = (t[1] * nf[2] - t[2] * nf[1]) / s
                my = (t[2] * nf[0] - t[0] * nf[2]) / s
                mz = (t[0] * nf[1] - t[1] * nf[0]) / s
                c1 = R[3] * mx + R[4] * my + R[5] * mz
                c2 = R[6] * mx + R[7] * my + R[8] * mz
                e = fedge[k]
                for m in range(n + 1):
                    for kk in range(m + 1):
                        p = pos(m - kk, kk)
                        b[3 * p + 1] -= c1 * Ee[e * nG + o + p]
                        b[3 * p + 2] -= c2 * Ee[e * nG + o + p]
            _normal_rhs(&Gf[f * nG], n, nf, hh[f], b, 0)
            _step_up(&Gf[f * nG], n, R, b)
    # volume: H(alpha) = -sum_f n_{f,i} G_f(alpha - e_i), i the first nonzero index
    for n in range(N):
        o = tri(n)
        for m in range(n + 1):
            for kk in range(m + 1):
                p = pos(m - kk, kk)
                s = 0.0
                for f in range(F):
                    s -= nrm[3 * f] * Gf[f * nG + o + p]
                H[tri(n + 1) + p] = s
        for kk in range(n + 1):
            p = pos(n - kk, kk)
            s = 0.0
            for f in range(F):
                s -= nrm[3 * f + 1] * Gf[f * nG + o + p]
            H[tri(n + 1) + pos(n - kk + 1, kk)] = s
        p = pos(0, n)
        s = 0.0
        for f in range(F):
            s -= nrm[3 * f + 2] * Gf[f * nG + o + p]
        H[tri(n + 1) + pos(0, n + 1)] = s


def moments_batch(const double[:, ::1] mean, const double[:, :, ::1] cov, const double[:, ::1] verts,
                  const double[:, ::1] A, const double[::1] b, const int[::1] fstart, const int[::1] fvert,
                  const int[::1] fedge, const int[:, ::1] edges, const double[::1] p0, int N):
    """Hermite moments of one polytope under a batch of Gaussians.

    Parameters
    ----------
    mean : (M, 3); cov : (M, 3, 3), positive definite
    verts, A, b, fstart, fvert, fedge, edges : the polytope's Topology
    p0 : (M,), the masses (moment of order 0)
    N : int, the largest degree

    Returns
    -------
    H : ndarray, shape (M, n_moments(N))
        Moments in the whitened coordinates z = L^-1 (x - mean), L the
        lower Cholesky factor; index of (i, j, k), n = i + j + k:
        n (n + 1) (n + 2) / 6 + (j + k) (j + k + 1) / 2 + k.
    beta : ndarray, shape (M, N + 1)
        beta_n = sum_{|alpha| = n} H(alpha)^2 / alpha!.
    """
    cdef Py_ssize_t M = mean.shape[0], V = verts.shape[0], F = A.shape[0], NE = edges.shape[0], i, v, n, m, k, j, ii
    cdef Py_ssize_t K = tri(N + 1)
    H_arr = np.zeros((M, K))
    B_arr = np.zeros((M, N + 1))
    cdef double[:, ::1] H = H_arr
    cdef double[:, ::1] Bt = B_arr
    cdef double[:, ::1] W = np.empty((V, 3))
    cdef double[:, ::1] nrm = np.empty((F, 3))
    cdef double[::1] hh = np.empty(F)
    cdef double[::1] fact = np.ones(N + 2)
    cdef Py_ssize_t nwork = V * 3 * (N + 1) + NE * max(tri(N), 1) + F * tri(N + 1) + 3 * (N + 2) * (N + 2)
    cdef double[::1] work = np.empty(nwork)
    cdef double L[18]  # (chol3: double-double)
    cdef double s, x
    for n in range(1, N + 2):
        fact[n] = fact[n - 1] * n
    with nogil:
        for i in range(M):
            if not chol3(&cov[i, 0, 0], L):
                continue
            for v in range(V):
                whiten3(L, &mean[i, 0], &verts[v, 0], &W[v, 0])
            whitened_facets(L, &mean[i, 0], &A[0, 0], &b[0], <int> F, &nrm[0, 0], &hh[0], NULL)
            moments(&W[0, 0], &nrm[0, 0], &hh[0], <int> F, <int> V, <int> NE, &fstart[0], &fvert[0], &fedge[0],
                    &edges[0, 0], p0[i], N, &H[i, 0], &work[0])
            for n in range(N + 1):
                s = 0.0
                for m in range(n + 1):
                    for k in range(m + 1):
                        j = m - k
                        ii = n - m
                        x = H[i, tri(n) + pos(j, k)]
                        s += x * x / (fact[ii] * fact[j] * fact[k])
                Bt[i, n] = s
    return H_arr, B_arr


cdef void _shear(double* c, double* tmp, int n, int vi, int vj, double s, const double* binom, int NB) noexcept nogil:
    """Substitute v_vi = u_vi + s u_vj in the degree-n form c (index pos(e1, e2)).
    For each exponent r of the third variable the binary part sum_a x_a
    v_vi^a v_vj^(d - a) (d = n - r) becomes, with t = v_vi / v_vj, the
    polynomial sum_a x_a t^a shifted to t + s: a Taylor shift by Horner's
    scheme (d^2 / 2 multiply-adds)."""
    cdef int e[3]
    cdef int vk = 3 - vi - vj, r, d, a, i, j
    if s == 0.0:
        return
    for r in range(n + 1):
        d = n - r
        e[vk] = r
        for a in range(d + 1):
            e[vi] = a
            e[vj] = d - a
            tmp[a] = c[pos(e[1], e[2])]
        for i in range(d):
            for j in range(d - 1, i - 1, -1):
                tmp[j] += s * tmp[j + 1]
        for a in range(d + 1):
            e[vi] = a
            e[vj] = d - a
            c[pos(e[1], e[2])] = tmp[a]


cdef int _lu_complete(const double* M, int* p, int* q, double* L, double* D, double* U) noexcept nogil:
    """P M Q = L diag(D) U with complete pivoting: L unit lower, U unit upper,
    |L_ij| <= 1, |U_ij| <= 1 (rows of a zero pivot are zero). M row-major 3x3;
    p, q the row and column orders."""
    cdef double A[9]
    cdef int i, j, k, bi, bj, t
    cdef double best, f
    for i in range(9):
        A[i] = M[i]
        L[i] = 1.0 if i % 4 == 0 else 0.0
        U[i] = 1.0 if i % 4 == 0 else 0.0
    for i in range(3):
        p[i] = i
        q[i] = i
    for k in range(3):
        best = -1.0
        bi = bj = k
        for i in range(k, 3):
            for j in range(k, 3):
                if fabs(A[3 * i + j]) > best:
                    best = fabs(A[3 * i + j])
                    bi = i
                    bj = j
        # swap rows k, bi of A and of L's computed part; columns k, bj of A
        for j in range(3):
            f = A[3 * k + j]
            A[3 * k + j] = A[3 * bi + j]
            A[3 * bi + j] = f
        for j in range(k):
            f = L[3 * k + j]
            L[3 * k + j] = L[3 * bi + j]
            L[3 * bi + j] = f
        t = p[k]
        p[k] = p[bi]
        p[bi] = t
        for i in range(3):
            f = A[3 * i + k]
            A[3 * i + k] = A[3 * i + bj]
            A[3 * i + bj] = f
        for i in range(k):
            f = U[3 * i + k]
            U[3 * i + k] = U[3 * i + bj]
            U[3 * i + bj] = f
        t = q[k]
        q[k] = q[bj]
        q[bj] = t
        D[k] = A[4 * k]
        if D[k] == 0.0:
            for j in range(k, 3):
                D[j] = 0.0
            return 0
        for j in range(k + 1, 3):
            U[3 * k + j] = A[3 * k + j] / D[k]
        for i in range(k + 1, 3):
            L[3 * i + k] = A[3 * i + k] / D[k]
            for j in range(k + 1, 3):
                A[3 * i + j] -= L[3 * i + k] * A[3 * k + j]
    return 0


cdef void mehler_terms(const double* HA, const double* HB, const double* K, int N, double* c, double* tmp,
                       const double* binom, int NB, const double* fact, double* terms) noexcept nogil:
    """terms[n] = sum_{|alpha|=n} H^A(alpha) [u^alpha] Q^B_n(K^T u), n <= N
    (module docstring); K row-major, K[i, j] = E[z_i y_j]."""
    cdef double M[9]
    cdef double L[9]
    cdef double U[9]
    cdef double D[3]
    cdef int p[3]
    cdef int q[3]
    cdef int g[3]
    cdef int bt[3]
    cdef int n, mm, kk, i
    cdef Py_ssize_t o
    cdef double s, sc
    for i in range(3):
        for n in range(3):
            M[3 * i + n] = K[3 * n + i]  # M = K^T
    _lu_complete(M, p, q, L, D, U)
    for n in range(N + 1):
        o = tri(n)
        # x_i = v_{p(i)}: coefficient of x^g is that of v^b with b_{p(i)} = g_i
        for mm in range(n + 1):
            for kk in range(mm + 1):
                g[0] = n - mm
                g[1] = mm - kk
                g[2] = kk
                bt[p[0]] = g[0]
                bt[p[1]] = g[1]
                bt[p[2]] = g[2]
                c[pos(g[1], g[2])] = HB[o + pos(bt[1], bt[2])] / (fact[bt[0]] * fact[bt[1]] * fact[bt[2]])
        # x = L w: L = E10 E20 E21
        _shear(c, tmp, n, 1, 0, L[3], binom, NB)
        _shear(c, tmp, n, 2, 0, L[6], binom, NB)
        _shear(c, tmp, n, 2, 1, L[7], binom, NB)
        # w = D y
        for mm in range(n + 1):
            for kk in range(mm + 1):
                sc = 1.0
                for i in range(n - mm):
                    sc *= D[0]
                for i in range(mm - kk):
                    sc *= D[1]
                for i in range(kk):
                    sc *= D[2]
                c[pos(mm - kk, kk)] *= sc
        # y = U u': U = E12 E01 E02
        _shear(c, tmp, n, 1, 2, U[5], binom, NB)
        _shear(c, tmp, n, 0, 1, U[1], binom, NB)
        _shear(c, tmp, n, 0, 2, U[2], binom, NB)
        # u'_j = u_{q(j)}: pair with H^A at alpha, alpha_{q(j)} = g_j
        s = 0.0
        for mm in range(n + 1):
            for kk in range(mm + 1):
                g[0] = n - mm
                g[1] = mm - kk
                g[2] = kk
                bt[q[0]] = g[0]
                bt[q[1]] = g[1]
                bt[q[2]] = g[2]
                s += c[pos(g[1], g[2])] * HA[o + pos(bt[1], bt[2])]
        terms[n] = s


def mehler_batch(const double[:, ::1] HA, const double[:, ::1] HB, const Py_ssize_t[::1] ia, const Py_ssize_t[::1] ib,
                 const double[:, :, ::1] K, const int[::1] order):
    """Mehler's expansion of P(z in A, y in B) per pair, to the given order.

    Parameters
    ----------
    HA, HB : (MA, n_moments(Nmax)), (MB, n_moments(Nmax))
        Moment tables (:func:`moments_batch`) of the s and t sides.
    ia, ib : (P,) rows of HA, HB of each pair
    K : (P, 3, 3), E[z y^T] in the whitened coordinates of the two sides
    order : (P,) int, the truncation order N of each pair (<= Nmax)

    Returns
    -------
    terms : ndarray, shape (P, Nmax + 1)
        The degree-n terms (zero past each pair's order); their sum is the
        truncated expansion.
    """
    cdef Py_ssize_t P = ia.shape[0], k
    cdef int Nmax = 0
    for k in range(P):
        if order[k] > Nmax:
            Nmax = order[k]
    cdef int NB = Nmax + 1, a, m
    out = np.zeros((P, Nmax + 1))
    cdef double[:, ::1] T = out
    cdef double[::1] binom = np.zeros(NB * NB)
    cdef double[::1] fact = np.ones(NB + 1)
    cdef double[::1] c = np.empty((NB + 1) * (NB + 2) // 2)
    cdef double[::1] tmp = np.empty((NB + 1) * (NB + 2) // 2)
    for a in range(NB):
        binom[a * NB] = 1.0
        for m in range(1, a + 1):
            binom[a * NB + m] = binom[(a - 1) * NB + m - 1] + (binom[(a - 1) * NB + m] if m < a else 0.0)
    for a in range(1, NB + 1):
        fact[a] = fact[a - 1] * a
    with nogil:
        for k in range(P):
            mehler_terms(&HA[ia[k], 0], &HB[ib[k], 0], &K[k, 0, 0], order[k], &c[0], &tmp[0], &binom[0], NB, &fact[0], &T[k, 0])
    return out
