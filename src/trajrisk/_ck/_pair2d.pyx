# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True, initializedcheck=False
"""The compiled 2D pair mass P(z in A, K z + u in B) for z, u ~ N(0, I_2):
per polygon pair, the method that costs least for its correlation and
tolerance, with the error semantics of the numpy reference
tests/oracles/plackett_numpy.py (|value - truth| <= err):

* ``_mehler2d``: Mehler's series (weak correlation, certified);
* ``_plackett2d``: Plackett's identity (everything else; rigorous parts
  plus an a-posteriori Gauss-Kronrod estimate);
* ``_screen2d``: before either, on the pairs that would cost more than
  they do, two rigorous upper bounds (:c:func:`pair_mass_screened`).

``_work2d`` holds the scratch memory. The Python entry points are in
:mod:`trajrisk._ck`; the C-level ones are declared in ``_pair2d.pxd``.
"""

from trajrisk._ck._mehler2d cimport NMAX, mehler_need, mehler_pair
from trajrisk._ck._plackett2d cimport plackett_pair
from trajrisk._ck._screen2d cimport halfplane_bvn, product_bound
from trajrisk._ck._work2d cimport PairWork, work_free, work_init

from trajrisk._ck._work2d import check_pairs

cdef int MEHLER_N = 24  # the largest order Mehler may need (a priori): about where Plackett gets cheaper
cdef int HP_FROM = 6    # Mehler pairs asking for fewer orders cost less than the screens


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
    cdef double need = mehler_need(K, tol, ps, pse, pt, pte)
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
    if not mehler_need(K, tol, ps, pse, pt, pte) < HP_FROM:
        # the cheap bound first, then the bivariate one
        b = product_bound(zs, VA, wt, VB, K, ps + pse, pt + pte)
        if b <= 2.0 * tol:
            val[0] = 0.5 * b  # P in [0, b]
            err[0] = 0.5 * b
            return 1
        b = halfplane_bvn(zs, VA, wt, VB, K, &berr)
        if b >= 0.0 and 0.5 * b + berr <= tol:
            val[0] = 0.5 * b  # P in [0, b + berr]
            err[0] = 0.5 * b + berr
            return 1
    return pair_mass_2d(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, w, val, err)


# ------------------------------------------------------------ Python level
def _batch(int method, zs, wt, K, tol, marginals, int nmax=NMAX):
    """Loop over the N pairs: method 0 = pair_mass_2d, 1 = plackett_pair,
    2 = mehler_pair (nmax orders), 3 = pair_mass_screened. Returns (val,
    err, flag) arrays."""
    import numpy as np

    zs, wt, K, tol, (ps, pse, pt, pte) = check_pairs(zs, wt, K, tol, marginals)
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
