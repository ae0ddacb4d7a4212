# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The standard bivariate normal mass of a convex polygon to absolute
accuracy (compiled): the fan of Owen's T terms about the origin (Owen
1956), on the T function of ``_bvn2d``. The inner masses of the triple
probabilities (:mod:`trajrisk.gaussian._triple2d`)."""

from libc.math cimport atan2, fabs, fmax, fmin, hypot

from trajrisk._ck._bvn2d cimport Q, owens_t_core

cdef double TWO_PI = 6.283185307179586
cdef double EPS = 2.220446049250313e-16
cdef double INV_SQRT_TWO_PI = 0.3989422804014327
cdef double SNAP_ULPS = 4.0  # as trajrisk.gaussian._polygon.SNAP_ULPS

cdef double H_SKIP = 9.0  # an edge farther from the origin contributes at most 2 Q(9) = 2.3e-19


cdef inline double _sgn(double x) noexcept nogil:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


cdef inline double _fan_term(double hn, double t, double ph) noexcept nogil:
    """sign(t) T(hn, |t| / hn) for hn > 0 with |a| <= 1 throughout:
    T(h, a) = (Q(h) + Q(a h)) / 2 - Q(h) Q(a h) - T(a h, 1 / a) for a > 1;
    ph = Q(hn)."""
    cdef double at = fabs(t), pt
    if at == 0.0:
        return 0.0
    if at <= hn:
        return _sgn(t) * owens_t_core(hn, at / hn, at)
    pt = Q(at)
    return _sgn(t) * (0.5 * (ph + pt) - ph * pt - owens_t_core(at, hn / at, hn))


cdef double std_polygon_mass_abs(const double* w, int V, double hskip, double* err) noexcept nogil:
    """P(X in P), X ~ N(0, I_2), for a ccw convex polygon P (V, 2) (padded by
    repeating a vertex), to absolute accuracy: the fan of Owen's T terms
    about the origin (Owen 1956), T(h, t2/h) - T(h, t1/h) per edge at
    distance h, edges beyond hskip (at most H_SKIP) bounded by 2 Q(hskip)
    each; W = 1 inside, 0 outside, the
    angle / (2 pi) with the origin on the boundary. The compiled form of
    tests/oracles/cell_pairs.py's numpy function, branch for branch."""
    cdef int i, j, nvalid = 0, skipped = 0
    cdef bint strict_in = True, outside = False
    cdef double ex, ey, L, tx, ty, h, hn, t1, t2, ph, terms = 0.0, ang = 0.0, W, p, rho, d, snapped = 0.0
    for i in range(V):
        j = i + 1 if i + 1 < V else 0
        ex = w[2 * j] - w[2 * i]
        ey = w[2 * j + 1] - w[2 * i + 1]
        L = hypot(ex, ey)
        if not L > 0.0:
            continue
        nvalid += 1
        tx = ex / L
        ty = ey / L
        h = w[2 * i] * ty - w[2 * i + 1] * tx
        # a line through the origin within the rounding of h: through it
        # (trajrisk.gaussian._polygon.std_polygon_mass, SNAP_ULPS)
        rho = fmax(hypot(w[2 * i], w[2 * i + 1]), hypot(w[2 * j], w[2 * j + 1]))
        if h != 0.0 and fabs(h) <= SNAP_ULPS * EPS * rho:
            h = 0.0
            # its band: 2 d phi(0) (Phi(t2 + d) - Phi(t1 - d)), d = 2 SNAP_ULPS eps rho
            d = 2.0 * SNAP_ULPS * EPS * rho
            t1 = w[2 * i] * tx + w[2 * i + 1] * ty - d
            t2 = w[2 * j] * tx + w[2 * j + 1] * ty + d
            if t1 > 0.0:
                ph = Q(t1) - Q(t2)
            else:
                ph = (1.0 - Q(t2)) - Q(-t1)
            snapped += 2.0 * d * INV_SQRT_TWO_PI * fmin(ph * (1.0 + 8.0 * EPS), 1.0)
        if not h > 0.0:
            strict_in = False
        if h < 0.0:
            outside = True
        if h == 0.0:
            continue
        ang += atan2(w[2 * i] * w[2 * j + 1] - w[2 * i + 1] * w[2 * j], w[2 * i] * w[2 * j] + w[2 * i + 1] * w[2 * j + 1])
        hn = fabs(h)
        if hn > hskip:
            skipped += 1
            continue
        t1 = w[2 * i] * tx + w[2 * i + 1] * ty
        t2 = w[2 * j] * tx + w[2 * j + 1] * ty
        ph = Q(hn)
        terms += _sgn(h) * (_fan_term(hn, t2, ph) - _fan_term(hn, t1, ph))
    strict_in = strict_in and nvalid > 0
    if strict_in:
        W = 1.0
    elif outside:
        W = 0.0
    else:
        W = ang / TWO_PI
    p = W - terms
    err[0] = 1e-15 + 64.0 * EPS + 2.0 * Q(hskip) * skipped + snapped
    return 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)


def std_polygon_masses(w, accuracy=0.0):
    """:c:func:`std_polygon_mass_abs` for N polygons w (N, V, 2): (p, err),
    two arrays (N,). Edges are bounded, not integrated, where their bound
    2 Q(h) is at most ``accuracy`` (float or (N,); and always beyond
    distance 9, 2 Q(9) = 2.3e-19)."""
    import numpy as np
    from scipy.special import ndtri

    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] != 2:
        raise ValueError(f"w: expected shape (N, V, 2), got {w.shape}")
    cdef Py_ssize_t N = w.shape[0], n
    cdef int V = w.shape[1]
    acc = np.broadcast_to(np.asarray(accuracy, dtype=np.float64), (N,))
    with np.errstate(divide="ignore"):
        hs = np.ascontiguousarray(np.minimum(np.where(acc > 0, -ndtri(0.5 * acc), np.inf), H_SKIP))
    p = np.empty(N)
    e = np.empty(N)
    cdef double[::1] P = p
    cdef double[::1] E = e
    cdef const double[::1] HS = hs
    cdef const double[:, :, ::1] Wv = w
    if N == 0 or V == 0:
        p[:] = 0.0
        e[:] = 1e-15
        return p, e
    with nogil:
        for n in range(N):
            P[n] = std_polygon_mass_abs(&Wv[n, 0, 0], V, HS[n], &E[n])
    return p, e
