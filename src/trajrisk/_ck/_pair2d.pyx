# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Compiled 2D pair kernel: P(z in A, K z + u in B) for z, u ~ N(0, I_2).

Two methods per polygon pair, both with the error semantics of
the numpy reference tests/oracles/plackett_numpy.py (|value - truth| <= err):

* **Mehler** (weak correlation, certified). Whiten both points: z and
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
* **Plackett** (everything else): the algorithm of the numpy reference tests/oracles/plackett_numpy.py
  per polygon pair in C (same screening, graded mesh, (3, 7) / (7, 15)
  Gauss-Kronrod rules, global acceptance, Frechet node skipping), with the
  rectangle probabilities of ``_bvn2d`` (Genz's Gauss-Legendre form for
  |rho| < 0.925, Owen's formula on Patefield and Tandy's T above; the tail
  masses of the four limits shared with the Frechet bounds; a limit beyond
  9 counts as infinite, within Q(9) = 1.1e-19 each, inside RECT_ERR). Its
  error is rigorous parts plus the a-posteriori |Kronrod - Gauss| estimate.

The Python entry points are in :mod:`trajrisk._ck`; the C-level ones are
declared in ``_pair2d.pxd``.
"""

from libc.math cimport asin, atan2, ceil, cos, erfc, exp, fabs, hypot, log2, sin, sqrt
from libc.stdlib cimport free, malloc, realloc

from trajrisk._ck._bvn2d cimport bvn_rect as _bvn_rect, bvn_upper as _bvn_upper, phi_diff, rect_q
cdef extern from "float.h":
    double DBL_EPSILON

cdef double EPS = DBL_EPSILON
cdef double TWO_PI = 6.283185307179586
cdef double INV_SQRT2 = 0.7071067811865476
cdef double INV_SQRT_TWO_PI = 0.3989422804014327
cdef double BIG = 9.0  # as in _bvn2d.rect_q: Q(9) = 1.1e-19, a limit beyond counts as infinite

# ------------------------------------------------------------------ tuning
# Plackett (the values of tests/oracles/plackett_numpy.py)
cdef int LEVELS = 12
cdef double GRADE = 4.0
cdef double K15_FROM = 1.5
cdef double SCREEN_FRAC = 0.25
cdef double TARGET_FRAC = 0.4
cdef double SKIP_FRAC = 0.25
cdef double RECT_ERR = 2e-15  # absolute error of one bvn_rect (tests/test_ck_pair2d.py measures < 1e-15)
# Mehler
DEF NMAX = 64                 # largest order the buffers hold
cdef double MEHLER_FRAC = 0.5  # share of tol for truncation and rounding
cdef double MEHLER_R1 = 0.6    # largest r1 sent to Mehler by pair_mass_2d, and the largest
cdef int MEHLER_N = 24         # order it may need (a priori): about where Plackett gets cheaper

# sqrt(k), 1 / sqrt(k)
cdef double SQ[NMAX + 2]
cdef double ISQ[NMAX + 2]
for _k in range(NMAX + 2):
    SQ[_k] = sqrt(<double>_k)
    ISQ[_k] = 1.0 / SQ[_k] if _k else 0.0

# Gauss-Kronrod rules on [-1, 1]: (7, 15) (QUADPACK qk15) and (3, 7) (Kronrod 1965),
# the same tables as tests/oracles/plackett_numpy.py (RULES)
cdef double RX[2][15]
cdef double RWK[2][15]
cdef double RWG[2][15]
cdef int RN[2]
RN[0] = 7
RN[1] = 15


_xgk = (0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
        0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
        0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
        0.207784955007898467600689403773245, 0.0)
_wgk = (0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
        0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
        0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
        0.204432940075298892414161999234649, 0.209482141084727828012999174891714)
_wg7 = (0.0, 0.129484966168869693270611432679082, 0.0, 0.279705391489276667901467771423780,
        0.0, 0.381830050505118944950369775488975, 0.0, 0.417959183673469387755102040816327)
_xk7 = (0.9604912687080202, 0.7745966692414834, 0.4342437493468026, 0.0)
_wk7 = (0.1046562260264673, 0.2684880898683334, 0.4013974147759622, 0.4509165386584741)
_w3 = (0.0, 5.0 / 9.0, 0.0, 8.0 / 9.0)
for _r, (_x, _wk, _wg) in enumerate(((_xk7, _wk7, _w3), (_xgk, _wgk, _wg7))):
    _m = len(_x) - 1
    for _k in range(2 * _m + 1):  # nodes -x_0 .. -x_{m-1}, 0, x_{m-1} .. x_0
        _i = _k if _k <= _m else 2 * _m - _k
        RX[_r][_k] = -_x[_i] if _k < _m else _x[_i]
        RWK[_r][_k] = _wk[_i]
        RWG[_r][_k] = _wg[_i]


def _rules():
    """The Gauss-Kronrod tables as held (for the tests): ((X, WK, WG), ...)."""
    return tuple((tuple(RX[r][q] for q in range(RN[r])), tuple(RWK[r][q] for q in range(RN[r])),
                  tuple(RWG[r][q] for q in range(RN[r]))) for r in range(2))


# ------------------------------------------------------------ normal CDFs
cdef double bvn_upper(double h, double k, double r) noexcept nogil:
    """P(X > h, Y > k), standard bivariate normal of correlation r (``_bvn2d``)."""
    return _bvn_upper(h, k, r)


cdef double bvn_rect(double a1, double b1, double a2, double b2, double r) noexcept nogil:
    """P(a1 < W1 < b1, a2 < W2 < b2), standard bivariate normal of correlation r (``_bvn2d``)."""
    return _bvn_rect(a1, b1, a2, b2, r)


cdef inline double _qa(double x) noexcept nogil:
    """Q(|x|) = P(X > |x|), 0 beyond BIG (where :c:func:`rect_q` counts the limit as infinite)."""
    x = fabs(x)
    return 0.5 * erfc(x * INV_SQRT2) if x < BIG else 0.0


# ------------------------------------------------------------- workspace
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


cdef int _grow_edges(PairWork* w, int n) noexcept nogil:
    cdef double* p
    if n > w.cap_edges:
        p = <double*> realloc(w.edges, n * sizeof(double))
        if p == NULL:
            return -1
        w.edges, w.cap_edges = p, n
    return 0


cdef int _grow_idx(PairWork* w, int n) noexcept nogil:
    cdef int* q
    if n > w.cap_idx:
        q = <int*> realloc(w.idx, n * sizeof(int))
        if q == NULL:
            return -1
        w.idx, w.cap_idx = q, n
    return 0


cdef int _grow_iv(PairWork* w, int n) noexcept nogil:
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


cdef int _grow_mom(PairWork* w, int n) noexcept nogil:
    cdef double* p
    if n > w.cap_mom:
        p = <double*> realloc(w.mom, n * sizeof(double))
        if p == NULL:
            return -1
        w.mom, w.cap_mom = p, n
    return 0


# --------------------------------------------------------------- helpers
cdef void _sort_by(const double* key, int* idx, int n) noexcept nogil:
    """idx[0..n) reordered so that key[idx] increases (insertion sort, stable)."""
    cdef int i, j, t
    for i in range(1, n):
        t = idx[i]
        j = i - 1
        while j >= 0 and key[idx[j]] > key[t]:
            idx[j + 1] = idx[j]
            j -= 1
        idx[j + 1] = t


cdef inline double _pq_upper(double p, double e) noexcept nogil:
    """Upper bound of q (1 - q) over q in [p - e, p + e] intersected with [0, 1]."""
    cdef double lo = p - e, hi = p + e
    lo = lo if lo > 0.0 else 0.0
    hi = hi if hi < 1.0 else 1.0
    if lo <= 0.5 <= hi:
        return 0.25
    if hi < 0.5:
        return hi * (1.0 - hi) * (1.0 + 4.0 * EPS)
    return lo * (1.0 - lo) * (1.0 + 4.0 * EPS)


cdef inline double _spectral_norm(const double* K) noexcept nogil:
    cdef double fro = K[0] * K[0] + K[1] * K[1] + K[2] * K[2] + K[3] * K[3]
    cdef double det = K[0] * K[3] - K[1] * K[2]
    cdef double disc = fro * fro - 4.0 * det * det
    return sqrt(0.5 * (fro + sqrt(disc if disc > 0.0 else 0.0)))


cdef inline double _min_quadratic(double al, double be, double r) noexcept nogil:
    """min over rho in [0, |r|] of (al^2 - 2 rho s al be + be^2) / (1 - rho^2),
    s = sign(r) (tests/oracles/plackett_numpy.py)."""
    cdef double b = be if r >= 0.0 else -be
    cdef double aa = fabs(al), ab = fabs(b), big, rho = 0.0
    if r == 0.0:
        b = 0.0 * be  # np.sign(0) = 0
        ab = 0.0
    if al * b > 0.0:
        big = aa if aa > ab else ab
        rho = (aa if aa < ab else ab) / big
        rho = rho if rho < fabs(r) else fabs(r)
        return (al * al - 2.0 * rho * fabs(al * b) + b * b) / (1.0 - rho * rho)
    return al * al + b * b


cdef int _frames(const double* P, int V, double* F) noexcept nogil:
    """Edge frames of a ccw polygon P (V, 2): F (8, V) rows outward normal
    (2), tangent (2), offset a.v, tangential range lo, hi, and 1.0 where the
    edge has positive length. Returns the number of such edges."""
    cdef int i, j, n = 0
    cdef double ex, ey, L, tx, ty
    for i in range(V):
        j = i + 1 if i + 1 < V else 0
        ex = P[2 * j] - P[2 * i]
        ey = P[2 * j + 1] - P[2 * i + 1]
        L = hypot(ex, ey)
        if L > 0.0:
            tx, ty = ex / L, ey / L
            n += 1
            F[7 * V + i] = 1.0
        else:
            tx, ty = ex, ey
            F[7 * V + i] = 0.0
        F[i] = ty
        F[V + i] = -tx
        F[2 * V + i] = tx
        F[3 * V + i] = ty
        F[4 * V + i] = ty * P[2 * i] - tx * P[2 * i + 1]
        F[5 * V + i] = tx * P[2 * i] + ty * P[2 * i + 1]
        F[6 * V + i] = F[5 * V + i] + L
    return n


# ---------------------------------------------------------------- Plackett
DEF NE = 14  # constants per live edge pair


cdef void _interval_rule(const double* Er, double lo, double hi, double target, int stage,
                         double* vK_out, double* est_out, double* floor_out) noexcept nogil:
    """Kronrod value and error estimate of int_lo^hi c f_y R d lam over one
    interval in theta = asin(rho) (tests/oracles/plackett_numpy.py is the numpy
    reference): nodes with provably small contributions take the midpoint of
    their bounds (R in [0, 1], or the Frechet bounds of R from the two
    interval masses), with half its width as error, while those errors add
    up to at most SKIP_FRAC of the target."""
    cdef int n = RN[stage], q, i, m
    cdef double half = 0.5 * (hi - lo), mid = 0.5 * (hi + lo)
    cdef double cE = Er[0], v2 = Er[1], A_ = Er[2], B_ = Er[3]
    cdef double cww = Er[4], cw1y2 = Er[5], cw2y1 = Er[6], s22 = Er[7], vw2 = Er[8]
    cdef double l1 = Er[9], u1 = Er[10], l2 = Er[11], u2 = Er[12], re = Er[13]
    cdef double sgn = 1.0 if cE > 0.0 else -1.0
    cdef double th, lam, cl, det, Qf, thr = SKIP_FRAC / n * target
    cdef double s12, s21, i11, i12, i22, t1, t2, m1, m2, P11, P12, P21, P22, c11, c12, c22, sd1, sd2
    cdef double nA1, nB1, nA2, nB2, P1, P2, rho, used, Rv
    cdef double g[15]
    cdef double gw[15]
    cdef double wk[15]
    cdef double R[15]
    cdef double Rerr[15]
    cdef double Bk[15]
    cdef double lim[15][9]  # A1, B1, A2, B2, rho and Q(|.|) of the four limits, of candidate nodes
    cdef double mp[15]      # Frechet midpoint
    cdef int cand[15]
    cdef int order[15]
    cdef double vK = 0.0, vG = 0.0, est = 0.0, sgw = 0.0, floor = 0.0
    for q in range(n):
        th = mid + half * RX[stage][q]
        lam = sin(th) / re
        cl = lam * cE
        det = cos(th)
        det = v2 * det * det  # v2 - cl^2 without the cancellation near rho = 1
        Qf = (v2 * A_ * A_ - 2.0 * cl * A_ * B_ + B_ * B_) / det
        g[q] = sgn * exp(-0.5 * Qf) / TWO_PI
        wk[q] = half * RWK[stage][q]
        gw[q] = fabs(g[q]) * wk[q]
        sgw += gw[q]
        R[q] = 0.5
        Rerr[q] = 0.5 * gw[q]
        Bk[q] = gw[q]
        cand[q] = gw[q] > thr
        if cand[q]:
            # conditional law of the tangential coordinates w given y = (alpha, beta)
            s12 = lam * cw1y2
            s21 = lam * cw2y1
            i11 = v2 / det
            i12 = -cl / det
            i22 = 1.0 / det
            t1 = i11 * A_ + i12 * B_
            t2 = i12 * A_ + i22 * B_
            m1 = s12 * t2
            m2 = s21 * t1 + s22 * t2
            P11 = s12 * i12
            P12 = s12 * i22
            P21 = s21 * i11 + s22 * i12
            P22 = s21 * i12 + s22 * i22
            c11 = 1.0 - P12 * s12
            c11 = c11 if c11 > 1e-300 else 1e-300
            c12 = lam * cww - (P11 * s21 + P12 * s22)
            c22 = vw2 - (P21 * s21 + P22 * s22)
            c22 = c22 if c22 > 1e-300 else 1e-300
            sd1 = sqrt(c11)
            sd2 = sqrt(c22)
            lim[q][0] = fmin40((l1 - m1) / sd1)
            lim[q][1] = fmin40((u1 - m1) / sd1)
            lim[q][2] = fmin40((l2 - m2) / sd2)
            lim[q][3] = fmin40((u2 - m2) / sd2)
            rho = c12 / (sd1 * sd2)
            lim[q][4] = 1.0 if rho > 1.0 else (-1.0 if rho < -1.0 else rho)
            # Frechet bounds of R from the two interval masses
            for i in range(4):
                lim[q][5 + i] = _qa(lim[q][i])
            P1 = phi_diff(lim[q][0], lim[q][1], lim[q][5], lim[q][6])
            P2 = phi_diff(lim[q][2], lim[q][3], lim[q][7], lim[q][8])
            Rv = (P1 if P1 < P2 else P2) + 4e-16
            nA1 = P1 + P2 - 1.0 - 4e-16
            nA1 = nA1 if nA1 > 0.0 else 0.0
            mp[q] = 0.5 * (Rv + nA1)
            Bk[q] = gw[q] * (Rv - nA1)
    # greedy: skip the smallest 0.5 Bk (in increasing order) while they add up to
    # at most SKIP_FRAC of the target; the other candidates get the rectangle
    for q in range(n):
        order[q] = q
    _sort_by(Bk, order, n)
    used = 0.0
    m = 0
    for i in range(n):
        q = order[i]
        used += 0.5 * Bk[q]
        if used > SKIP_FRAC * target:
            break
        if cand[q]:
            R[q] = mp[q]
            Rerr[q] = 0.5 * Bk[q]
        m = i + 1
    for i in range(m, n):
        q = order[i]
        if cand[q]:
            Rv = rect_q(lim[q][0], lim[q][1], lim[q][2], lim[q][3], lim[q][4], lim[q][5], lim[q][6], lim[q][7], lim[q][8])
            R[q] = 0.0 if Rv < 0.0 else (1.0 if Rv > 1.0 else Rv)
            Rerr[q] = gw[q] * RECT_ERR
            floor += gw[q] * RECT_ERR
    for q in range(n):
        vK += g[q] * R[q] * wk[q]
        vG += g[q] * R[q] * half * RWG[stage][q]
        est += Rerr[q]
    vK_out[0] = vK
    est_out[0] = fabs(vK - vG) + est + 16.0 * EPS * sgw
    # the rectangles' absolute errors and the rounding scale with the interval's
    # weight, so halving the interval leaves their sum where it is
    floor_out[0] = floor + 16.0 * EPS * sgw


cdef inline double fmin40(double x) noexcept nogil:
    return 40.0 if x > 40.0 else (-40.0 if x < -40.0 else x)


cdef int plackett_pair(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                       double ps, double pse, double pt, double pte, PairWork* w,
                       double* val, double* err) noexcept nogil:
    """One polygon pair by Plackett's identity (tests/oracles/plackett_numpy.py for one
    pair). Returns 1 when the error is rigorous (no edge pair needed the
    quadrature), 0 when it includes the a-posteriori estimate, -1 when out
    of memory."""
    cdef int i, j, e, nE = 0, k, D, nI, nN, level, stage0
    cdef double* FA
    cdef double* FB
    cdef double* KA
    cdef double* KB
    cdef double* E
    cdef double* bound
    cdef double ax, ay, tx, ty, bx, by, sx, sy, c, v2, sv2, Qmin, re, cum, budget, spent, tot
    cdef double llo, lhi
    cdef double* Er
    cdef Interval* cur
    cdef Interval* nxt
    cdef int NP = VA * VB
    if _grow_edges(w, 8 * VA + 8 * VB + 4 * VA + 4 * VB + NP * (NE + 1)) or _grow_idx(w, NP):
        return -1
    FA = w.edges
    FB = FA + 8 * VA
    KA = FB + 8 * VB  # K a (2, VA), K tau (2, VA)
    KB = KA + 4 * VA  # K^T b (2, VB), K^T sigma (2, VB)
    E = KB + 4 * VB
    bound = E + NP * NE
    _frames(zs, VA, FA)
    _frames(wt, VB, FB)
    for i in range(VA):
        ax, ay, tx, ty = FA[i], FA[VA + i], FA[2 * VA + i], FA[3 * VA + i]
        KA[i] = K[0] * ax + K[1] * ay
        KA[VA + i] = K[2] * ax + K[3] * ay
        KA[2 * VA + i] = K[0] * tx + K[1] * ty
        KA[3 * VA + i] = K[2] * tx + K[3] * ty
    for j in range(VB):
        bx, by, sx, sy = FB[j], FB[VB + j], FB[2 * VB + j], FB[3 * VB + j]
        KB[j] = K[0] * bx + K[2] * by
        KB[VB + j] = K[1] * bx + K[3] * by
        KB[2 * VB + j] = K[0] * sx + K[2] * sy
        KB[3 * VB + j] = K[1] * sx + K[3] * sy
    # a-priori bound per edge pair (tests/oracles/plackett_numpy.py)
    for i in range(VA):
        if FA[7 * VA + i] == 0.0:
            continue
        for j in range(VB):
            if FB[7 * VB + j] == 0.0:
                continue
            c = KA[i] * FB[j] + KA[VA + i] * FB[VB + j]
            if c == 0.0:
                continue
            v2 = 1.0 + KB[j] * KB[j] + KB[VB + j] * KB[VB + j]
            sv2 = sqrt(v2)
            Qmin = _min_quadratic(FA[4 * VA + i], FB[4 * VB + j] / sv2, c / sv2)
            re = fabs(c) / sv2
            Er = E + nE * NE
            Er[0] = c
            Er[1] = v2
            Er[2] = FA[4 * VA + i]
            Er[3] = FB[4 * VB + j]
            Er[4] = KA[2 * VA + i] * FB[2 * VB + j] + KA[3 * VA + i] * FB[3 * VB + j]  # tau^T C sigma
            Er[5] = KA[2 * VA + i] * FB[j] + KA[3 * VA + i] * FB[VB + j]  # tau^T C b
            Er[6] = KA[i] * FB[2 * VB + j] + KA[VA + i] * FB[3 * VB + j]  # a^T C sigma
            Er[7] = KB[j] * KB[2 * VB + j] + KB[VB + j] * KB[3 * VB + j]  # b^T Cov(y) sigma
            Er[8] = 1.0 + KB[2 * VB + j] * KB[2 * VB + j] + KB[3 * VB + j] * KB[3 * VB + j]  # var(sigma.y)
            Er[9] = FA[5 * VA + i]
            Er[10] = FA[6 * VA + i]
            Er[11] = FB[5 * VB + j]
            Er[12] = FB[6 * VB + j]
            Er[13] = re if re < 1.0 else 1.0
            bound[nE] = asin(Er[13]) * exp(-0.5 * Qmin) / TWO_PI
            w.idx[nE] = nE
            nE += 1
    val[0] = ps * pt
    err[0] = pse * pt + pte * ps + pse * pte + 4.0 * EPS
    # greedy screening of the edge pairs: the smallest bounds while they add up to SCREEN_FRAC tol
    _sort_by(bound, w.idx, nE)
    cum = 0.0
    k = 0
    while k < nE and cum + bound[w.idx[k]] <= SCREEN_FRAC * tol:
        cum += bound[w.idx[k]]
        k += 1
    err[0] += cum
    if k == nE:
        return 1
    # the quadrature's share of tol, with what the screening left of its own
    budget = TARGET_FRAC * tol + (SCREEN_FRAC * tol - cum)
    # live edge pairs: idx[k..nE); graded mesh in lam, mapped to theta
    stage0 = 1 if _spectral_norm(K) > K15_FROM else 0
    nI = 0
    for i in range(k, nE):
        re = E[w.idx[i] * NE + 13]
        D = <int> fmin40(ceil(log2(1.0 / (1.0 - re)) / GRADE)) if re < 1.0 else 40
        D = 1 if D < 1 else D
        nI += D
    if _grow_iv(w, nI):
        return -1
    nI = 0
    for i in range(k, nE):
        e = w.idx[i]
        re = E[e * NE + 13]
        D = <int> fmin40(ceil(log2(1.0 / (1.0 - re)) / GRADE)) if re < 1.0 else 40
        D = 1 if D < 1 else D
        for j in range(D):
            llo = 0.0 if j == 0 else 1.0 - 2.0 ** (-GRADE * j)
            lhi = 1.0 if j == D - 1 else 1.0 - 2.0 ** (-GRADE * (j + 1))
            w.iv[nI].e = e
            w.iv[nI].stage = stage0
            w.iv[nI].lo = asin(llo * re)
            w.iv[nI].hi = asin(lhi * re)
            w.iv[nI].target = budget / ((nE - k) * D)
            nI += 1
    spent = 0.0
    for level in range(LEVELS + 2):
        cur = w.iv
        tot = 0.0
        for i in range(nI):
            _interval_rule(E + cur[i].e * NE, cur[i].lo, cur[i].hi, cur[i].target, cur[i].stage,
                           &cur[i].vK, &cur[i].est, &cur[i].floor)
            tot += cur[i].est
        # accept every interval when the estimates fit in what is left of the
        # budget together (global acceptance, as in QUADPACK's qag), else those
        # meeting their own target; the others get the (7, 15) rule, then halves
        if spent + tot <= budget or level == LEVELS + 1:
            for i in range(nI):
                val[0] += cur[i].vK
                spent += cur[i].est
            break
        # an interval is also done when only its floor misses the target, or when
        # what is left above the floor is no larger than the floor itself (a tol
        # below what doubles deliver): refining could not lower either much
        nN = 0
        for i in range(nI):
            if cur[i].est <= cur[i].target or cur[i].est <= fmax2(cur[i].floor + 0.5 * cur[i].target, 2.0 * cur[i].floor):
                val[0] += cur[i].vK
                spent += cur[i].est
            else:
                nN += 1 if cur[i].stage == 0 else 2
        if nN == 0:
            break
        if _grow_iv(w, nN):
            return -1
        cur = w.iv
        nxt = w.iv_next
        nN = 0
        for i in range(nI):
            if cur[i].est <= cur[i].target or cur[i].est <= fmax2(cur[i].floor + 0.5 * cur[i].target, 2.0 * cur[i].floor):
                continue
            nxt[nN] = cur[i]
            if cur[i].stage == 0:
                nxt[nN].stage = 1
                nN += 1
            else:
                nxt[nN].hi = 0.5 * (cur[i].lo + cur[i].hi)
                nxt[nN].target = 0.5 * cur[i].target
                nxt[nN + 1] = nxt[nN]
                nxt[nN + 1].lo = nxt[nN].hi
                nxt[nN + 1].hi = cur[i].hi
                nN += 2
        w.iv, w.iv_next = nxt, cur
        nI = nN
    err[0] += spent
    return 0


# ------------------------------------------------------------------ Mehler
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


cdef inline double fmax2(double a, double b) noexcept nogil:
    return a if a > b else b


cdef inline int _poly_size(int V, int nmax) noexcept nogil:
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
    cdef double hx, hy, b
    for v in range(P.V):
        for c in range(d + 1):
            hx = P.hx[v * S + d - c]
            hy = P.hy[v * S + c]
            b = P.ph[v] * hx * hy
            P.Bv[v * S + c] = b
            P.eBv[v * S + c] = (P.ph[v] * (P.ehx[v * S + d - c] * fabs(hy) + fabs(hx) * P.ehy[v * S + c])
                                + fabs(b) * (P.eph[v] + 3.0 * EPS))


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
    cdef int e, c, a, ap, cp, S = P.S, V = P.V, v0, v1
    cdef double* Ec
    cdef double* Ep
    cdef double* Epp
    cdef double* eEc
    cdef double* eEp
    cdef double* eEpp
    cdef double n1, n2, t1, t2, h, dB, edB, x1, x2, co, t, val, s, er
    _poly_hermite(P, d - 1)
    _vertex_terms(P, d - 1)
    for e in range(P.ne):
        n1, n2, t1, t2, h = P.nu1[e], P.nu2[e], P.ta1[e], P.ta2[e], P.hh[e]
        v0 = <int> P.iv0[e]
        v1 = v0 + 1 if v0 + 1 < V else 0
        Ec = P.E + (d % 3) * V * S + e * S
        eEc = P.eE + (d % 3) * V * S + e * S
        Ep = P.E + ((d - 1) % 3) * V * S + e * S
        eEp = P.eE + ((d - 1) % 3) * V * S + e * S
        Epp = P.E + ((d + 1) % 3) * V * S + e * S  # slot of d - 2 (unused when d = 1)
        eEpp = P.eE + ((d + 1) % 3) * V * S + e * S
        for c in range(d + 1):
            a = d - c
            if a >= 1:
                ap = a - 1  # from (ap, c)
                dB = P.Bv[v1 * S + c] - P.Bv[v0 * S + c]
                edB = P.eBv[v1 * S + c] + P.eBv[v0 * S + c]
                x1 = h * n1 * Ep[c]
                x2 = t1 * dB
                val = (x1 - x2) * ISQ[a]
                s = (fabs(x1) + fabs(x2)) * ISQ[a]
                er = (fabs(h * n1) * eEp[c] + fabs(t1) * (edB + EPS * fabs(dB))) * ISQ[a]
                if ap >= 1:
                    co = t2 * t2 * SQ[ap] * ISQ[a]
                    t = co * Epp[c]
                    val -= t
                    s += fabs(t)
                    er += fabs(co) * eEpp[c]
                if c >= 1:
                    co = t1 * t2 * SQ[c] * ISQ[a]
                    t = co * Epp[c - 1]
                    val += t
                    s += fabs(t)
                    er += fabs(co) * eEpp[c - 1]
            else:
                cp = c - 1  # from (0, cp)
                dB = P.Bv[v1 * S + cp] - P.Bv[v0 * S + cp]
                edB = P.eBv[v1 * S + cp] + P.eBv[v0 * S + cp]
                x1 = h * n2 * Ep[cp]
                x2 = t2 * dB
                val = (x1 - x2) * ISQ[c]
                s = (fabs(x1) + fabs(x2)) * ISQ[c]
                er = (fabs(h * n2) * eEp[cp] + fabs(t2) * (edB + EPS * fabs(dB))) * ISQ[c]
                if cp >= 1:
                    co = t1 * t1 * SQ[cp] * ISQ[c]
                    t = co * Epp[cp - 1]
                    val -= t
                    s += fabs(t)
                    er += fabs(co) * eEpp[cp - 1]
            Ec[c] = val
            eEc[c] = er + 8.0 * EPS * s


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
    puA = _pq_upper(ps, pse)
    puB = _pq_upper(pt, pte)
    val[0] = ps * pt
    err[0] = pse * pt + pte * ps + pse * pte + 4.0 * EPS
    # r1 = |K| / sqrt(1 + |K|^2) (the singular values of K' = K^T W^T are
    # k_i / sqrt(1 + k_i^2)), padded for its rounding
    kn = _spectral_norm(K)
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
    if _grow_mom(w, szA + szB):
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


# ------------------------------------------------------ half-plane screen
cdef double HP_BVN_ERR = 2e-16  # bvn_upper's absolute error (about 1e-16, tests/test_ck_pair2d.py)
cdef double HP_RHO = 0.999  # beyond, the check is not tried (the correlation's rounding would matter)
cdef int HP_FROM = 6        # Mehler pairs asking for fewer orders cost less than the check


cdef inline bint _unit_edge(const double* P, int V, int i, double* m1, double* m2, double* off) noexcept nogil:
    """Edge i of a ccw polygon P (V, 2): unit outward normal m and offset
    off = m.v_i (P in {m.x <= off}); False for an edge of zero length."""
    cdef int j = i + 1 if i + 1 < V else 0
    cdef double ex = P[2 * j] - P[2 * i], ey = P[2 * j + 1] - P[2 * i + 1]
    cdef double L = hypot(ex, ey)
    if not L > 0.0:
        return False
    m1[0], m2[0] = ey / L, -ex / L
    off[0] = m1[0] * P[2 * i] + m2[0] * P[2 * i + 1]
    return True


cdef void _best_halfplane(const double* P, int V, double* n1, double* n2, double* d) noexcept nogil:
    """The edge line of a ccw convex polygon P (V, 2) whose half-plane
    {x : n.x <= d} (n the unit outward normal) contains P and has the
    smallest offset d; d padded by 8 ulps of the largest coordinate for its
    rounding, 1e308 when no edge has positive length."""
    cdef int i
    cdef double m1, m2, c, vmax = 0.0
    d[0] = 1e308
    n1[0] = n2[0] = 0.0
    for i in range(V):
        vmax = fmax2(vmax, fmax2(fabs(P[2 * i]), fabs(P[2 * i + 1])))
        if _unit_edge(P, V, i, &m1, &m2, &c) and c < d[0]:
            d[0], n1[0], n2[0] = c, m1, m2
    d[0] += 8.0 * EPS * (vmax + 1.0)


cdef double _halfplane_bvn(const double* zs, int VA, const double* wt, int VB, const double* K,
                           double* berr) noexcept nogil:
    """P(n.z <= d, m.y <= e) for the edge lines of smallest offset of A and
    B, with its absolute error in berr; -1 (no bound) where a polygon has
    no edge or the correlation is beyond HP_RHO."""
    cdef double a1, a2, d, b1, b2, e, k1, k2, sb, rho, h, k, q
    _best_halfplane(zs, VA, &a1, &a2, &d)
    _best_halfplane(wt, VB, &b1, &b2, &e)
    if not (d < 1e300 and e < 1e300):
        return -1.0
    k1 = K[0] * b1 + K[2] * b2  # K^T m
    k2 = K[1] * b1 + K[3] * b2
    sb = sqrt(1.0 + k1 * k1 + k2 * k2)
    rho = (a1 * k1 + a2 * k2) / sb  # n.(K^T m) / sd(m.y) = corr(n.z, m.y)
    if not fabs(rho) <= HP_RHO:
        return -1.0
    h = fmin40(-d)
    k = fmin40(-e / sb)
    # the correlation is rounded by a few ulps: dP/drho is the density at (h, k)
    q = (h * h - 2.0 * rho * h * k + k * k) / (1.0 - rho * rho)
    berr[0] = HP_BVN_ERR + 32.0 * EPS * exp(-0.5 * q) / (TWO_PI * sqrt(1.0 - rho * rho))
    h = _bvn_upper(h, k, rho)
    return h if h > 0.0 else 0.0


cdef inline double _phi_upper(double x) noexcept nogil:
    """Phi(x), padded upwards by 16 ulps (erfc's relative error is a few)."""
    if x > 40.0:
        return 1.0
    return 0.5 * erfc(-x * INV_SQRT2) * (1.0 + 16.0 * EPS)


cdef inline double _min_dot(double w1, double w2, const double* Q, int V, double* size) noexcept nogil:
    """min over the vertices v of Q (V, 2) of w.v, and in size the largest
    |w1 v1| + |w2 v2| (the scale of its rounding)."""
    cdef int v
    cdef double d, pr = 1e308
    size[0] = 0.0
    for v in range(V):
        d = w1 * Q[2 * v] + w2 * Q[2 * v + 1]
        if d < pr:
            pr = d
        size[0] = fmax2(size[0], fabs(w1 * Q[2 * v]) + fabs(w2 * Q[2 * v + 1]))
    return pr


cdef double product_bound(const double* zs, int VA, const double* wt, int VB, const double* K,
                          double ps_hi, double pt_hi) noexcept nogil:
    """A rigorous upper bound on P(z in A, K z + u in B) from one marginal
    mass and the other's largest conditional half-plane probability:

        P <= p_A max_{z in A} P(m.u <= e - m.K z) = p_A Phi(e - min_{v in A} (K^T m).v),
        P <= p_B max_{y in B} P(n.z <= d | y) = p_B Phi((d - min_{w in B} (G^T n).w) / s),

    for every edge line {m.y <= e} of B and {n.z <= d} of A (unit outward
    normals), the smallest over them; z | y ~ N(G y, C), G = K^T (I + K K^T)^-1,
    C = (I + K^T K)^-1, s^2 = n.C n. (A linear function is largest over a
    polygon at a vertex.) One Phi each, no bivariate probability: cheap.
    ps_hi, pt_hi are upper bounds of the two masses. The arguments are
    padded for rounding (64 ulps of their terms, times the condition of
    the 2x2 inverses), Phi by 16 ulps."""
    cdef int i
    cdef double m1, m2, e, w1, w2, pr, x, best = 1e308, arg, b1, b2
    cdef double s11, s12, s22, det, kap, i11, i12, i22, g00, g01, g10, g11, c00, c01, c11, sd
    # bound from p_A: the smallest e - min_v (K^T m).v over B's edges
    for i in range(VB):
        if not _unit_edge(wt, VB, i, &m1, &m2, &e):
            continue
        w1 = K[0] * m1 + K[2] * m2
        w2 = K[1] * m1 + K[3] * m2
        pr = _min_dot(w1, w2, zs, VA, &x)
        arg = e - pr + 64.0 * EPS * (fabs(e) + x + 1.0)
        if arg < best:
            best = arg
    b1 = ps_hi * _phi_upper(best)
    # bound from p_B: z | y, G = K^T S^-1 (S = I + K K^T), C = (I + K^T K)^-1
    s11 = 1.0 + K[0] * K[0] + K[1] * K[1]
    s12 = K[0] * K[2] + K[1] * K[3]
    s22 = 1.0 + K[2] * K[2] + K[3] * K[3]
    det = s11 * s22 - s12 * s12
    kap = s11 * s22 / det  # the 2x2 inverses lose about log2(kap) bits
    i11, i12, i22 = s22 / det, -s12 / det, s11 / det
    g00 = K[0] * i11 + K[2] * i12  # G = K^T S^-1: G[r][c] = sum_k K[k][r] Si[k][c]
    g01 = K[0] * i12 + K[2] * i22
    g10 = K[1] * i11 + K[3] * i12
    g11 = K[1] * i12 + K[3] * i22
    c00 = 1.0 + K[0] * K[0] + K[2] * K[2]  # I + K^T K, inverted below
    c01 = K[0] * K[1] + K[2] * K[3]
    c11 = 1.0 + K[1] * K[1] + K[3] * K[3]
    det = c00 * c11 - c01 * c01
    c00, c01, c11 = c11 / det, -c01 / det, c00 / det
    best = 1e308
    for i in range(VA):
        if not _unit_edge(zs, VA, i, &m1, &m2, &e):
            continue
        w1 = g00 * m1 + g10 * m2  # G^T n
        w2 = g01 * m1 + g11 * m2
        sd = sqrt(c00 * m1 * m1 + 2.0 * c01 * m1 * m2 + c11 * m2 * m2)
        pr = _min_dot(w1, w2, wt, VB, &x)
        # G, C and s carry a relative rounding of some ulps times kap per entry
        arg = (e - pr + 64.0 * EPS * kap * (fabs(e) + x + 1.0)) / sd
        arg += 64.0 * EPS * kap * fabs(arg)
        if arg < best:
            best = arg
    b2 = pt_hi * _phi_upper(best)
    return b1 if b1 < b2 else b2


cdef double halfplane_bound(const double* zs, int VA, const double* wt, int VB, const double* K) noexcept nogil:
    """A rigorous upper bound on P(z in A, K z + u in B): A lies in
    {n.z <= d} and B in {m.y <= e} (the edge lines of smallest offset), so
    P <= P(n.z <= d, m.y <= e), a bivariate normal probability with
    var(m.y) = 1 + |K^T m|^2 and cov(n.z, m.y) = (K n).m, plus its error.
    Where the obstacles lie on opposite sides along the motion, or a polygon
    far in a tail is met by a weak correlation, it is orders below
    min(p_A, p_B). 1.0 (no information) where the correlation is beyond
    HP_RHO."""
    cdef double berr = 0.0
    cdef double b = _halfplane_bvn(zs, VA, wt, VB, K, &berr)
    return 1.0 if b < 0.0 else b + berr


cdef inline double _mehler_need(const double* K, double tol, double ps, double pse, double pt, double pte) noexcept nogil:
    """The order Mehler's a-priori truncation bound r1^(N+1) sqrt(pu_A pu_B)
    asks for (0 when order 0 meets MEHLER_FRAC tol); +inf where r1 exceeds
    MEHLER_R1 (Plackett's identity is cheaper there)."""
    cdef double kn = _spectral_norm(K)
    cdef double r1 = kn / sqrt(1.0 + kn * kn), pu, budget = MEHLER_FRAC * tol
    if not r1 <= MEHLER_R1:
        return 1.0 / EPS
    pu = sqrt(_pq_upper(ps, pse) * _pq_upper(pt, pte))
    if r1 * pu > budget:
        return ceil(log2(budget / pu) / log2(r1))
    return 0.0


cdef int pair_mass_2d(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                      double ps, double pse, double pt, double pte, PairWork* w,
                      double* val, double* err) noexcept nogil:
    """P(z in zs, K z + u in wt) for z, u ~ N(0, I_2), zs (VA, 2), wt (VB, 2)
    ccw (padded by repeating a vertex), K (2, 2) row-major, absolute
    tolerance tol, marginal masses ps, pt with their error bounds pse, pte.

    Mehler's series where the pair's largest canonical correlation r1 is at
    most MEHLER_R1 and the a-priori truncation bound meets the tolerance
    within MEHLER_N orders; Plackett's identity otherwise. Sets val, err
    (|val - P| <= err) and returns 1 when err is a proven bound, 0 when it
    includes a quadrature estimate, -1 when out of memory.
    """
    cdef double need = _mehler_need(K, tol, ps, pse, pt, pte)
    cdef int r
    if need <= MEHLER_N:  # (false for NaN)
        r = mehler_pair(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, <int> need + 2, w, val, err)
        if r != 0:
            return r
    return plackett_pair(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, w, val, err)


cdef int pair_mass_screened(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                            double ps, double pse, double pt, double pte, PairWork* w,
                            double* val, double* err) noexcept nogil:
    """:c:func:`pair_mass_2d` after two screens: where a rigorous upper
    bound b on P is within about twice tol, b / 2 is the value and b / 2
    (plus the bound's own rounding) the error. The bounds: first
    :c:func:`product_bound` (one marginal mass times the other polygon's
    largest conditional half-plane probability), then
    :c:func:`halfplane_bound` (a bivariate normal probability of two edge
    lines). Tried only where the pair would cost more than the bounds (not
    on Mehler pairs of fewer than HP_FROM orders). They answer pairs of
    distant or far-apart steps, where one obstacle's mass is tiny or the
    two lie on opposite sides of the motion (on the demo with its noise
    tripled, about 1,000 of the 6,580 obstacle pairs that all pairs of
    steps leave to the kernel); not inside the triple probabilities'
    nodes, where they never succeed."""
    cdef double b, berr = 0.0
    if not _mehler_need(K, tol, ps, pse, pt, pte) < HP_FROM:
        # the cheap bound first, then the bivariate one
        b = product_bound(zs, VA, wt, VB, K, ps + pse, pt + pte)
        if b <= 2.0 * tol:
            val[0] = 0.5 * b  # P in [0, b]
            err[0] = 0.5 * b
            return 1
        b = _halfplane_bvn(zs, VA, wt, VB, K, &berr)
        if b >= 0.0 and 0.5 * b + berr <= tol:
            val[0] = 0.5 * b  # P in [0, b + berr]
            err[0] = 0.5 * b + berr
            return 1
    return pair_mass_2d(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, w, val, err)


# ------------------------------------------------------------ Python level
def _check(zs, wt, K, tol, marginals):
    import numpy as np

    zs = np.ascontiguousarray(zs, dtype=np.float64)
    wt = np.ascontiguousarray(wt, dtype=np.float64)
    K = np.ascontiguousarray(K, dtype=np.float64)
    N = zs.shape[0]
    tol = np.ascontiguousarray(np.broadcast_to(np.asarray(tol, dtype=np.float64), (N,)))
    ms = [np.ascontiguousarray(np.broadcast_to(np.asarray(m, dtype=np.float64), (N,))) for m in marginals]
    if zs.ndim != 3 or zs.shape[2] != 2 or wt.ndim != 3 or wt.shape[2] != 2 or wt.shape[0] != N or K.shape != (N, 2, 2):
        raise ValueError(f"expected zs (N, VA, 2), wt (N, VB, 2), K (N, 2, 2); got {zs.shape}, {wt.shape}, {K.shape}")
    return zs, wt, K, tol, ms


def _batch(int method, zs, wt, K, tol, marginals, int nmax=NMAX):
    """Loop over the N pairs: method 0 = pair_mass_2d, 1 = plackett_pair,
    2 = mehler_pair (nmax orders), 3 = pair_mass_screened. Returns (val,
    err, flag) arrays."""
    import numpy as np

    zs, wt, K, tol, (ps, pse, pt, pte) = _check(zs, wt, K, tol, marginals)
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1], r = 0
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] T = tol
    cdef const double[::1] PS = ps
    cdef const double[::1] PSE = pse
    cdef const double[::1] PT = pt
    cdef const double[::1] PTE = pte
    val = np.zeros(N)
    err = np.zeros(N)
    flag = np.zeros(N, dtype=np.int8)
    cdef double[::1] vv = val
    cdef double[::1] ee = err
    cdef signed char[::1] ff = flag
    cdef PairWork w
    if N == 0:
        return val, err, flag
    work_init(&w)
    with nogil:
        for n in range(N):
            if method == 0:
                r = pair_mass_2d(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], T[n], PS[n], PSE[n], PT[n], PTE[n],
                                 &w, &vv[n], &ee[n])
            elif method == 1:
                r = plackett_pair(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], T[n], PS[n], PSE[n], PT[n], PTE[n],
                                  &w, &vv[n], &ee[n])
            elif method == 2:
                r = mehler_pair(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], T[n], PS[n], PSE[n], PT[n], PTE[n],
                                nmax, &w, &vv[n], &ee[n])
            else:
                r = pair_mass_screened(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], T[n], PS[n], PSE[n], PT[n],
                                       PTE[n], &w, &vv[n], &ee[n])
            if r < 0:
                break
            ff[n] = r
    work_free(&w)
    if r < 0:
        raise MemoryError("pair kernel: out of memory")
    return val, err, flag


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


def halfplane_bounds(zs, wt, K):
    """:c:func:`halfplane_bound` for each of N pairs: zs (N, VA, 2), wt
    (N, VB, 2), K (N, 2, 2); an array (N,)."""
    import numpy as np

    zs, wt, K, _, _ = _check(zs, wt, K, 0.0, ())
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1]
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    out = np.empty(N)
    cdef double[::1] O = out
    with nogil:
        for n in range(N):
            O[n] = halfplane_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0])
    return out


def product_bounds(zs, wt, K, ps_hi, pt_hi):
    """:c:func:`product_bound` for each of N pairs: zs (N, VA, 2), wt
    (N, VB, 2), K (N, 2, 2), upper bounds of the two masses (N,); an array (N,)."""
    import numpy as np

    zs, wt, K, _, (a, b) = _check(zs, wt, K, 0.0, (ps_hi, pt_hi))
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1]
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] A = a
    cdef const double[::1] Bb = b
    out = np.empty(N)
    cdef double[::1] O = out
    with nogil:
        for n in range(N):
            O[n] = product_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], A[n], Bb[n])
    return out


def pair_bounds(zs, wt, K, ps_hi, pt_hi, share):
    """min(:c:func:`product_bound`, :c:func:`halfplane_bound`) for each of N
    pairs: zs (N, VA, 2), wt (N, VB, 2), K (N, 2, 2), upper bounds of the
    two masses (N,); the bivariate one only where the product bound exceeds
    ``share`` (N,) (a caller skipping the pairs within ``share`` needs no
    more). An array (N,)."""
    import numpy as np

    zs, wt, K, _, (a, b, sh) = _check(zs, wt, K, 0.0, (ps_hi, pt_hi, share))
    cdef Py_ssize_t N = zs.shape[0], n
    cdef int VA = zs.shape[1], VB = wt.shape[1]
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] A = a
    cdef const double[::1] Bb = b
    cdef const double[::1] Sh = sh
    cdef double u, h
    out = np.empty(N)
    cdef double[::1] O = out
    with nogil:
        for n in range(N):
            u = product_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0], A[n], Bb[n])
            if u > Sh[n]:
                h = halfplane_bound(&Z[n, 0, 0], VA, &Wt[n, 0, 0], VB, &KK[n, 0, 0])
                u = h if h < u else u
            O[n] = u
    return out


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
