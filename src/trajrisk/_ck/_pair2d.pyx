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

from libc.stdlib cimport free, malloc

from trajrisk._ck._kibble2d cimport kibble_pair
from trajrisk._ck._mehler2d cimport NMAX, mehler_need, mehler_pair, series_need
from trajrisk._ck._plackett2d cimport plackett_pair
from trajrisk._ck._screen2d cimport halfplane_bvn, product_bound
from trajrisk._ck._work2d cimport PairWork, work_free, work_init

from trajrisk._ck._work2d import check_pairs, kernel_target

cdef int MEHLER_N = 24  # the largest order Mehler may need (a priori): about where Plackett gets cheaper
cdef int HP_FROM = 6    # Mehler pairs asking for fewer orders cost less than the screens
# the series on shared tables (_kibble2d): up to KIBBLE_N orders a priori and
# r1 <= KIBBLE_R1 (cheaper than Plackett's identity there, in general frames
# too; beyond, most pairs would need more orders than NMAX); the screens from
# KIBBLE_HP orders on
cdef int KIBBLE_N = 62
cdef double KIBBLE_R1 = 0.72
cdef int KIBBLE_HP = 12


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


cdef inline int _screens(const double* zs, int VA, const double* wt, int VB, const double* K, double tol,
                         double ps, double pse, double pt, double pte, double* val, double* err) noexcept nogil:
    """The two screens of :c:func:`pair_mass_screened`: 1 (val, err set)
    where one answers, else 0."""
    cdef double b, berr = 0.0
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
    return 0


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
    if not mehler_need(K, tol, ps, pse, pt, pte) < HP_FROM and _screens(zs, VA, wt, VB, K, tol, ps, pse, pt, pte,
                                                                         val, err):
        return 1
    return pair_mass_2d(zs, VA, wt, VB, K, tol, ps, pse, pt, pte, w, val, err)


cdef inline int _order(double need) noexcept nogil:
    """The orders a pair asks its tables for on the shared-table series:
    its a-priori order plus 2 (room for the rounding), at most NMAX."""
    cdef int o = <int> need + 2
    return o if o < NMAX else NMAX


# ------------------------------------------------------------ the batch loop
cdef extern from *:
    """
    #if defined(_MSC_VER)
    #include <intrin.h>
    static Py_ssize_t trajrisk_fetch_add(Py_ssize_t* p, Py_ssize_t v) { return (Py_ssize_t) _InterlockedExchangeAdd64((volatile long long*) p, (long long) v); }
    #else
    static inline Py_ssize_t trajrisk_fetch_add(Py_ssize_t* p, Py_ssize_t v) { return __atomic_fetch_add(p, v, __ATOMIC_RELAXED); }
    #endif
    """
    Py_ssize_t fetch_add "trajrisk_fetch_add" (Py_ssize_t* p, Py_ssize_t v) noexcept nogil

# pairs a thread takes at a time from the shared counter (a pair costs 1 to 100 us)
cdef Py_ssize_t GRAB = 4


cdef struct Batch:
    # the inputs and outputs of one batch (the arrays kept alive by its BatchRun)
    int method, nmax, VA, VB, tab
    Py_ssize_t N
    const double* Z
    const double* Wt
    const double* KK
    const double* T
    const double* PS
    const double* PSE
    const double* PT
    const double* PTE
    const double* CC
    const double* TB
    const Py_ssize_t* OF
    const Py_ssize_t* IA
    const Py_ssize_t* IB
    double* vv
    double* ee
    signed char* ff
    Py_ssize_t next   # the next pair no thread has taken (shared; atomic)
    int failed        # a thread ran out of memory (set once, read after the join)


cdef void _pair(Batch* b, Py_ssize_t n, PairWork* w, double* M0, int* r) noexcept nogil:
    """Pair n of the batch by its method (see :func:`_batch`); r[0] as the
    kernels return (< 0: out of memory)."""
    cdef const double* z = b.Z + n * 2 * b.VA
    cdef const double* wt = b.Wt + n * 2 * b.VB
    cdef const double* K = b.KK + 4 * n
    cdef double tol = b.T[n], ps = b.PS[n], pse = b.PSE[n], pt = b.PT[n], pte = b.PTE[n], need
    if b.method == 0:
        r[0] = pair_mass_2d(z, b.VA, wt, b.VB, K, tol, ps, pse, pt, pte, w, &b.vv[n], &b.ee[n])
    elif b.method == 1:
        r[0] = plackett_pair(z, b.VA, wt, b.VB, K, tol, ps, pse, pt, pte, w, &b.vv[n], &b.ee[n])
    elif b.method == 2:
        r[0] = mehler_pair(z, b.VA, wt, b.VB, K, tol, ps, pse, pt, pte, b.nmax, w, &b.vv[n], &b.ee[n])
    else:
        if b.tab:
            need = series_need(K, tol, ps, pse, pt, pte, KIBBLE_R1)
            if 1.0 <= need <= KIBBLE_N and b.OF[b.IA[n]] >= 0 and b.OF[b.IB[n]] >= 0:
                if need >= KIBBLE_HP and _screens(z, b.VA, wt, b.VB, K, tol, ps, pse, pt, pte, &b.vv[n], &b.ee[n]):
                    r[0] = 1
                    return
                # at most the orders the pair asked its tables for, so that its
                # value does not depend on what the batch's other pairs asked
                if kibble_pair(&b.TB[b.OF[b.IA[n]]], &b.TB[b.OF[b.IB[n]]], b.CC + 4 * n, K, _order(need), tol,
                               ps, pse, pt, pte, M0, M0 + (NMAX + 1) * (NMAX + 1), &b.vv[n], &b.ee[n]):
                    r[0] = 1
                    return
        r[0] = pair_mass_screened(z, b.VA, wt, b.VB, K, tol, ps, pse, pt, pte, w, &b.vv[n], &b.ee[n])


cdef void _loop(Batch* b) noexcept nogil:
    """One thread's share of the batch: GRAB pairs at a time from the shared
    counter until none is left (so the threads finish together, however the
    pairs' costs vary), each pair with this thread's scratch memory."""
    cdef PairWork w
    cdef double* M0 = NULL
    cdef Py_ssize_t n0, n, n1
    cdef int r = 0
    if b.tab:
        M0 = <double*> malloc(2 * (NMAX + 1) * (NMAX + 1) * sizeof(double))
        if M0 == NULL:
            b.failed = 1
            return
    work_init(&w)
    while not b.failed:
        n0 = fetch_add(&b.next, GRAB)
        if n0 >= b.N:
            break
        n1 = n0 + GRAB if n0 + GRAB < b.N else b.N
        for n in range(n0, n1):
            _pair(b, n, &w, M0, &r)
            if r < 0:
                b.failed = 1
                break
            b.ff[n] = r
    work_free(&w)
    free(M0)


cdef class BatchRun:
    """A batch of pairs (:func:`prepare`): a :c:type:`Batch` and the arrays
    it points into. ``run()`` is one thread's share of it, without the GIL;
    any number of threads may call it at once. ``result()`` after they have
    all returned."""
    cdef Batch b
    cdef object keep
    cdef object out

    def run(self):
        with nogil:
            _loop(&self.b)

    def result(self):
        """(val, err, flag), arrays (N,); MemoryError if a thread ran out of memory."""
        if self.b.failed:
            raise MemoryError("pair kernel: out of memory")
        return self.out


# ------------------------------------------------------------ Python level
def _batch(int method, zs, wt, K, tol, marginals, int nmax=NMAX, frames=None):
    """:func:`prepare`'s batch, run in the calling thread: (val, err, flag)."""
    job = prepare(method, zs, wt, K, tol, marginals, nmax, frames)
    job.run()
    return job.result()


def prepare(int method, zs, wt, K, tol, marginals, int nmax=NMAX, frames=None):
    """A batch of N pairs to run (:class:`BatchRun`): method 0 = pair_mass_2d, 1 = plackett_pair,
    2 = mehler_pair (nmax orders), 3 = pair_mass_screened, the last with
    ``frames`` = (buf, off, ia, ib, C) after the series on shared tables
    where it takes the pair (KIBBLE_N, KIBBLE_R1; :c:func:`kibble_pair` on
    the tables of ``trajrisk._ck.moment_tables``, buf and off, ia, ib the
    pairs' tables, C (N, 2, 2) their frames' cross-covariances, the screens
    first from KIBBLE_HP orders on). The threads that call its ``run``
    take the pairs a few at a time from a shared counter; every value is
    computed as in one thread."""
    import numpy as np

    zs, wt, K, tol, (ps, pse, pt, pte) = check_pairs(zs, wt, K, tol, marginals)
    tol = kernel_target(tol, ps, pse, pt, pte)  # the whole error within tol, the marginals' part with it
    cdef Py_ssize_t N = zs.shape[0]
    cdef bint tab = frames is not None
    if tab:
        if method != 3:
            raise ValueError("frames: only with the screened kernel (method 3)")
        buf, offs, A, B, C = frames
        buf = np.ascontiguousarray(buf, dtype=np.float64)
        offs = np.ascontiguousarray(offs, dtype=np.intp)
        A = np.ascontiguousarray(A, dtype=np.intp)
        B = np.ascontiguousarray(B, dtype=np.intp)
        C = np.ascontiguousarray(C, dtype=np.float64)
        if C.shape != (N, 2, 2):
            raise ValueError(f"expected C (N, 2, 2) for N = {N}; got {C.shape}")
        _check_index(A, B, N, offs.shape[0])
        if offs.size and offs.max() >= buf.shape[0]:
            raise ValueError("tables: an offset beyond the buffer")
    else:
        buf, offs, A, C = np.zeros(1), np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp), np.zeros((1, 2, 2))
        B = A  # (not read)
    val = np.zeros(N)
    err = np.zeros(N)
    flag = np.zeros(N, dtype=np.int8)
    cdef BatchRun job = BatchRun()
    job.out = (val, err, flag)
    job.b.N, job.b.next, job.b.failed = N, 0, 0
    if N == 0:
        return job
    cdef const double[:, :, ::1] Z = zs
    cdef const double[:, :, ::1] Wt = wt
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] T = tol
    cdef const double[::1] PS = ps
    cdef const double[::1] PSE = pse
    cdef const double[::1] PT = pt
    cdef const double[::1] PTE = pte
    cdef const double[:, :, ::1] CC = C
    cdef const double[::1] TB = buf
    cdef const Py_ssize_t[::1] OF = offs
    cdef const Py_ssize_t[::1] IA = A
    cdef const Py_ssize_t[::1] IB = B
    cdef double[::1] vv = val
    cdef double[::1] ee = err
    cdef signed char[::1] ff = flag
    job.keep = (zs, wt, K, tol, ps, pse, pt, pte, C, buf, offs, A, B)
    job.b.method, job.b.nmax, job.b.VA, job.b.VB, job.b.tab = method, nmax, zs.shape[1], wt.shape[1], tab
    job.b.Z, job.b.Wt, job.b.KK, job.b.T = &Z[0, 0, 0], &Wt[0, 0, 0], &KK[0, 0, 0], &T[0]
    job.b.PS, job.b.PSE, job.b.PT, job.b.PTE = &PS[0], &PSE[0], &PT[0], &PTE[0]
    job.b.CC, job.b.TB, job.b.OF, job.b.IA, job.b.IB = &CC[0, 0, 0], &TB[0], &OF[0], &IA[0], &IB[0]
    job.b.vv, job.b.ee, job.b.ff = &vv[0], &ee[0], &ff[0]
    return job


def _check_index(A, B, N, NT):
    """ia, ib (N,) indices of tables 0..NT-1 (the compiled loops trust them)."""
    if A.shape != (N,) or B.shape != (N,):
        raise ValueError(f"expected ia, ib of shape ({N},); got {A.shape}, {B.shape}")
    if N and (min(A.min(), B.min()) < 0 or max(A.max(), B.max()) >= NT):
        raise ValueError(f"ia, ib: table indices must be in [0, {NT})")


def table_orders(K, tol, marginals, ia, ib, Py_ssize_t NT):
    """The orders of the moment tables NT that the pairs (tables ia[n],
    ib[n]) ask for: per table the largest a-priori order of its pairs on
    the shared-table series, plus 2 (0 where none; see :func:`_batch`)."""
    import numpy as np

    K = np.ascontiguousarray(K, dtype=np.float64)
    if K.ndim != 3 or K.shape[1:] != (2, 2):
        raise ValueError(f"expected K (N, 2, 2); got {K.shape}")
    cdef Py_ssize_t N = K.shape[0], n
    tol, ps, pse, pt, pte = (np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (N,)))
                             for x in (tol, *marginals))
    tol = kernel_target(tol, ps, pse, pt, pte)  # as _batch asks the kernels
    A = np.ascontiguousarray(ia, dtype=np.intp)
    B = np.ascontiguousarray(ib, dtype=np.intp)
    _check_index(A, B, N, NT)
    orders = np.zeros(NT, dtype=np.intc)
    cdef const double[:, :, ::1] KK = K
    cdef const double[::1] T = tol
    cdef const double[::1] PS = ps
    cdef const double[::1] PSE = pse
    cdef const double[::1] PT = pt
    cdef const double[::1] PTE = pte
    cdef const Py_ssize_t[::1] IA = A
    cdef const Py_ssize_t[::1] IB = B
    cdef int[::1] O = orders
    cdef double need
    cdef int o
    with nogil:
        for n in range(N):
            need = series_need(&KK[n, 0, 0], T[n], PS[n], PSE[n], PT[n], PTE[n], KIBBLE_R1)
            if 1.0 <= need <= KIBBLE_N:
                o = _order(need)
                if o > O[IA[n]]:
                    O[IA[n]] = o
                if o > O[IB[n]]:
                    O[IB[n]] = o
    return orders
