# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Mehler's series for the 2D pair mass P(z in A, K z + u in B),
z, u ~ N(0, I_2), with a proven error bound (weakly correlated pairs).

Whiten both points: z and
y' = W y, W (I + K K^T) W^T = I (W = L^-1, L the Cholesky factor, so
det W > 0 keeps B' = W B ccw), cross-covariance K' = K^T W^T. In the
signed SVD frames of K' = U diag(r1, r2) V^T (U, V rotations,
r1 >= |r2|) the joint density is a product of two 1D Mehler series
(Mehler 1866; Kibble 1945 for the multivariate form), so

    P = sum_{a, c >= 0} r1^a r2^c Hn_A(a, c) Hn_B(a, c),
    Hn_P(a, c) = int_P phi_2(x) He_a(x1) He_c(x2) dx / sqrt(a! c!)

(moments of the rotated polygons in the orthonormal Hermite basis;
Hn(0, 0) = p, the given marginal mass). The moments follow from the
divergence theorem, Hn(a, c) = -sum_e n1_e En_e(a - 1, c) / sqrt(a)
(a >= 1; in x2 for a = 0), with En_e(a, c) = int_e phi_2 He_a He_c ds /
sqrt(a! c!), and En_e by a two-term recurrence in each index along the
edge (He_{a+1} = x He_a - a He_{a-1} and integration by parts in the
tangent coordinate; see :func:`_poly_degree`). Truncation after order N is
bounded rigorously by Cauchy-Schwarz and Parseval in the orthonormal
basis: with beta_n = sum_{a+c=n} Hn(a, c)^2 (sum_{n>=1} beta_n =
p (1 - p)),

    |sum_{n>N} term_n| <= r1^(N+1) sqrt(tail_A tail_B),
    tail = p (1 - p) - sum_{1<=n<=N} beta_n.

The order grows until that bound plus the rounding bound meets the
pair's share of tol. Rounding: a first-order running error bound
(Wilkinson) propagated through every recurrence, doubled for the
neglected second-order terms, plus a bound for the rounding of the
frames (vertices and correlations; see :func:`mehler_pair`); elementary
functions (exp, erfc) are taken as accurate to a few ulps.
"""

from libc.math cimport atan2, ceil, cos, erfc, exp, fabs, hypot, log2, sin, sqrt

from trajrisk._ck._inline2d cimport DBL_EPSILON, cdptr, dptr, fmax2, pq_upper, spectral_norm
from trajrisk._ck._work2d cimport PairWork, grow_mom

cdef double EPS = DBL_EPSILON
cdef double TWO_PI = 6.283185307179586
cdef double INV_SQRT2 = 0.7071067811865476
cdef double INV_SQRT_TWO_PI = 0.3989422804014327

cdef double MEHLER_FRAC = 0.5  # share of tol for truncation and rounding
cdef double MEHLER_R1 = 0.6    # largest r1 for which mehler_need answers (Plackett is cheaper beyond)

# sqrt(k), 1 / sqrt(k)
cdef double SQ[NMAX + 2]
cdef double ISQ[NMAX + 2]
for _k in range(NMAX + 2):
    SQ[_k] = sqrt(<double>_k)
    ISQ[_k] = 1.0 / SQ[_k] if _k else 0.0


cdef int _poly_size(int V, int nmax) noexcept nogil:
    return 11 * V + 12 * V * (nmax + 1) + 2 * (nmax + 1)


cdef void _poly_setup(Poly* P, double* buf, const double* verts, int V, double m00, double m01,
                      double m10, double m11, int nmax) noexcept nogil:
    """The polygon M verts (M = [[m00, m01], [m10, m11]], a rotation times a
    whitening) in its moment frame: vertices, phi_2 there, edge frames, and
    the degree-0 edge integrals En(0, 0) = phi(h) (Phi(t2) - Phi(t1))."""
    cdef int i, j, S = nmax + 1
    cdef double x, y, ex, ey, L, tx, ty, h, t1, t2, D, eD, f1, f2, pe
    P.V, P.S, P.ne, P.hdeg = V, S, 0, 1
    P.vmax = 0.0
    P.sE00 = 0.0
    P.vx = buf
    P.vy = buf + V
    P.ph = buf + 2 * V
    P.eph = buf + 3 * V
    P.nu1 = buf + 4 * V
    P.nu2 = buf + 5 * V
    P.ta1 = buf + 6 * V
    P.ta2 = buf + 7 * V
    P.hh = buf + 8 * V
    P.iv0 = buf + 9 * V
    P.H = buf + 11 * V
    P.eH = P.H + S
    P.hx = P.eH + S
    P.ehx = P.hx + V * S
    P.hy = P.ehx + V * S
    P.ehy = P.hy + V * S
    P.E = P.ehy + V * S
    P.eE = P.E + 3 * V * S
    P.Bv = P.eE + 3 * V * S
    P.eBv = P.Bv + V * S
    P.hdeg = 0  # vertex values not yet computed (orders <= 1 need none)
    for i in range(V):
        x = verts[2 * i]
        y = verts[2 * i + 1]
        P.vx[i] = m00 * x + m01 * y
        P.vy[i] = m10 * x + m11 * y
        P.vmax = fmax2(P.vmax, fmax2(fabs(P.vx[i]), fabs(P.vy[i])))
    for i in range(V):
        j = i + 1 if i + 1 < V else 0
        ex = P.vx[j] - P.vx[i]
        ey = P.vy[j] - P.vy[i]
        L = hypot(ex, ey)
        if not L > 0.0:
            continue
        tx, ty = ex / L, ey / L
        h = ty * P.vx[i] - tx * P.vy[i]
        t1 = tx * P.vx[i] + ty * P.vy[i]
        t2 = tx * P.vx[j] + ty * P.vy[j]
        P.nu1[P.ne] = ty
        P.nu2[P.ne] = -tx
        P.ta1[P.ne] = tx
        P.ta2[P.ne] = ty
        P.hh[P.ne] = h
        P.iv0[P.ne] = i
        # En(0, 0), Phi(t2) - Phi(t1) on the side of the smaller tails; erfc
        # has a relative error of a few ulps, amplified by its argument's
        # rounding by about 2 x^2
        if t1 >= 0.0:
            f1, f2 = erfc(t1 * INV_SQRT2), erfc(t2 * INV_SQRT2)
            D = 0.5 * (f1 - f2)
        elif t2 <= 0.0:
            f1, f2 = erfc(-t2 * INV_SQRT2), erfc(-t1 * INV_SQRT2)
            D = 0.5 * (f1 - f2)
        else:
            f1, f2 = erfc(t2 * INV_SQRT2), erfc(-t1 * INV_SQRT2)
            D = 1.0 - 0.5 * (f1 + f2)
        eD = 0.5 * (f1 * (4.0 + t1 * t1 + t2 * t2) + f2 * (4.0 + t1 * t1 + t2 * t2)) * EPS + 2.0 * EPS * fabs(D)
        pe = exp(-0.5 * h * h) * INV_SQRT_TWO_PI
        P.E[P.ne * S] = pe * D
        P.sE00 += fabs(pe * D)
        P.eE[P.ne * S] = pe * eD + fabs(pe * D) * (4.0 + h * h) * EPS
        P.ne += 1


cdef void _poly_hermite(Poly* P, int k) noexcept nogil:
    """Extend the vertices' normalized Hermite values He_j(x) / sqrt(j!) to
    degree k: He_{j+1} = x He_j - j He_{j-1}, normalized (with a running
    error bound)."""
    cdef int i, j, S = P.S
    cdef double x, y, a, b
    if P.hdeg == 0:
        for i in range(P.V):
            x, y = P.vx[i], P.vy[i]
            P.ph[i] = exp(-0.5 * (x * x + y * y)) / TWO_PI
            P.eph[i] = (4.0 + x * x + y * y) * EPS
            P.hx[i * S] = 1.0
            P.hy[i * S] = 1.0
            P.ehx[i * S] = 0.0
            P.ehy[i * S] = 0.0
            if S > 1:
                P.hx[i * S + 1] = x
                P.hy[i * S + 1] = y
                P.ehx[i * S + 1] = 0.0
                P.ehy[i * S + 1] = 0.0
        P.hdeg = 1
    for j in range(P.hdeg, k):
        # j -> j + 1
        for i in range(P.V):
            x, y = P.vx[i], P.vy[i]
            a = x * P.hx[i * S + j]
            b = SQ[j] * P.hx[i * S + j - 1]
            P.hx[i * S + j + 1] = (a - b) * ISQ[j + 1]
            P.ehx[i * S + j + 1] = ((fabs(x) * P.ehx[i * S + j] + SQ[j] * P.ehx[i * S + j - 1])
                                   + 5.0 * EPS * (fabs(a) + fabs(b))) * ISQ[j + 1]
            a = y * P.hy[i * S + j]
            b = SQ[j] * P.hy[i * S + j - 1]
            P.hy[i * S + j + 1] = (a - b) * ISQ[j + 1]
            P.ehy[i * S + j + 1] = ((fabs(y) * P.ehy[i * S + j] + SQ[j] * P.ehy[i * S + j - 1])
                                   + 5.0 * EPS * (fabs(a) + fabs(b))) * ISQ[j + 1]
    if k > P.hdeg:
        P.hdeg = k


cdef void _vertex_terms(Poly* P, int d) noexcept nogil:
    """phi_2(v) He_a(v1) He_c(v2) / sqrt(a! c!), a + c = d, at every vertex
    (index c), with error bounds: the boundary terms of the degree-(d + 1)
    recurrence, shared by the two edges at each vertex."""
    cdef int v, c, S = P.S
    cdef double hx, hy, b, ph, ep
    cdef double eps3 = 3.0 * EPS
    cdef cdptr HX
    cdef cdptr HY
    cdef cdptr EX
    cdef cdptr EY
    cdef dptr BV
    cdef dptr EB
    for v in range(P.V):
        ph = P.ph[v]
        ep = P.eph[v] + eps3
        HX = P.hx + v * S
        HY = P.hy + v * S
        EX = P.ehx + v * S
        EY = P.ehy + v * S
        BV = P.Bv + v * S
        EB = P.eBv + v * S
        for c in range(d + 1):
            hx = HX[d - c]
            hy = HY[c]
            b = ph * hx * hy
            BV[c] = b
            EB[c] = ph * (EX[d - c] * fabs(hy) + fabs(hx) * EY[c]) + fabs(b) * ep


cdef void _poly_degree(Poly* P, int d) noexcept nogil:
    """Edge integrals En(a, c), a + c = d >= 1, from degrees d - 1 and d - 2.

    Along an edge z = h nu + t tau, t in [t1, t2], phi_2(z) = phi(h) phi(t);
    with He_{a+1}(z1) = z1 He_a - a He_{a-1}, z1 = h nu1 + t tau1, and
    t phi(t) = -phi'(t) integrated by parts (boundary terms
    B(a, c) = phi_2 He_a He_c at the edge's end minus its start),

        E(a+1, c) = h nu1 E(a, c) - tau1 dB(a, c) - a tau2^2 E(a-1, c) + c tau1 tau2 E(a, c-1),
        E(a, c+1) = h nu2 E(a, c) - tau2 dB(a, c) - c tau1^2 E(a, c-1) + a tau1 tau2 E(a-1, c)

    (tau1^2 + tau2^2 = 1), here divided by sqrt(a! c!) throughout. The first
    form for a + 1 >= 1, the second for a = 0. Each value carries a
    first-order running error bound: the propagated input errors plus 8 ulps
    of the terms summed (coefficients and operations).
    """
    cdef int e, c, S = P.S, V = P.V, v0, v1
    cdef dptr Ec
    cdef cdptr Ep
    cdef cdptr Epp
    cdef dptr eEc
    cdef cdptr eEp
    cdef cdptr eEpp
    cdef cdptr B0
    cdef cdptr B1
    cdef cdptr eB0
    cdef cdptr eB1
    cdef double n1, n2, t1, t2, h, hn, ahn, at1, t22, t12, dB, edB, x1, x2, co, t, val, s, er
    cdef double eps = EPS, eps8 = 8.0 * EPS
    # 1 / sqrt(a) and sqrt(a - 1) by c (a = d - c), so that the loops over c
    # run forward without branches (the same products in the same order)
    cdef double ia[NMAX + 2]
    cdef double sq[NMAX + 2]
    cdef double sc[NMAX + 2]  # sqrt(c)
    cdef double sm[NMAX + 2]  # the sums of |terms| (for the rounding)
    _poly_hermite(P, d - 1)
    _vertex_terms(P, d - 1)
    for c in range(d):
        ia[c] = ISQ[d - c]
        sq[c] = SQ[d - c - 1]
        sc[c] = SQ[c]
    for e in range(P.ne):
        n1, n2, t1, t2, h = P.nu1[e], P.nu2[e], P.ta1[e], P.ta2[e], P.hh[e]
        v0 = <int> P.iv0[e]
        v1 = v0 + 1 if v0 + 1 < V else 0
        B0 = P.Bv + v0 * S
        B1 = P.Bv + v1 * S
        eB0 = P.eBv + v0 * S
        eB1 = P.eBv + v1 * S
        Ec = P.E + (d % 3) * V * S + e * S
        eEc = P.eE + (d % 3) * V * S + e * S
        Ep = P.E + ((d - 1) % 3) * V * S + e * S
        eEp = P.eE + ((d - 1) % 3) * V * S + e * S
        Epp = P.E + ((d + 1) % 3) * V * S + e * S  # slot of d - 2 (unused when d = 1)
        eEpp = P.eE + ((d + 1) % 3) * V * S + e * S
        hn = h * n1
        ahn = fabs(hn)
        at1 = fabs(t1)
        t22 = t2 * t2
        t12 = t1 * t2
        # a = d - c >= 1, from (a - 1, c): the first form; its a - 2 term
        # where a >= 2 (c <= d - 2), its c - 1 term where c >= 1
        for c in range(d):
            dB = B1[c] - B0[c]
            edB = eB1[c] + eB0[c]
            x1 = hn * Ep[c]
            x2 = t1 * dB
            val = (x1 - x2) * ia[c]
            s = (fabs(x1) + fabs(x2)) * ia[c]
            er = (ahn * eEp[c] + at1 * (edB + eps * fabs(dB))) * ia[c]
            Ec[c] = val
            eEc[c] = er
            sm[c] = s
        for c in range(d - 1):
            co = t22 * sq[c] * ia[c]
            t = co * Epp[c]
            Ec[c] -= t
            sm[c] += fabs(t)
            eEc[c] += fabs(co) * eEpp[c]
        for c in range(1, d):
            co = t12 * sc[c] * ia[c]
            t = co * Epp[c - 1]
            Ec[c] += t
            sm[c] += fabs(t)
            eEc[c] += fabs(co) * eEpp[c - 1]
        for c in range(d):
            eEc[c] += eps8 * sm[c]
        # a = 0: the second form, from (0, d - 1)
        c = d
        dB = B1[d - 1] - B0[d - 1]
        edB = eB1[d - 1] + eB0[d - 1]
        x1 = h * n2 * Ep[d - 1]
        x2 = t2 * dB
        val = (x1 - x2) * ISQ[d]
        s = (fabs(x1) + fabs(x2)) * ISQ[d]
        er = (fabs(h * n2) * eEp[d - 1] + fabs(t2) * (edB + EPS * fabs(dB))) * ISQ[d]
        if d >= 2:
            co = t1 * t1 * SQ[d - 1] * ISQ[d]
            t = co * Epp[d - 2]
            val -= t
            s += fabs(t)
            er += fabs(co) * eEpp[d - 2]
        Ec[d] = val
        eEc[d] = er + 8.0 * EPS * s


cdef void _poly_moments(Poly* P, int n) noexcept nogil:
    """Hn(a, c), a + c = n >= 1, by the divergence theorem from the edge
    integrals of degree n - 1: Hn(a, c) = -sum_e nu1_e En_e(a-1, c) / sqrt(a)
    (a >= 1), Hn(0, n) = -sum_e nu2_e En_e(0, n-1) / sqrt(n)."""
    cdef int e, c, a, S = P.S, V = P.V
    cdef double* Ed = P.E + ((n - 1) % 3) * V * S
    cdef double* eEd = P.eE + ((n - 1) % 3) * V * S
    cdef double s, sa, er, t
    for c in range(n + 1):
        a = n - c
        s = 0.0
        sa = 0.0
        er = 0.0
        if a >= 1:
            for e in range(P.ne):
                t = P.nu1[e] * Ed[e * S + c]
                s += t
                sa += fabs(t)
                er += fabs(P.nu1[e]) * eEd[e * S + c]
            P.H[c] = -s * ISQ[a]
            P.eH[c] = (er + (P.ne + 3) * EPS * sa) * ISQ[a]
        else:
            for e in range(P.ne):
                t = P.nu2[e] * Ed[e * S + n - 1]
                s += t
                sa += fabs(t)
                er += fabs(P.nu2[e]) * eEd[e * S + n - 1]
            P.H[c] = -s * ISQ[n]
            P.eH[c] = (er + (P.ne + 3) * EPS * sa) * ISQ[n]


cdef void _mehler_frames(const double* K, double* MA, double* MB, double* r1, double* r2) noexcept nogil:
    """Moment frames of a pair: z~ = MA z, y~ = MB y with z~, y~ standard and
    E[z~ y~^T] = diag(r1, r2), r1 >= |r2|.

    y' = W y, W = L^-1 for I + K K^T = L L^T (det W > 0), K' = K^T W^T; the
    signed SVD K' = Rot(f) diag(r1, r2) Rot(g) in closed form (the 2x2
    decomposition into a rotation, a diagonal and a rotation: with
    E, F, G, H the half sums and differences of the entries, r1, r2 =
    Q +- R, Q = |(E, H)|, R = |(F, G)|, f, g = (atan2(H, E) +- atan2(G, F)) / 2),
    so MA = Rot(-f), MB = Rot(g) W.
    """
    cdef double s11 = 1.0 + K[0] * K[0] + K[1] * K[1]
    cdef double s12 = K[0] * K[2] + K[1] * K[3]
    cdef double s22 = 1.0 + K[2] * K[2] + K[3] * K[3]
    cdef double l11 = sqrt(s11), l21 = s12 / l11, l22 = sqrt(s22 - l21 * l21)
    cdef double w00 = 1.0 / l11, w10 = -l21 / (l11 * l22), w11 = 1.0 / l22
    # K' = K^T W^T: K'[i][j] = sum_k K[k][i] W[j][k]
    cdef double k00 = K[0] * w00
    cdef double k01 = K[0] * w10 + K[2] * w11
    cdef double k10 = K[1] * w00
    cdef double k11 = K[1] * w10 + K[3] * w11
    cdef double E_ = 0.5 * (k00 + k11), F_ = 0.5 * (k00 - k11), G_ = 0.5 * (k10 + k01), H_ = 0.5 * (k10 - k01)
    cdef double Q = hypot(E_, H_), R = hypot(F_, G_)
    cdef double a1 = atan2(G_, F_), a2 = atan2(H_, E_)
    cdef double g = 0.5 * (a2 - a1), f = 0.5 * (a2 + a1)
    cdef double cf = cos(f), sf = sin(f), cg = cos(g), sg = sin(g)
    r1[0] = Q + R
    r2[0] = Q - R
    MA[0] = cf
    MA[1] = sf
    MA[2] = -sf
    MA[3] = cf
    MB[0] = cg * w00 - sg * w10
    MB[1] = -sg * w11
    MB[2] = sg * w00 + cg * w10
    MB[3] = cg * w11


cdef int mehler_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                     double ps, double pse, double pt, double pte, int nmax, PairWork* w,
                     double* val, double* err) noexcept nogil:
    """One polygon pair by Mehler's series (module docstring), orders up to
    nmax (<= NMAX). Returns 1 when the series met MEHLER_FRAC tol within
    nmax orders (val, err set, err rigorous), 0 when it did not (val, err
    undefined), -1 when out of memory."""
    cdef double MA[4]
    cdef double MB[4]
    cdef double pw1[NMAX + 1]
    cdef double pw2[NMAX + 1]
    cdef double r1, r2, tailA, tailB, slA, slB, cbA, cbB, trunc, rnd = 0.0, ssum = 0.0, sabs = 0.0
    cdef double term, t, p, budget = MEHLER_FRAC * tol, puA, puB, kn, rb, frame
    cdef int n, c, a, szA, szB
    cdef Poly A
    cdef Poly B
    if nmax > NMAX:
        nmax = NMAX
    puA = pq_upper(ps, pse)
    puB = pq_upper(pt, pte)
    val[0] = ps * pt
    err[0] = pse * pt + pte * ps + pse * pte + 4.0 * EPS
    # r1 = |K| / sqrt(1 + |K|^2) (the singular values of K' = K^T W^T are
    # k_i / sqrt(1 + k_i^2)), padded for its rounding
    kn = spectral_norm(K)
    rb = kn / sqrt(1.0 + kn * kn) * (1.0 + 16.0 * EPS)
    trunc = rb * sqrt(puA * puB)
    if trunc <= budget:  # order 0: p_s p_t
        err[0] += trunc
        return 1
    if rb >= 1.0 or rb ** (nmax + 1) * sqrt(puA * puB) > budget:
        return 0
    _mehler_frames(K, MA, MB, &r1, &r2)
    rb = (r1 if r1 > rb else rb) * (1.0 + 16.0 * EPS)
    szA = _poly_size(VA, nmax)
    szB = _poly_size(VB, nmax)
    if grow_mom(w, szA + szB):
        return -1
    _poly_setup(&A, w.mom, zs, VA, MA[0], MA[1], MA[2], MA[3], nmax)
    _poly_setup(&B, w.mom + szA, wt, VB, MB[0], MB[1], MB[2], MB[3], nmax)
    # rounding of the frames: each vertex moved by at most 8 ulps of the
    # largest coordinate changes P by at most that times the boundary's
    # density integral (sum of En(0, 0)); a relative error of 16 ulps in the
    # cross-covariance by at most its size times |dP / dK'|, which the
    # divergence theorem bounds by 2 sum_e En_A(0, 0) times the number of
    # edges of B times the largest conditional density 1 / sqrt(2 pi (1 - r1^2))
    frame = (8.0 * EPS * (A.vmax * A.sE00 + B.vmax * B.sE00)
             + 32.0 * EPS * rb * A.sE00 * B.ne / sqrt(TWO_PI * (1.0 - rb * rb)))
    pw1[0] = 1.0
    pw2[0] = 1.0
    cbA = cbB = slA = slB = 0.0
    for n in range(1, nmax + 1):
        pw1[n] = pw1[n - 1] * r1
        pw2[n] = pw2[n - 1] * r2
        if n >= 2:
            _poly_degree(&A, n - 1)
            _poly_degree(&B, n - 1)
        _poly_moments(&A, n)
        _poly_moments(&B, n)
        term = 0.0
        t = 0.0
        for c in range(n + 1):
            a = n - c
            p = pw1[a] * pw2[c]
            term += p * A.H[c] * B.H[c]
            t += fabs(p * A.H[c] * B.H[c])
            rnd += fabs(p) * (fabs(A.H[c]) * B.eH[c] + fabs(B.H[c]) * A.eH[c] + A.eH[c] * B.eH[c])
            cbA += A.H[c] * A.H[c]
            cbB += B.H[c] * B.H[c]
            slA += A.eH[c] * (2.0 * fabs(A.H[c]) + A.eH[c])
            slB += B.eH[c] * (2.0 * fabs(B.H[c]) + B.eH[c])
        rnd += (2 * n + 4) * EPS * t  # the powers and the products
        ssum += term
        sabs += t
        # Parseval: the tails of sum_n beta_n = p (1 - p), less the rounding of beta
        tailA = puA - cbA * (1.0 - 4.0 * EPS) + slA
        tailB = puB - cbB * (1.0 - 4.0 * EPS) + slB
        tailA = tailA if tailA > 0.0 else 0.0
        tailB = tailB if tailB > 0.0 else 0.0
        trunc = rb ** (n + 1) * sqrt(tailA * tailB)
        if trunc + 2.0 * rnd <= budget:
            val[0] += ssum
            err[0] += trunc + 2.0 * rnd + (n + 2) * EPS * sabs + frame
            return 1
    return 0


cdef double series_need(const double* K, double tol, double ps, double pse, double pt, double pte,
                        double r1_max) noexcept nogil:
    """The order Mehler's a-priori truncation bound r1^(N+1) sqrt(pu_A pu_B)
    asks for (0 when order 0 meets MEHLER_FRAC tol); +inf where r1 exceeds
    r1_max (also the bound of the series on shared tables, ``_kibble2d``)."""
    cdef double kn = spectral_norm(K)
    cdef double r1 = kn / sqrt(1.0 + kn * kn), pu, budget = MEHLER_FRAC * tol
    if not r1 <= r1_max:
        return 1.0 / EPS
    pu = sqrt(pq_upper(ps, pse) * pq_upper(pt, pte))
    if r1 * pu > budget:
        return ceil(log2(budget / pu) / log2(r1))
    return 0.0


cdef double mehler_need(const double* K, double tol, double ps, double pse, double pt, double pte) noexcept nogil:
    """:c:func:`series_need` up to MEHLER_R1 (Plackett's identity is cheaper beyond)."""
    return series_need(K, tol, ps, pse, pt, pte, MEHLER_R1)


def polygon_moments(P, int nmax):
    """Normalized Hermite moments Hn(a, c) = int_P phi_2 He_a(x1) He_c(x2) dx
    / sqrt(a! c!) of a ccw polygon P (V, 2), for 1 <= a + c <= nmax, and
    their running error bounds: two arrays (nmax + 1, nmax + 1) indexed
    [a, c] (zero for a + c > nmax and at (0, 0), which is the mass)."""
    import numpy as np

    P = np.ascontiguousarray(P, dtype=np.float64)
    cdef int V = P.shape[0], n, c
    if nmax > NMAX or nmax < 1:
        raise ValueError(f"nmax: expected 1..{NMAX}")
    cdef const double[:, ::1] PP = P
    buf = np.empty(_poly_size(V, nmax))
    cdef double[::1] bb = buf
    M = np.zeros((nmax + 1, nmax + 1))
    eM = np.zeros((nmax + 1, nmax + 1))
    cdef double[:, ::1] MM = M
    cdef double[:, ::1] eMM = eM
    cdef Poly Q
    with nogil:
        _poly_setup(&Q, &bb[0], &PP[0, 0], V, 1.0, 0.0, 0.0, 1.0, nmax)
        for n in range(1, nmax + 1):
            if n >= 2:
                _poly_degree(&Q, n - 1)
            _poly_moments(&Q, n)
            for c in range(n + 1):
                MM[n - c, c] = Q.H[c]
                eMM[n - c, c] = Q.eH[c]
    return M, eM


def mehler_frames(K):
    """(MA, MB, r1, r2) of :c:func:`_mehler_frames` for one K (2, 2)."""
    import numpy as np

    K = np.ascontiguousarray(K, dtype=np.float64)
    cdef const double[:, ::1] KK = K
    cdef double MA[4]
    cdef double MB[4]
    cdef double r1, r2
    _mehler_frames(&KK[0, 0], MA, MB, &r1, &r2)
    return (np.array([[MA[0], MA[1]], [MA[2], MA[3]]]), np.array([[MB[0], MB[1]], [MB[2], MB[3]]]), r1, r2)
