"""Standard normal mass of a convex 3D polytope by a double fan (C level).

With z ~ N(0, I_3) and the polytope P with facets f (outward unit normal
n_f, signed distance h_f = max over P of n_f . z, > 0 when the origin is on
the inner side), the cones from the origin over the facets give, pointwise
for the indicator (the 3D analogue of the 2D Owen's T fan, docs/design.md 4.1 and 4.3),

    P(z in P) = W - sum_f sign(h_f) B_f,

W = 1 (origin inside), 0 (outside), the normalized solid angle (on the
boundary), and B_f the mass of the cone over facet F_f beyond its plane.
Inside the plane the same fan around the foot p0 = h_f n_f gives

    B_f = W_F Phi(-|h|) - sum_e sign(a_e) E(|h|, |a_e|, t1 / |a_e|, t2 / |a_e|),

a_e the in-plane signed distance from p0 to the line of edge e (> 0 when p0
is on its inner side), t1 < t2 the tangential coordinates of its ends from
the foot of p0 on that line, and, in a frame where the facet normal is X1 and
the edge's in-plane normal X2,

    E(h, a, c1, c2) = P(X1 >= h, X2 >= (a / h) X1, c1 X2 <= X3 <= c2 X2)
                    = int_a^inf phi(y) [Phi(h y / a) - Phi(h)] [Phi(c2 y) - Phi(c1 y)] dy

(given X2 = y: X1 in [h, h y / a] and X3 in [c1 y, c2 y]). The integrand is
a product of normal probabilities, each taken from the tail it lies in, and
positive: E keeps relative accuracy far in the tail. It is integrated by
Gauss-Kronrod (7, 15) on panels growing geometrically from y = a (the first
one as wide as the finest scale of the integrand: the rise of the first
factor, over a / (h max(h, 1)), the variation of the second, over
1 / (|c| max(|c| a, 1)), and the decay of phi(y) Phi(c y)), bisected until
QUADPACK's estimate is below 1e-15 of the panel's value (or the floor), and
stopped where the rigorous tail bound Phi(-h) Phi(-Y) sup_{y >= Y} [...]
is negligible. Pieces with a rigorous bound below ``skip`` are not
integrated: B_f <= Phi(-|h|), E <= Phi(-h) Phi(-a) sup_{y >= a} [...].
The 2D facet masses (for the Hermite moments) are the same fan one
dimension down: the first factor is 1.
"""

from libc.math cimport sqrt, fabs, atan2, fmax, fmin, M_PI, INFINITY

import numpy as np

from trajrisk._ck._dd cimport DD, dd, dd_add, dd_div, dd_mul, dd_sqrt, dd_sub, two_prod, two_sum
from ._special cimport phi, phic, phi_diff, gk15

cdef double EPS = 2.220446049250313e-16
cdef double RTOL = 1e-15  # relative accuracy asked of each panel
cdef int MAX_PANELS = 80
cdef double GROW = 2.0  # width ratio of consecutive panels

ctypedef struct EdgeData:
    double h       # facet distance (> 0), or < 0 for the 2D form (first factor 1)
    double ha      # h / a
    double c1
    double c2
    double ph      # Phi(-h)


cdef double _edge_f(double y, void* data, double* mag) noexcept nogil:
    cdef EdgeData* d = <EdgeData*> data
    cdef double ma = 1.0, mb, A = 1.0, B
    if d.h > 0.0:
        # Phi(h y / a) - Phi(h) = Phi(-h) - Phi(-h y / a), h > 0, y >= a
        ma = d.ph
        A = d.ph - phic(d.ha * y)
    B = phi_diff(d.c1 * y, d.c2 * y, &mb)
    cdef double p = phi(y)
    mag[0] = p * ma * mb
    return p * A * B


cdef inline double _bsup(double c1, double c2, double y) noexcept nogil:
    """sup over y' >= y of Phi(c2 y') - Phi(c1 y') (c1 < c2, y > 0)."""
    if c1 >= 0.0:
        return phic(c1 * y)
    if c2 <= 0.0:
        return phic(-c2 * y)
    return 1.0


cdef double _integrate_panel(EdgeData* d, double lo, double hi, double ref, double floor, double* err, double* mag) noexcept nogil:
    """Adaptive bisection of one panel until each piece's estimate meets
    max(RTOL max(|K|, ref), floor / 2^depth, 2 eps m), ref the integral over
    the panels before, m the integral of the factors' magnitudes (depth at
    most 30: past that the piece is kept with its estimate). The last is
    the rounding of the factors' differences, which bisection cannot lower:
    with the mean within 1e-13 to 1e-8 of a facet's plane the first factor
    Phi(-h) - Phi(-h y / a) is a difference of two numbers near 1/2 that
    keeps only its last digits, and every piece was bisected to depth 30
    (28 s for one mass); the error counts 50 eps m for it (edge_mass)."""
    cdef double slo[48]
    cdef double shi[48]
    cdef int dep[48]
    cdef int top
    cdef double k, e, m, total = 0.0, a, b, mid
    slo[0] = lo
    shi[0] = hi
    dep[0] = 0
    top = 1
    err[0] = 0.0
    mag[0] = 0.0
    while top > 0:
        top -= 1
        a = slo[top]
        b = shi[top]
        gk15(_edge_f, <void*> d, a, b, &k, &e, &m)
        if e <= fmax(fmax(RTOL * fmax(fabs(k), ref), floor / (1 << dep[top])), 2.0 * EPS * m) or dep[top] >= 30:
            total += k
            err[0] += e
            mag[0] += m
        else:
            mid = 0.5 * (a + b)
            slo[top + 1] = a
            shi[top + 1] = mid
            slo[top] = mid
            shi[top] = b
            dep[top] += 1
            dep[top + 1] = dep[top]
            top += 2
    return total


cdef double edge_mass(double h, double a, double c1, double c2, double floor, double* err) noexcept nogil:
    """E(h, a, c1, c2) (module docstring) for h > 0, a > 0, c1 < c2; h < 0
    means the 2D form int_a^inf phi(y) [Phi(c2 y) - Phi(c1 y)] dy. ``err``
    gets the error estimate: QUADPACK's per panel, the rounding of the terms,
    and the rigorous tail bound."""
    cdef EdgeData d
    cdef double s, w, cmin, lo, hi, v, e, m, tail, tfac, sume = 0.0, summ = 0.0, total = 0.0
    cdef int k
    d.h = h
    d.ha = h / a if h > 0.0 else 0.0
    d.c1 = c1
    d.c2 = c2
    # the finest scale of the integrand near y = a
    w = 1.0
    if h > 0.0:
        w = fmin(w, a / (h * fmax(h, 1.0)))
    if c1 != 0.0:
        w = fmin(w, 1.0 / (fabs(c1) * fmax(fabs(c1) * a, 1.0)))
    if c2 != 0.0:
        w = fmin(w, 1.0 / (fabs(c2) * fmax(fabs(c2) * a, 1.0)))
    cmin = 0.0
    if c1 >= 0.0:
        cmin = c1
    elif c2 <= 0.0:
        cmin = -c2
    w = fmin(w, 1.0 / fmax(a * (1.0 + cmin * cmin), 1.0))
    w *= 0.5
    tfac = phic(h) if h > 0.0 else 1.0
    d.ph = tfac
    lo = a
    for k in range(MAX_PANELS):
        hi = lo + w
        v = _integrate_panel(&d, lo, hi, total, floor / 8.0, &e, &m)
        total += v
        sume += e
        summ += m
        lo = hi
        w *= GROW
        tail = tfac * phic(lo) * _bsup(c1, c2, lo)
        if tail <= 0.1 * fmax(RTOL * total, floor):
            break
    err[0] = sume + 50.0 * EPS * summ + tail
    return total


cdef double _tri_solid_angle(const double* a, const double* b, const double* c) noexcept nogil:
    """Signed solid angle of the triangle (a, b, c) seen from the origin
    (Van Oosterom and Strackee 1983, IEEE Trans. Biomed. Eng. 30)."""
    cdef double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    cdef double lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    cdef double lc = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    cdef double det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])
    cdef double ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    cdef double ac = a[0] * c[0] + a[1] * c[1] + a[2] * c[2]
    cdef double bc = b[0] * c[0] + b[1] * c[1] + b[2] * c[2]
    return 2.0 * atan2(det, la * lb * lc + ab * lc + ac * lb + bc * la)


cdef double std_polygon_mass_inplane(const double* W, const double* n, double h, int beyond, int k0, int k1,
                                     const int* fvert, double skip, double* err) noexcept nogil:
    """The facet fvert[k0:k1] (ccw about its outward unit normal n, in the
    plane n . z = h): with ``beyond`` its cone mass B_f (module docstring),
    else its mass under the standard 2D normal of the plane centred at the
    foot h n of the origin (the 2D fan). ``err`` gets the error estimate."""
    cdef int k, i, j, nv = k1 - k0, out = 0, bnd = 0
    cdef double tx, ty, tz, ln, mx, my, mz, ae, t1, t2, aa, total = 0.0, e, bound, ang = 0.0, px, py, pz, qx, qy, qz, cx, cy, cz
    cdef double hf = fabs(h), tf, sg, mag = 0.0
    err[0] = 0.0
    tf = phic(hf) if beyond else 1.0
    for k in range(nv):
        i = fvert[k0 + k]
        j = fvert[k0 + (k + 1) % nv]
        tx = W[3 * j] - W[3 * i]
        ty = W[3 * j + 1] - W[3 * i + 1]
        tz = W[3 * j + 2] - W[3 * i + 2]
        ln = sqrt(tx * tx + ty * ty + tz * tz)
        if ln == 0.0:
            continue
        tx /= ln
        ty /= ln
        tz /= ln
        # outward in-plane normal tau x n
        mx = ty * n[2] - tz * n[1]
        my = tz * n[0] - tx * n[2]
        mz = tx * n[1] - ty * n[0]
        ae = mx * W[3 * i] + my * W[3 * i + 1] + mz * W[3 * i + 2]
        t1 = tx * W[3 * i] + ty * W[3 * i + 1] + tz * W[3 * i + 2]
        t2 = tx * W[3 * j] + ty * W[3 * j + 1] + tz * W[3 * j + 2]
        if ae < 0.0:
            out = 1
        elif ae == 0.0:
            bnd = 1
            continue
        else:
            # angle subtended at the foot (for W_F when the foot is on the boundary)
            px = W[3 * i] - h * n[0]
            py = W[3 * i + 1] - h * n[1]
            pz = W[3 * i + 2] - h * n[2]
            qx = W[3 * j] - h * n[0]
            qy = W[3 * j + 1] - h * n[1]
            qz = W[3 * j + 2] - h * n[2]
            cx = py * qz - pz * qy
            cy = pz * qx - px * qz
            cz = px * qy - py * qx
            ang += atan2(cx * n[0] + cy * n[1] + cz * n[2], px * qx + py * qy + pz * qz)
        aa = fabs(ae)
        sg = 1.0 if ae > 0.0 else -1.0
        # E <= Phi(-h) Phi(-a) sup [...]
        bound = tf * phic(aa) * _bsup(t1 / aa, t2 / aa, aa)
        if bound <= skip:
            err[0] += bound
            continue
        total -= sg * edge_mass(hf if beyond else -1.0, aa, t1 / aa, t2 / aa, skip, &e)
        err[0] += e
        mag += bound
    if not out:
        if bnd:
            total += tf * ang / (2.0 * M_PI)
        else:
            total += tf
        mag += tf
    err[0] += 8.0 * EPS * mag
    return total


cdef double std_polytope_mass(const double* W, const double* nrm, const double* hh, int F,
                              const int* fstart, const int* fvert, double skip, double* err) noexcept nogil:
    """P(z in P), z ~ N(0, I_3), P with whitened vertices W (V, 3) and
    facets f: outward unit normals nrm (F, 3), distances hh (F,), vertex
    lists fvert[fstart[f]:fstart[f + 1]] ccw about the normal. ``err`` gets
    the error estimate (module docstring)."""
    cdef int f, k, out = 0, bnd = 0
    cdef double total = 0.0, e, b, h, solid = 0.0, mag = 0.0, wmax = 0.0, dnear = 0.0
    err[0] = 0.0
    for f in range(F):
        h = hh[f]
        dnear = fmax(dnear, -h)
        if h < 0.0:
            out = 1
        elif h == 0.0:
            bnd = 1
            continue
        else:
            # solid angle of the facet (for W when the origin is on the boundary)
            for k in range(fstart[f] + 1, fstart[f + 1] - 1):
                solid += _tri_solid_angle(&W[3 * fvert[fstart[f]]], &W[3 * fvert[k]], &W[3 * fvert[k + 1]])
        if phic(fabs(h)) <= skip:
            err[0] += phic(fabs(h))
            continue
        b = std_polygon_mass_inplane(W, &nrm[3 * f], h, 1, fstart[f], fstart[f + 1], fvert, skip, &e)
        total -= (1.0 if h > 0.0 else -1.0) * b
        err[0] += e
        mag += fabs(b)
    if not out:
        total += solid / (4.0 * M_PI) if bnd else 1.0
        mag += 1.0
    # the whitened geometry is rounded at about eps |W|, and the mass moves
    # by about the distance to the polytope times that, relatively (measured:
    # 0.5 eps |W| d at d = 36, tests/test_ck3.py)
    for k in range(fstart[F]):
        wmax = fmax(wmax, fabs(W[3 * fvert[k]]) + fabs(W[3 * fvert[k] + 1]) + fabs(W[3 * fvert[k] + 2]))
    err[0] += 8.0 * EPS * mag + 2.0 * EPS * wmax * (1.0 + dnear) * fabs(total)
    return total


cdef int chol3(const double* S, double* L) noexcept nogil:
    """Lower Cholesky factor of a 3x3 matrix (row-major) in double-double
    (``_dd``): L[0:9] the high parts, L[9:18] the low ones; 0 if not
    positive definite. In double precision the Schur complements s22 -
    l21^2 and s33 - l31^2 - l32^2 lose digits in proportion to the
    condition number: boxes under near-singular maps (condition numbers
    1e6 to 1e13) had masses off by 50 times their error bound up to
    100% (tests/test_ck3.py); in double-double the whitened geometry is
    within a few ulps."""
    cdef DD l11, l21, l31, l22, l32, l33, d
    cdef int k
    if not S[0] > 0.0:
        return 0
    l11 = dd_sqrt(dd(S[0]))
    l21 = dd_div(dd(S[3]), l11)
    l31 = dd_div(dd(S[6]), l11)
    d = dd_sub(dd(S[4]), dd_mul(l21, l21))
    if not d.hi > 0.0:
        return 0
    l22 = dd_sqrt(d)
    l32 = dd_div(dd_sub(dd(S[7]), dd_mul(l31, l21)), l22)
    d = dd_sub(dd_sub(dd(S[8]), dd_mul(l31, l31)), dd_mul(l32, l32))
    if not d.hi > 0.0:
        return 0
    l33 = dd_sqrt(d)
    for k in range(18):
        L[k] = 0.0
    L[0], L[9] = l11.hi, l11.lo
    L[3], L[12] = l21.hi, l21.lo
    L[4], L[13] = l22.hi, l22.lo
    L[6], L[15] = l31.hi, l31.lo
    L[7], L[16] = l32.hi, l32.lo
    L[8], L[17] = l33.hi, l33.lo
    return 1


cdef inline DD _l(const double* L, int k) noexcept nogil:
    cdef DD r
    r.hi = L[k]
    r.lo = L[9 + k]
    return r


cdef void whiten3(const double* L, const double* m, const double* x, double* z) noexcept nogil:
    """z = L^-1 (x - m) by forward substitution in double-double (L from
    :c:func:`chol3`), rounded once: within an ulp of |z| or so, however
    ill-conditioned L."""
    cdef DD z0, z1, z2
    z0 = dd_div(two_sum(x[0], -m[0]), _l(L, 0))
    z1 = dd_div(dd_sub(two_sum(x[1], -m[1]), dd_mul(_l(L, 3), z0)), _l(L, 4))
    z2 = dd_div(dd_sub(dd_sub(two_sum(x[2], -m[2]), dd_mul(_l(L, 6), z0)), dd_mul(_l(L, 7), z1)), _l(L, 8))
    z[0] = z0.hi + z0.lo
    z[1] = z1.hi + z1.lo
    z[2] = z2.hi + z2.lo


cdef void whitened_facets(const double* L, const double* m, const double* A, const double* b, int F,
                          double* nrm, double* hh, double* lnorm) noexcept nogil:
    """Outward unit normals and signed distances of {A x >= b} in z = L^-1 (x - m):
    A x >= b  <=>  (L^T a) . z >= b - a . m (in double-double, L from :c:func:`chol3`);
    lnorm (unless NULL) gets |L^T a| (a distance along a in x over it is one in z)."""
    cdef int f
    cdef DD u0, u1, u2, ln, am
    for f in range(F):
        u0 = dd_add(dd_add(dd_mul(_l(L, 0), dd(A[3 * f])), dd_mul(_l(L, 3), dd(A[3 * f + 1]))),
                    dd_mul(_l(L, 6), dd(A[3 * f + 2])))
        u1 = dd_add(dd_mul(_l(L, 4), dd(A[3 * f + 1])), dd_mul(_l(L, 7), dd(A[3 * f + 2])))
        u2 = dd_mul(_l(L, 8), dd(A[3 * f + 2]))
        ln = dd_sqrt(dd_add(dd_add(dd_mul(u0, u0), dd_mul(u1, u1)), dd_mul(u2, u2)))
        nrm[3 * f] = -dd_div(u0, ln).hi
        nrm[3 * f + 1] = -dd_div(u1, ln).hi
        nrm[3 * f + 2] = -dd_div(u2, ln).hi
        am = dd_add(dd_add(dd_add(two_prod(A[3 * f], m[0]), two_prod(A[3 * f + 1], m[1])), two_prod(A[3 * f + 2], m[2])),
                    dd(-b[f]))
        hh[f] = dd_div(am, ln).hi
        if lnorm != NULL:
            lnorm[f] = ln.hi


def mass3_batch(const double[:, ::1] mean, const double[:, :, ::1] cov, const double[:, ::1] verts,
                const double[:, ::1] A, const double[::1] b, const int[::1] fstart, const int[::1] fvert,
                double skip, const double[::1] slack):
    """P(x in polytope) for x ~ N(mean[i], cov[i]), positive definite covariances.

    Parameters
    ----------
    mean : (N, 3); cov : (N, 3, 3), positive definite
    verts : (V, 3); A : (F, 3) inward unit normals; b : (F,)
    fstart : (F + 1,) int32; fvert : int32, the vertices of facet f,
        ``fvert[fstart[f]:fstart[f + 1]]``, counter-clockwise about its outward normal
    skip : float
        Pieces whose rigorous bound is at most this are not integrated
        (the bound goes into the error).
    slack : (F,)
        How far facet f's plane may lie from the polytope's vertices, along
        its unit normal in x (their rounding, ``trajrisk._ck3.facet_slack``):
        d_f = slack_f / |L^T a_f| in z. The points within d_f of the facet
        lie in the slab |n_f . z - h_f| <= d_f and (the polytope being at a
        distance D >= max_f -h_f from the origin) at |z| >= D - d_f: their
        mass is at most 2 d_f phi(max(D, |h_f|) - d_f), added to err (the
        boundary moves by no more, to first order). The whitening itself is
        in double-double (:c:func:`chol3`): its rounding is that of a
        well-conditioned one, counted in :c:func:`std_polytope_mass`.

    Returns
    -------
    p, err : ndarray, shape (N,)
        err is the estimate of the module docstring; p is NaN where a
        covariance is not positive definite.
    """
    cdef Py_ssize_t N = mean.shape[0], V = verts.shape[0], F = A.shape[0], i, v
    p_arr = np.empty(N)
    e_arr = np.empty(N)
    cdef double[::1] p = p_arr
    cdef double[::1] e = e_arr
    cdef double[:, ::1] W = np.empty((V, 3))
    cdef double[:, ::1] nrm = np.empty((F, 3))
    cdef double[::1] hh = np.empty(F)
    cdef double[::1] ln = np.empty(F)
    cdef double L[18]
    cdef double er, dist, d
    cdef Py_ssize_t f
    if slack.shape[0] != F:
        raise ValueError(f"slack: expected shape ({F},), got ({slack.shape[0]},)")
    with nogil:
        for i in range(N):
            if not chol3(&cov[i, 0, 0], L):
                p[i] = e[i] = 0.0 / 0.0
                continue
            for v in range(V):
                whiten3(L, &mean[i, 0], &verts[v, 0], &W[v, 0])
            whitened_facets(L, &mean[i, 0], &A[0, 0], &b[0], <int> F, &nrm[0, 0], &hh[0], &ln[0])
            p[i] = std_polytope_mass(&W[0, 0], &nrm[0, 0], &hh[0], <int> F, &fstart[0], &fvert[0], skip, &er)
            dist = 0.0  # a lower bound of the polytope's distance from the origin
            for f in range(F):
                dist = fmax(dist, -hh[f])
            for f in range(F):
                if slack[f] > 0.0:
                    d = slack[f] / ln[f]
                    er += 2.0 * d * phi(fmax(fmax(dist, fabs(hh[f])) - d, 0.0))
            e[i] = er
    return p_arr, e_arr
