# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""Plackett's identity for the 2D pair mass P(z in A, K z + u in B),
z, u ~ N(0, I_2) (Plackett 1954): the mass's derivative in the
cross-covariance is a sum over edge pairs of a density times a conditional
rectangle probability, integrated from 0 to K.

The algorithm of the numpy reference tests/oracles/plackett_numpy.py
per polygon pair in C (same screening, graded mesh, (3, 7) / (7, 15)
Gauss-Kronrod rules and Patterson's (15, 31) extension of the second,
global acceptance, Frechet node skipping), with the
rectangle probabilities of ``_bvn2d`` (Genz's Gauss-Legendre form for
|rho| < 0.925, Owen's formula on Patefield and Tandy's T above; the tail
masses of the four limits shared with the Frechet bounds; a limit beyond
9 counts as infinite, within Q(9) = 1.1e-19 each, inside RECT_ERR). Its
error is rigorous parts plus the a-posteriori estimate |value of an
interval's rule - value of the rule embedded in it|.
"""

from libc.math cimport asin, ceil, cos, erfc, exp, fabs, hypot, log2, sin, sqrt

from trajrisk._ck._bvn2d cimport phi_diff, rect_q, tail_allowance
from trajrisk._ck._inline2d cimport DBL_EPSILON, fmax2, fmin2, fmin40, sort_by, spectral_norm
from trajrisk._ck._work2d cimport Interval, PairWork, grow_edges, grow_idx, grow_iv

cdef double EPS = DBL_EPSILON
cdef double TWO_PI = 6.283185307179586
cdef double INV_SQRT2 = 0.7071067811865476
cdef double BIG = 9.0  # as in _bvn2d.rect_q: Q(9) = 1.1e-19, a limit beyond counts as infinite

# tuning (the values of tests/oracles/plackett_numpy.py)
cdef int LEVELS = 12
cdef double GRADE = 4.0
cdef double K15_FROM = 1.5
cdef double SCREEN_FRAC = 0.25
cdef double TARGET_FRAC = 0.4
cdef double SKIP_FRAC = 0.25
cdef double TRUNC_FRAC = 0.05
cdef double RECT_ERR = 2e-15  # absolute error of one bvn_rect (tests/test_ck_bvn2d.py measures < 1e-15)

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


# Patterson's extension of the (7, 15) rule (Patterson 1968, "The optimum
# addition of points to quadrature formulae", Math. Comp. 22): 16 nodes more,
# the roots of the degree-16 polynomial orthogonal to x^k (k < 16) under the
# weight prod_q (x - x_q) of the 15 nodes, and the interpolatory weights of
# all 31 (positive; exact to degree 47), computed with mpmath at 60 digits;
# tests/test_plackett.py checks the nesting and the exactness,
# tests/test_ck_pair2d.py that the numpy reference holds the same. The (7, 15) rule's 15 values are reused:
# a failed (7, 15) interval costs 16 evaluations more, not 30 for its halves.
cdef double PX[16]    # the new nodes, ascending
cdef double PW[16]    # their weights
cdef double PW15[15]  # the weights of the 15 nodes of RX[1] (same order)
_xp = (0.998687109678466729790660660569463, 0.975383588208893369675287074951628,
       0.912204882783262878350584611171538, 0.807688939172437509088075575912030,
       0.667348098104300175431382116612425, 0.498636786552832004293429260084633,
       0.308579247910587778899587521987072, 0.104528273810780713400625068279575)
_wp = (0.00363493119504988385607392732347918, 0.0210394462587267956070926169341904,
       0.0421935005845465944848499184710972, 0.0618219856454498564314590199459854,
       0.0778753471152459964211795041250391, 0.0902618021465586023101213541560353,
       0.0991968576674329124898489783893104, 0.104099955472697355014704207842270)
_wp15 = (0.0113194684446834351074843376775744, 0.0315777062170458572737697651657310,
         0.0523843708209826924724680377615850, 0.0703320464104006509350004236311265,
         0.0844987653012430211951219873545639, 0.0951780299318306801211150008666745,
         0.102214180005702743915914938969645, 0.104743213564805844727591962771386)
for _k in range(16):  # -x_0 .. -x_7, x_7 .. x_0
    PX[_k] = -_xp[_k] if _k < 8 else _xp[15 - _k]
    PW[_k] = _wp[_k if _k < 8 else 15 - _k]
for _k in range(15):  # as RX[1]: -x_0 .. -x_6, 0, x_6 .. x_0
    PW15[_k] = _wp15[_k if _k <= 7 else 14 - _k]


def _rules():
    """The Gauss-Kronrod tables as held (for the tests): ((X, WK, WG), ...)."""
    return tuple((tuple(RX[r][q] for q in range(RN[r])), tuple(RWK[r][q] for q in range(RN[r])),
                  tuple(RWG[r][q] for q in range(RN[r]))) for r in range(2))


def _patterson():
    """Patterson's extension as held (for the tests): (new nodes, their
    weights, the weights of the (7, 15) rule's nodes)."""
    return tuple(PX[q] for q in range(16)), tuple(PW[q] for q in range(16)), tuple(PW15[q] for q in range(15))


cdef inline double _qa(double x) noexcept nogil:
    """Q(|x|) = P(X > |x|), 0 beyond BIG (where :c:func:`rect_q` counts the limit as infinite)."""
    x = fabs(x)
    return 0.5 * erfc(x * INV_SQRT2) if x < BIG else 0.0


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


cdef void _rule(const double* Er, double lo, double hi, double budget, double trunc, const double* X,
                const double* W, const double* WG, const double* WP, int n, double* out) noexcept nogil:
    """One rule's sums of int_lo^hi c f_y R d lam over one interval in theta
    = asin(rho) (tests/oracles/plackett_numpy.py is the numpy reference), n
    <= 16 nodes X with weights W on [-1, 1]: nodes with provably small
    contributions take the midpoint of their bounds (R in [0, 1], or the
    Frechet bounds of R from the two interval masses), with half its width
    as error, while those errors add up to at most ``budget``; the others'
    rectangle probabilities may err by trunc / (n |g| w) more each (the
    tetrachoric series' truncation, :c:func:`rect_q`), at most ``trunc`` in
    all, counted in their errors. Sets out[0]
    the value, out[1] the value with the weights WG (embedded rule; unless
    NULL), out[2] the nodes' errors, out[3] sum |g| w, out[4] the rectangles'
    errors; and with WP (unless NULL) out[5..8] the same four with the
    weights WP on these nodes (the part of a higher rule they hold)."""
    cdef int q, i, m
    cdef double half = 0.5 * (hi - lo), mid = 0.5 * (hi + lo)
    cdef double cE = Er[0], v2 = Er[1], A_ = Er[2], B_ = Er[3]
    cdef double cww = Er[4], cw1y2 = Er[5], cw2y1 = Er[6], s22 = Er[7], vw2 = Er[8]
    cdef double l1 = Er[9], u1 = Er[10], l2 = Er[11], u2 = Er[12], re = Er[13]
    cdef double sgn = 1.0 if cE > 0.0 else -1.0
    cdef double th, lam, cl, det, Qf, thr = budget / n
    cdef double s12, s21, i11, i12, i22, t1, t2, m1, m2, P11, P12, P21, P22, c11, c12, c22, sd1, sd2
    cdef double nA1, nB1, nA2, nB2, P1, P2, rho, used, Rv, f
    cdef double g[16]
    cdef double gw[16]
    cdef double wk[16]
    cdef double R[16]
    cdef double Rerr[16]
    cdef double Bk[16]
    cdef double lim[16][9]  # A1, B1, A2, B2, rho and Q(|.|) of the four limits, of candidate nodes
    cdef double mp[16]      # Frechet midpoint
    cdef double fl[16]      # rectangle error
    cdef int cand[16]
    cdef int order[16]
    for q in range(n):
        th = mid + half * X[q]
        lam = sin(th) / re
        cl = lam * cE
        det = cos(th)
        det = v2 * det * det  # v2 - cl^2 without the cancellation near rho = 1
        Qf = (v2 * A_ * A_ - 2.0 * cl * A_ * B_ + B_ * B_) / det
        g[q] = sgn * exp(-0.5 * Qf) / TWO_PI
        wk[q] = half * W[q]
        gw[q] = fabs(g[q]) * wk[q]
        R[q] = 0.5
        Rerr[q] = 0.5 * gw[q]
        Bk[q] = gw[q]
        fl[q] = 0.0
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
    # at most the budget; the other candidates get the rectangle
    for q in range(n):
        order[q] = q
    sort_by(Bk, order, n)
    used = 0.0
    m = 0
    for i in range(n):
        q = order[i]
        used += 0.5 * Bk[q]
        if used > budget:
            break
        if cand[q]:
            R[q] = mp[q]
            Rerr[q] = 0.5 * Bk[q]
        m = i + 1
    for i in range(m, n):
        q = order[i]
        if cand[q]:
            f = trunc / (n * gw[q])
            Rv = rect_q(lim[q][0], lim[q][1], lim[q][2], lim[q][3], lim[q][4], lim[q][5], lim[q][6], lim[q][7], lim[q][8], f)
            R[q] = 0.0 if Rv < 0.0 else (1.0 if Rv > 1.0 else Rv)
            fl[q] = gw[q] * RECT_ERR
            Rerr[q] = fl[q] + gw[q] * tail_allowance(lim[q][4], f)
    for i in range(9):
        out[i] = 0.0
    for q in range(n):
        out[0] += g[q] * R[q] * wk[q]
        if WG != NULL:
            out[1] += g[q] * R[q] * half * WG[q]
        out[2] += Rerr[q]
        out[3] += gw[q]
        out[4] += fl[q]
        if WP != NULL:
            # a node's errors scale with its weight
            f = WP[q] / W[q]
            out[5] += g[q] * R[q] * wk[q] * f
            out[6] += Rerr[q] * f
            out[7] += gw[q] * f
            out[8] += fl[q] * f


cdef void _evaluate(const double* Er, Interval* iv) noexcept nogil:
    """The interval's rule (by its stage): sets its value, error estimate
    (|value - the embedded rule's value| plus the nodes' errors and the
    rounding) and floor (the rectangles' errors and the rounding, which
    scale with the interval's weight, so halving the interval leaves their
    sum where it is). Stage 2 is Patterson's (15, 31) rule on the 15 values
    that stage 1 left in pv, pe, psg, pfl, against the (7, 15) value vK."""
    cdef double o[9]
    cdef double v, sg, taken
    cdef int r
    if iv.stage == 2:
        # the new nodes may skip what the 15 nodes left of the skip budget
        taken = fmin2(iv.pe, SKIP_FRAC * iv.target)
        _rule(Er, iv.lo, iv.hi, SKIP_FRAC * iv.target - taken, TRUNC_FRAC * iv.target, PX, PW, NULL, NULL, 16, o)
        v = iv.pv + o[0]
        sg = iv.psg + o[3]
        iv.est = fabs(v - iv.vK) + iv.pe + o[2] + 16.0 * EPS * sg
        iv.floor = iv.pfl + o[4] + 16.0 * EPS * sg
        iv.vK = v
        return
    r = 0 if iv.stage == 0 else 1
    _rule(Er, iv.lo, iv.hi, SKIP_FRAC * iv.target, TRUNC_FRAC * iv.target, RX[r], RWK[r], RWG[r],
          PW15 if iv.stage == 1 else NULL, RN[r], o)
    iv.vK = o[0]
    iv.est = fabs(o[0] - o[1]) + o[2] + 16.0 * EPS * o[3]
    iv.floor = o[4] + 16.0 * EPS * o[3]
    iv.pv, iv.pe, iv.psg, iv.pfl = o[5], o[6], o[7], o[8]


cdef inline bint _done(const Interval* iv) noexcept nogil:
    """An interval is done when its estimate meets its target, or when only
    its floor misses it, or when what is left above the floor is no larger
    than the floor itself (a tol below what doubles deliver): refining could
    not lower either much."""
    return iv.est <= iv.target or iv.est <= fmax2(iv.floor + 0.5 * iv.target, 2.0 * iv.floor)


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
    cdef double ax, ay, tx, ty, bx, by, sx, sy, c, v2, sv2, Qmin, re, cum, budget, spent, tot, kn, rp
    cdef double llo, lhi
    cdef double* Er
    cdef Interval* cur
    cdef Interval* nxt
    cdef int NP = VA * VB
    if grow_edges(w, 8 * VA + 8 * VB + 4 * VA + 4 * VB + NP * (NE + 1)) or grow_idx(w, NP):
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
    sort_by(bound, w.idx, nE)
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
    # live edge pairs: idx[k..nE); graded mesh in lam, mapped to theta, graded
    # by the larger of the edge pair's correlation and the pair's largest
    # canonical correlation rp = |K| / sqrt(1 + |K|^2): near lam = 1 the
    # rectangle probability of an edge pair of moderate correlation changes
    # at the pair's rate (tests/test_ck_pair2d.py, |K| = 30)
    kn = spectral_norm(K)
    stage0 = 1 if kn > K15_FROM else 0
    rp = kn / sqrt(1.0 + kn * kn)
    nI = 0
    for i in range(k, nE):
        re = fmax2(E[w.idx[i] * NE + 13], rp)
        D = <int> fmin40(ceil(log2(1.0 / (1.0 - re)) / GRADE)) if re < 1.0 else 40
        D = 1 if D < 1 else D
        nI += D
    if grow_iv(w, nI):
        return -1
    nI = 0
    for i in range(k, nE):
        e = w.idx[i]
        re = fmax2(E[e * NE + 13], rp)
        D = <int> fmin40(ceil(log2(1.0 / (1.0 - re)) / GRADE)) if re < 1.0 else 40
        D = 1 if D < 1 else D
        re = E[e * NE + 13]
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
    # stages 0 -> 1 -> 2 on the first intervals, then halves (stage 3): at most
    # LEVELS bisections
    for level in range(LEVELS + 3):
        cur = w.iv
        tot = 0.0
        for i in range(nI):
            _evaluate(E + cur[i].e * NE, &cur[i])
            tot += cur[i].est
        # accept every interval when the estimates fit in what is left of the
        # budget together (global acceptance, as in QUADPACK's qag), else those
        # meeting their own target; the others get the next rule (the (3, 7)
        # rule the (7, 15) one, that one Patterson's extension), then halves
        if spent + tot <= budget or level == LEVELS + 2:
            for i in range(nI):
                val[0] += cur[i].vK
                spent += cur[i].est
            break
        # else the intervals that are done (_done) are accepted one by one
        nN = 0
        for i in range(nI):
            if _done(&cur[i]):
                val[0] += cur[i].vK
                spent += cur[i].est
            else:
                nN += 1 if cur[i].stage <= 1 else 2
        if nN == 0:
            break
        if grow_iv(w, nN):
            return -1
        cur = w.iv
        nxt = w.iv_next
        nN = 0
        for i in range(nI):
            if _done(&cur[i]):
                continue
            nxt[nN] = cur[i]
            if cur[i].stage <= 1:
                nxt[nN].stage = cur[i].stage + 1
                nN += 1
            else:
                nxt[nN].stage = 3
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
