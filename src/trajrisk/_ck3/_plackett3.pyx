"""3D pair masses by Plackett's identity over facet pairs (C level).

The algorithm of the numpy reference tests/oracles/plackett3d_numpy.py,
compiled (which integrates in lam, on a mesh graded by 2, accepting each
interval by its own target; the differences are described below): with
the cross-covariance C scaled by lam in [0, 1] (Plackett 1954, "A
reduction formula for normal multivariate integrals", Biometrika 41),

    P = p_s p_t + sum_{f, g} c_fg int_0^1 f_y(alpha_f, beta_g; lam) R_fg(lam) dlam,

a_f, b_g the outward unit normals of the facets of A and B, c_fg = a_f^T C b_g,
f_y the density of y = (a_f . x_s, b_g . x_t) at the facet planes and R_fg
the probability that the tangential coordinates w = (T_f^T x_s, T_g^T x_t)
lie in the two facet polygons given y: a 2D pair mass under a 4D Gaussian,
computed by the compiled 2D pair kernel (trajrisk._ck._pair2d.pair_mass_2d,
Mehler or Plackett over edge pairs, rectangles by _ck._bvn2d) after whitening the
conditional law (z = L1^-1 (w_s - mu_s), y' = L2^-1 (w_t - mu_t - B z) ...).
Facet pairs whose a-priori bound |c| max_lam f_y (R <= 1) is negligible are
skipped greedily within a quarter of the tolerance; the others are
integrated in theta = asin(rho), rho the correlation of the two normal
coordinates (Drezner and Wesolowsky 1990, "On the computation of the
bivariate normal integral", J. Stat. Comput. Simul. 35; there c f_y dlam =
sign(c) exp(-Q / 2) dtheta / (2 pi)), on the breaks lam = 1 - 2^-4k, by
Gauss-Kronrod (7, 15) with |K15 - G7| as the error estimate (not
QUADPACK's scaled one, which was too small on strongly correlated pairs).
The quadrature's budget is 0.4 tol and what the screening left of its
quarter; the first intervals are all accepted when their estimates fit in
it together (global acceptance, as in QUADPACK's qag and the 2D kernel),
else those within their equal share of it, and the others are bisected
while their halves miss their halves of that share. The inner pair masses
share 0.2 tol in proportion to the intervals' targets, each interval's part
over its 15 nodes in equal parts (a node of weight gw asked for that part
over gw). Nodes whose weight (or weight times the width of the Frechet
bounds of R from the two conditional marginal masses) bounds their
contribution below a share of the interval's target take the midpoint of
those bounds, with half their width as error. The error is those rigorous
parts plus the a-posteriori quadrature estimate and the inner kernels'
errors (weighted).
"""

from libc.math cimport sqrt, exp, fabs, fmax, fmin, ceil, log2, M_PI, atan2, sin, cos, asin
from libc.stdlib cimport malloc, free

import numpy as np

from ._special cimport owens_t, phic
from trajrisk._ck._pair2d cimport pair_mass_2d
from trajrisk._ck._inline2d cimport sort_by
from trajrisk._ck._work2d cimport PairWork, work_free, work_init

cdef double EPS = 2.220446049250313e-16
cdef double SCREEN_FRAC = 0.25
cdef double TARGET_FRAC = 0.4
cdef double SKIP_FRAC = 0.25
cdef double INNER_FRAC = 0.2  # share of tol for the inner pair masses
cdef double GRADE = 4.0  # initial breaks at lam = 1 - 2^(-4 k)
cdef int LEVELS = 12
cdef int DMAX = 40  # first intervals per facet pair at most (the graded mesh)
cdef int VMAX = 16  # vertices per facet polygon at most

cdef double XGK[8]
cdef double WGK[8]
cdef double WG7[8]
XGK[:] = [0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
          0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
          0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
          0.207784955007898467600689403773245, 0.0]
WGK[:] = [0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
          0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
          0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
          0.204432940075298892414161999234649, 0.209482141084727828012999174891714]
WG7[:] = [0.0, 0.129484966168869693270611432679082, 0.0, 0.279705391489276667901467771423780,
          0.0, 0.381830050505118944950369775488975, 0.0, 0.417959183673469387755102040816327]


cdef double polygon_mass_2d(const double* P, int V, double* err) noexcept nogil:
    """Standard 2D normal mass of a ccw polygon P (V, 2) (padding by a repeated
    vertex is fine) by the fan of Owen's T terms (Owen 1956): each edge at
    signed distance h (> 0: origin on its inner side) with tangential ends
    t1 < t2 contributes sign(h) [T(|h|, t2/|h|) - T(|h|, t1/|h|)], P = W - sum.
    Absolute accuracy (err: 64 eps per term, and the bound Phi(-|h|) of the
    terms of edges past |h| = 8.5, which are skipped)."""
    cdef int i, j, out = 0, bnd = 0, nt = 0
    cdef double ex, ey, ln, tx, ty, h, t1, t2, s = 0.0, ang = 0.0, skipped = 0.0
    for i in range(V):
        j = (i + 1) % V
        ex = P[2 * j] - P[2 * i]
        ey = P[2 * j + 1] - P[2 * i + 1]
        ln = sqrt(ex * ex + ey * ey)
        if ln == 0.0:
            continue
        tx = ex / ln
        ty = ey / ln
        h = P[2 * i] * ty - P[2 * i + 1] * tx
        if h < 0.0:
            out = 1
        elif h == 0.0:
            bnd = 1
            continue
        else:
            ang += atan2(P[2 * i] * P[2 * j + 1] - P[2 * i + 1] * P[2 * j], P[2 * i] * P[2 * j] + P[2 * i + 1] * P[2 * j + 1])
        t1 = P[2 * i] * tx + P[2 * i + 1] * ty
        t2 = P[2 * j] * tx + P[2 * j + 1] * ty
        nt += 1
        if fabs(h) > 8.5:
            # the edge's term is at most Phi(-|h|) < 1e-17
            skipped += phic(fabs(h))
            continue
        s += (1.0 if h > 0.0 else -1.0) * (owens_t(h, t2 / fabs(h)) - owens_t(h, t1 / fabs(h)))
    err[0] = 64.0 * EPS * (nt + 1) + skipped
    if out:
        return fmin(fmax(-s, 0.0), 1.0)
    if bnd:
        return fmin(fmax(ang / (2.0 * M_PI) - s, 0.0), 1.0)
    return fmin(fmax(1.0 - s, 0.0), 1.0)


cdef int chol2(double a, double b, double c, double* l) noexcept nogil:
    """[[a, b], [b, c]] = L L^T, l = (l11, l21, l22); 0 if not positive definite."""
    if not a > 0.0:
        return 0
    l[0] = sqrt(a)
    l[1] = b / l[0]
    c -= l[1] * l[1]
    if not c > 1e-14 * fabs(a) + 1e-300:
        return 0
    l[2] = sqrt(c)
    return 1


ctypedef struct FacetPair:
    double v1, v2, c, dy0, dy1
    double mw[4]
    double wss[4]
    double wtt[4]
    double wst[4]
    double wys1[2]
    double wys2[2]
    double wyt1[2]
    double wyt2[2]
    int f, g


cdef double node_R(FacetPair* q, double lam, const double* FA, int VA, const double* FB, int VB, double itol,
                   double gw, double skip, PairWork* w, double* rerr) noexcept nogil:
    """R_fg(lam): the conditional 2D pair mass of the two facet polygons, and
    its error bound in ``rerr``. When the node's weight ``gw`` times the
    width of the Frechet bounds max(0, p_s + p_t - 1) <= R <= min(p_s, p_t)
    of its two conditional marginal masses is at most ``skip``, R is the
    midpoint of those bounds (error half their width) and the 2D pair
    kernel is not called."""
    cdef double cl = lam * q.c, det = q.v1 * q.v2 - cl * cl
    cdef double Yi[4]
    cdef double Swy[8]
    cdef double G[8]
    cdef double mean[4]
    cdef double cov[16]
    cdef double l1[3]
    cdef double l2[3]
    cdef double l3[3]
    cdef double X[4]
    cdef double B[4]
    cdef double K[4]
    cdef double zs[2 * 16]
    cdef double wt[2 * 16]
    cdef double wt2[2 * 16]
    cdef double ps, pse, pt, pte, val, er, x0, x1, rlo, rhi
    cdef int i, j, k
    Yi[0] = q.v2 / det
    Yi[3] = q.v1 / det
    Yi[1] = Yi[2] = -cl / det
    Swy[0] = q.wys1[0]
    Swy[2] = q.wys1[1]
    Swy[1] = lam * q.wys2[0]
    Swy[3] = lam * q.wys2[1]
    Swy[4] = lam * q.wyt1[0]
    Swy[6] = lam * q.wyt1[1]
    Swy[5] = q.wyt2[0]
    Swy[7] = q.wyt2[1]
    for i in range(4):
        G[2 * i] = Swy[2 * i] * Yi[0] + Swy[2 * i + 1] * Yi[2]
        G[2 * i + 1] = Swy[2 * i] * Yi[1] + Swy[2 * i + 1] * Yi[3]
        mean[i] = q.mw[i] + G[2 * i] * q.dy0 + G[2 * i + 1] * q.dy1
    for i in range(4):
        for j in range(4):
            if i < 2 and j < 2:
                x0 = q.wss[2 * i + j]
            elif i >= 2 and j >= 2:
                x0 = q.wtt[2 * (i - 2) + j - 2]
            elif i < 2:
                x0 = lam * q.wst[2 * i + j - 2]
            else:
                x0 = lam * q.wst[2 * j + i - 2]
            cov[4 * i + j] = x0 - (G[2 * i] * Swy[2 * j] + G[2 * i + 1] * Swy[2 * j + 1])
    if not chol2(cov[0], 0.5 * (cov[1] + cov[4]), cov[5], l1):
        rerr[0] = 0.5
        return 0.5
    # X = L1^-1 S12, B = X^T
    for j in range(2):
        X[j] = cov[2 + j] / l1[0]
        X[2 + j] = (cov[6 + j] - l1[1] * X[j]) / l1[2]
    B[0] = X[0]
    B[1] = X[2]
    B[2] = X[1]
    B[3] = X[3]
    if not chol2(cov[10] - (B[0] * B[0] + B[1] * B[1]), 0.5 * (cov[11] + cov[14]) - (B[0] * B[2] + B[1] * B[3]),
                 cov[15] - (B[2] * B[2] + B[3] * B[3]), l2):
        rerr[0] = 0.5
        return 0.5
    K[0] = B[0] / l2[0]
    K[1] = B[1] / l2[0]
    K[2] = (B[2] - l2[1] * K[0]) / l2[2]
    K[3] = (B[3] - l2[1] * K[1]) / l2[2]
    for k in range(VA):
        x0 = FA[2 * k] - mean[0]
        x1 = FA[2 * k + 1] - mean[1]
        zs[2 * k] = x0 / l1[0]
        zs[2 * k + 1] = (x1 - l1[1] * zs[2 * k]) / l1[2]
    for k in range(VB):
        x0 = FB[2 * k] - mean[2]
        x1 = FB[2 * k + 1] - mean[3]
        wt[2 * k] = x0 / l2[0]
        wt[2 * k + 1] = (x1 - l2[1] * wt[2 * k]) / l2[2]
    ps = polygon_mass_2d(zs, VA, &pse)
    # y' ~ N(0, I + K K^T)
    if not chol2(1.0 + K[0] * K[0] + K[1] * K[1], K[0] * K[2] + K[1] * K[3], 1.0 + K[2] * K[2] + K[3] * K[3], l3):
        rerr[0] = 0.5
        return 0.5
    for k in range(VB):
        wt2[2 * k] = wt[2 * k] / l3[0]
        wt2[2 * k + 1] = (wt[2 * k + 1] - l3[1] * wt2[2 * k]) / l3[2]
    pt = polygon_mass_2d(wt2, VB, &pte)
    rhi = fmin(ps + pse, pt + pte)
    rlo = fmax(ps - pse + pt - pte - 1.0, 0.0)
    if gw * (rhi - rlo) <= skip:
        rerr[0] = 0.5 * (rhi - rlo)
        return 0.5 * (rhi + rlo)
    if pair_mass_2d(zs, VA, wt, VB, K, itol, ps, pse, pt, pte, w, &val, &er) < 0:
        rerr[0] = 0.5
        return 0.5
    rerr[0] = er
    return fmin(fmax(val, 0.0), 1.0)


cdef void interval(FacetPair* q, double lo, double hi, double target, double itol, const double* FA, int VA,
                   const double* FB, int VB, PairWork* w, double* vk, double* qerr, double* ierr) noexcept nogil:
    """One interval [lo, hi] of theta = asin(rho), rho = lam c / sqrt(v1 v2)
    the correlation of the two normal coordinates (the substitution of
    Drezner and Wesolowsky 1990, as the 2D kernel): there
    c f_y dlam = sign(c) exp(-Q / 2) dtheta / (2 pi), without the density's
    1 / sqrt(1 - rho^2). Returns the K15 value, |K15 - G7| as the estimate of
    its error (+ the rounding of the weights) and the other errors: the inner
    kernels' (a node of weight gw asked for ``itol`` target / (15 gw)),
    weighted, and the skipped nodes'."""
    cdef double half = 0.5 * (hi - lo), mid = 0.5 * (hi + lo), th, sn, cs, lam, Q, g, gw, R, re, sk = 0.0, sg = 0.0, ie = 0.0
    cdef double r = fabs(q.c) / sqrt(q.v1 * q.v2), sgn = 1.0 if q.c > 0.0 else -1.0
    cdef double A = q.dy0 / sqrt(q.v1), B = sgn * q.dy1 / sqrt(q.v2), wk
    cdef int j
    vk[0] = 0.0
    for j in range(15):
        th = mid + half * (XGK[j] if j < 8 else -XGK[14 - j])
        wk = half * (WGK[j] if j < 8 else WGK[14 - j])
        sn = sin(th)
        cs = cos(th)
        lam = sn / r
        Q = (A * A - 2.0 * sn * A * B + B * B) / (cs * cs)
        g = sgn * exp(-0.5 * Q) / (2.0 * M_PI)
        gw = fabs(g) * wk
        if gw <= SKIP_FRAC / 15.0 * target:
            R = 0.5
            ie += 0.5 * gw
        else:
            # the node's share of the inner errors' part of the interval's target
            R = node_R(q, lam, FA, VA, FB, VB, fmax(itol * target / (15.0 * gw), 1e-15), gw,
                       2.0 * SKIP_FRAC / 15.0 * target, w, &re)
            ie += gw * re
        vk[0] += g * R * wk
        sg += g * R * half * (WG7[j] if j < 8 else WG7[14 - j])
        sk += gw
    # |K15 - G7| itself, not QUADPACK's min(1, (200 |K15 - G7| / resasc)^1.5)
    # of it: that scaling assumes G7's error far above K15's, and on pairs of
    # canonical correlations above 0.99 it made the reported error up to 5
    # times too small between tol = 1e-13 and 1e-11 (tests/test_ck3.py)
    qerr[0] = fabs(vk[0] - sg) + 16.0 * EPS * sk
    ierr[0] = ie


cdef double _min_quadratic(double al, double be, double r) noexcept nogil:
    """min over rho in [0, |r|] of (al^2 - 2 rho s al be + be^2) / (1 - rho^2), s = sign(r)."""
    cdef double b = be if r >= 0.0 else -be, big, rho = 0.0
    if al * b > 0.0:
        big = fmax(fabs(al), fabs(b))
        rho = fmin(fabs(r), fmin(fabs(al), fabs(b)) / big)
        return (al * al - 2.0 * rho * fabs(al * b) + b * b) / (1.0 - rho * rho)
    return al * al + b * b


def plackett3_batch(const double[:, ::1] mean_s, const double[:, :, ::1] cov_s, const double[:, ::1] na,
                    const double[::1] oa, const double[:, :, ::1] Ta, const double[:, :, ::1] FA,
                    const double[:, ::1] mean_t, const double[:, :, ::1] cov_t, const double[:, ::1] nb,
                    const double[::1] ob, const double[:, :, ::1] Tb, const double[:, :, ::1] FB,
                    const double[:, :, ::1] cross, const double[::1] tol, const double[::1] ps, const double[::1] pse,
                    const double[::1] pt, const double[::1] pte, const double[::1] rmax):
    """P(x_s in A, x_t in B) per item by Plackett's identity over facet pairs.

    Parameters
    ----------
    mean_s, cov_s, mean_t, cov_t, cross : (M, 3), (M, 3, 3) (positive definite), ...
    na, oa, Ta, FA : facets of A (Polytope.facets, trajrisk._ck3.topology): outward
        unit normals (Fa, 3), offsets (Fa,), tangent bases (Fa, 3, 2), polygons
        (Fa, V, 2) (V <= 16); nb, ob, Tb, FB the same for B
    tol : (M,) target absolute error; ps, pse, pt, pte : (M,) the marginal
        masses and their error bounds; rmax : (M,) the largest canonical
        correlation (< 1), for the mesh

    Returns
    -------
    p, err : ndarray, shape (M,)
    """
    cdef Py_ssize_t M = mean_s.shape[0], n
    cdef int Fa = na.shape[0], Fb = nb.shape[0], VA = FA.shape[1], VB = FB.shape[1], f, g, i, j, k, np_, nlive, D, lev
    out_p = np.zeros(M)
    out_e = np.zeros(M)
    cdef double[::1] P = out_p
    cdef double[::1] E = out_e
    cdef FacetPair* pairs = <FacetPair*> malloc(Fa * Fb * sizeof(FacetPair))
    cdef double* bound = <double*> malloc(Fa * Fb * sizeof(double))
    cdef int* order = <int*> malloc(Fa * Fb * sizeof(int))
    cdef double* ilo = <double*> malloc(4096 * sizeof(double))
    cdef double* ihi = <double*> malloc(4096 * sizeof(double))
    cdef double* itg = <double*> malloc(4096 * sizeof(double))
    cdef int* ilev = <int*> malloc(4096 * sizeof(int))
    # the first intervals of one item: (facet pair, lo, hi, value, estimate, other errors)
    cdef int nmax = Fa * Fb * DMAX
    cdef int* mi = <int*> malloc(nmax * sizeof(int))
    cdef double* mlo = <double*> malloc(5 * nmax * sizeof(double))
    cdef double* mhi = mlo + nmax
    cdef double* mv = mhi + nmax
    cdef double* me = mv + nmax
    cdef double* mie = me + nmax
    cdef PairWork w
    cdef FacetPair* q
    cdef double v1, v2, c, A1, B1, Qm, acc, budget, target, vk, est, ie, itol, x, lo, hi, mid
    cdef double Sa[3]
    cdef double Sb[3]
    cdef double Cb[3]
    cdef double Ctb[3]
    cdef int top, cnt, nI
    cdef double tot
    work_init(&w)
    with nogil:
        for n in range(M):
            P[n] = ps[n] * pt[n]
            E[n] = pse[n] * pt[n] + pte[n] * ps[n] + pse[n] * pte[n] + 4.0 * EPS
            np_ = 0
            for f in range(Fa):
                for i in range(3):
                    Sa[i] = cov_s[n, i, 0] * na[f, 0] + cov_s[n, i, 1] * na[f, 1] + cov_s[n, i, 2] * na[f, 2]
                v1 = na[f, 0] * Sa[0] + na[f, 1] * Sa[1] + na[f, 2] * Sa[2]
                for g in range(Fb):
                    for i in range(3):
                        Sb[i] = cov_t[n, i, 0] * nb[g, 0] + cov_t[n, i, 1] * nb[g, 1] + cov_t[n, i, 2] * nb[g, 2]
                        Cb[i] = cross[n, i, 0] * nb[g, 0] + cross[n, i, 1] * nb[g, 1] + cross[n, i, 2] * nb[g, 2]
                        Ctb[i] = cross[n, 0, i] * na[f, 0] + cross[n, 1, i] * na[f, 1] + cross[n, 2, i] * na[f, 2]
                    v2 = nb[g, 0] * Sb[0] + nb[g, 1] * Sb[1] + nb[g, 2] * Sb[2]
                    c = na[f, 0] * Cb[0] + na[f, 1] * Cb[1] + na[f, 2] * Cb[2]
                    if c == 0.0:
                        continue
                    q = &pairs[np_]
                    q.f = f
                    q.g = g
                    q.v1 = v1
                    q.v2 = v2
                    q.c = c
                    q.dy0 = oa[f] - (na[f, 0] * mean_s[n, 0] + na[f, 1] * mean_s[n, 1] + na[f, 2] * mean_s[n, 2])
                    q.dy1 = ob[g] - (nb[g, 0] * mean_t[n, 0] + nb[g, 1] * mean_t[n, 1] + nb[g, 2] * mean_t[n, 2])
                    A1 = q.dy0 / sqrt(v1)
                    B1 = q.dy1 / sqrt(v2)
                    Qm = _min_quadratic(A1, B1, c / sqrt(v1 * v2))
                    bound[np_] = fabs(c) * exp(-0.5 * Qm) / (2.0 * M_PI * sqrt(fmax(v1 * v2 - c * c, 1e-300)))
                    for i in range(2):
                        q.mw[i] = Ta[f, 0, i] * mean_s[n, 0] + Ta[f, 1, i] * mean_s[n, 1] + Ta[f, 2, i] * mean_s[n, 2]
                        q.mw[2 + i] = Tb[g, 0, i] * mean_t[n, 0] + Tb[g, 1, i] * mean_t[n, 1] + Tb[g, 2, i] * mean_t[n, 2]
                        q.wys1[i] = Ta[f, 0, i] * Sa[0] + Ta[f, 1, i] * Sa[1] + Ta[f, 2, i] * Sa[2]
                        q.wys2[i] = Ta[f, 0, i] * Cb[0] + Ta[f, 1, i] * Cb[1] + Ta[f, 2, i] * Cb[2]
                        q.wyt1[i] = Tb[g, 0, i] * Ctb[0] + Tb[g, 1, i] * Ctb[1] + Tb[g, 2, i] * Ctb[2]
                        q.wyt2[i] = Tb[g, 0, i] * Sb[0] + Tb[g, 1, i] * Sb[1] + Tb[g, 2, i] * Sb[2]
                        for j in range(2):
                            x = 0.0
                            for k in range(3):
                                x += Ta[f, k, i] * (cov_s[n, k, 0] * Ta[f, 0, j] + cov_s[n, k, 1] * Ta[f, 1, j] + cov_s[n, k, 2] * Ta[f, 2, j])
                            q.wss[2 * i + j] = x
                            x = 0.0
                            for k in range(3):
                                x += Tb[g, k, i] * (cov_t[n, k, 0] * Tb[g, 0, j] + cov_t[n, k, 1] * Tb[g, 1, j] + cov_t[n, k, 2] * Tb[g, 2, j])
                            q.wtt[2 * i + j] = x
                            x = 0.0
                            for k in range(3):
                                x += Ta[f, k, i] * (cross[n, k, 0] * Tb[g, 0, j] + cross[n, k, 1] * Tb[g, 1, j] + cross[n, k, 2] * Tb[g, 2, j])
                            q.wst[2 * i + j] = x
                    np_ += 1
            # greedy screening: the smallest bounds while their sum stays <= SCREEN_FRAC tol
            for i in range(np_):
                order[i] = i
            sort_by(bound, order, np_)
            acc = 0.0
            nlive = np_
            for i in range(np_):
                if acc + bound[order[i]] <= SCREEN_FRAC * tol[n]:
                    acc += bound[order[i]]
                    nlive -= 1
                else:
                    break
            E[n] += acc
            if nlive == 0:
                continue
            # the quadrature's share of tol, with what the screening left of its own (as in 2D)
            budget = TARGET_FRAC * tol[n] + (SCREEN_FRAC * tol[n] - acc)
            D = <int> fmin(fmax(ceil(log2(1.0 / (1.0 - rmax[n])) / GRADE), 1.0), <double> DMAX)
            # the mesh in theta: the breaks lam = 1 - 2^(-GRADE k) mapped by theta = asin(lam r_fg)
            # the inner pair masses' part: INNER_FRAC tol, in proportion to the
            # intervals' targets (which sum to the budget) and over each
            # interval's 15 nodes in equal parts, by the node's weight
            itol = INNER_FRAC * tol[n] / budget
            # the graded mesh of every live facet pair, each interval's target
            # its equal part of the budget
            target = budget / (nlive * D)
            nI = 0
            tot = 0.0
            for i in range(np_ - nlive, np_):
                q = &pairs[order[i]]
                x = fabs(q.c) / sqrt(q.v1 * q.v2)
                for k in range(D):
                    lo = 0.0 if k == 0 else asin(x * (1.0 - 2.0 ** (-GRADE * k)))
                    hi = asin(x) if k == D - 1 else asin(x * (1.0 - 2.0 ** (-GRADE * (k + 1))))
                    interval(q, lo, hi, target, itol, &FA[q.f, 0, 0], VA, &FB[q.g, 0, 0], VB, &w, &vk, &est, &ie)
                    mi[nI] = order[i]
                    mlo[nI] = lo
                    mhi[nI] = hi
                    mv[nI] = vk
                    me[nI] = est
                    mie[nI] = ie
                    tot += est
                    nI += 1
            # all accepted when their estimates fit in the budget together
            # (global acceptance, as in QUADPACK's qag and the 2D kernel), else
            # those meeting their own target; the others are bisected while
            # their halves miss theirs
            for j in range(nI):
                if tot <= budget or me[j] <= target:
                    P[n] += mv[j]
                    E[n] += me[j] + mie[j]
                    continue
                q = &pairs[mi[j]]
                mid = 0.5 * (mlo[j] + mhi[j])
                ilo[0] = mlo[j]
                ihi[0] = mid
                ilo[1] = mid
                ihi[1] = mhi[j]
                itg[0] = itg[1] = 0.5 * target
                ilev[0] = ilev[1] = 1
                top = 2
                while top > 0:
                    top -= 1
                    lo = ilo[top]
                    hi = ihi[top]
                    lev = ilev[top]
                    interval(q, lo, hi, itg[top], itol, &FA[q.f, 0, 0], VA, &FB[q.g, 0, 0], VB, &w, &vk, &est, &ie)
                    if est <= itg[top] or lev >= LEVELS or top >= 4094:
                        P[n] += vk
                        E[n] += est + ie
                    else:
                        mid = 0.5 * (lo + hi)
                        ilo[top] = lo
                        ihi[top] = mid
                        ilo[top + 1] = mid
                        ihi[top + 1] = hi
                        itg[top + 1] = itg[top] = 0.5 * itg[top]
                        ilev[top] = ilev[top + 1] = lev + 1
                        top += 2
    work_free(&w)
    free(pairs)
    free(bound)
    free(order)
    free(ilo)
    free(ihi)
    free(itg)
    free(ilev)
    free(mi)
    free(mlo)
    return np.clip(out_p, 0.0, 1.0), out_e
