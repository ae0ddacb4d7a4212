"""Compiled kernels (Cython), leaves of the event-probabilities layer.

:func:`std_pair_mass` -- the 2D pair mass P(z in A, K z + u in B) on
whitened polygons (the kernel behind :func:`trajrisk.gaussian.polygon_pair_mass`):
Mehler's series with a proven error bound for weakly correlated pairs
(``_mehler2d.pyx``; on moment tables shared among the pairs,
``_kibble2d.pyx``), Plackett's identity with the bivariate normal CDF of
``_bvn2d.pyx`` for the others (``_plackett2d.pyx``), after the rigorous
bounds of ``_screen2d.pyx``; ``_pair2d.pyx`` chooses per pair, ``_work2d.pyx``
holds the scratch memory. ``_polygon2d.pyx`` is the polygon mass to absolute
accuracy (the triples' inner masses); ``_events2d.pyx`` holds the compiled
screening and whitening of the pair driver (:mod:`trajrisk.events`).
"""

from __future__ import annotations

import os
import threading
import warnings

import numpy as np

from ._heap import retain_freed_heap
from ._kibble2d import fill_tables, table_layout
from ._pair2d import _batch, prepare, table_orders
from ._polygon2d import std_polygon_masses as _polygon_masses
from ._work2d import check_pairs

__all__ = ["std_pair_mass", "moment_tables", "std_polygon_masses", "plackett_pair_mass", "mehler_pair_mass",
           "kernel_threads"]

#: Work per thread, in strongly correlated pairs (|K|_F > STRONG_K: Plackett's
#: identity, 10 to 300 us each; a weaker, Mehler pair counts as 1/20 of one):
#: below twice this, a batch runs in the calling thread. A second thread costs
#: about 0.2 to 0.3 ms (its start and join): on the paper-like plan's 278
#: pairs (48 strong, 0.6 ms in one thread) it would not pay.
WORK_PER_THREAD = 40
STRONG_K = 0.75  # r1 = |K| / sqrt(1 + |K|^2) = 0.6, where the kernel turns to Plackett
MAX_THREADS = 16

# the freed heap kept for the next call's arrays (see _heap.py): once, here
retain_freed_heap()


def kernel_threads() -> int:
    """Threads a batch of pairs may use: ``OMP_NUM_THREADS`` when set (the
    convention of compiled numerical libraries; Dask's workers set it to 1,
    so a sweep on a cluster does not oversubscribe its cores), else the CPUs
    this process may run on, at most MAX_THREADS. A value that is not a
    positive integer is ignored with a warning (as OpenMP runtimes do)."""
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env:
        try:
            n = int(env.split(",")[0])
        except ValueError:
            n = 0
        if n >= 1:
            return min(n, MAX_THREADS)
        warnings.warn(f"OMP_NUM_THREADS: expected a positive integer, got {env!r}; ignored", RuntimeWarning, stacklevel=2)
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # (not on every platform)
        n = os.cpu_count() or 1
    return max(1, min(n, MAX_THREADS))


def _threaded(method, zs, wt, K, tol, marginals, threads=None, frames=None):
    """``_batch`` over the pairs, shared among threads (the compiled loop
    releases the GIL; each thread has its own scratch memory and takes the
    next few pairs from a shared counter, so that the threads finish
    together however the pairs' costs vary: on hard x6, a strongly
    correlated pair costs 30 to 100 times a weakly correlated one). Every
    value is computed as in one thread: the result does not depend on n."""
    # the shapes checked once, here, so that a bad input fails alike with any n
    zs, wt, K, tol, marginals = check_pairs(zs, wt, K, tol, marginals)
    N = len(zs)
    f = None
    if frames is not None:
        (buf, off), ia, ib, C = frames
        f = (buf, off, ia, ib, C)
    strong = int(np.count_nonzero(np.einsum("nij,nij->n", K, K) > STRONG_K**2))
    n = int(strong + (N - strong) / 20) // WORK_PER_THREAD
    if n >= 2:
        n = min(n, kernel_threads() if threads is None else max(1, int(threads)))
    job = prepare(method, zs, wt, K, tol, marginals, frames=f)
    _on_threads(max(n, 1), lambda j: job.run())
    return job.result()


def _on_threads(n, run):
    """``run(j)`` for j = 0 .. n-1 on n threads at once (the calling thread
    is thread 0); a failure in any of them is raised here, after all have
    returned."""
    failed: list = [None] * n

    def call(j):
        try:
            run(j)
        except BaseException as exc:  # re-raised in the calling thread
            failed[j] = exc

    workers = [threading.Thread(target=call, args=(j,), daemon=True) for j in range(1, n)]
    for w in workers:
        w.start()
    call(0)
    for w in workers:
        w.join()
    for r in failed:
        if r is not None:
            raise r


def _in_parts(n, N, call, dtypes):
    """``call(rows)`` on n threads, rows i = j mod n on thread j (the calling
    thread is thread 0), each returning arrays of the ``dtypes``, of one
    value per row; put back together in row order. A failure in any thread
    is raised here."""
    parts = [np.arange(j, N, n) for j in range(n)]
    out: list = [None] * n

    def run(j):
        out[j] = call(parts[j])

    _on_threads(n, run)
    res = tuple(np.empty(N, dtype=d) for d in dtypes)
    for p, r in zip(parts, out, strict=True):
        for a, v in zip(res, r, strict=True):
            a[p] = v
    return res


#: Seconds of table work per thread of :func:`moment_tables` (a thread costs about 0.3 ms).
TABLE_WORK_PER_THREAD = 1e-3

#: Polygons per thread of :func:`std_polygon_masses` (about 0.7 us each: a
#: thread pays from about 1,000 on).
POLYGONS_PER_THREAD = 1000


def std_polygon_masses(w, accuracy=0.0, threads=None):
    """The standard normal masses of N polygons to absolute accuracy
    (``_polygon2d.std_polygon_masses``), shared among threads where there are
    at least 2 x POLYGONS_PER_THREAD of them (the values do not depend on it).

    Parameters
    ----------
    w : ndarray, shape (N, V, 2)
        Whitened ccw convex polygons (padded by repeating a vertex).
    accuracy : float or ndarray, shape (N,)
        Edges whose bound 2 Q(h) is at most this are bounded, not integrated.
    threads : int, optional
        Default :func:`kernel_threads`.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] != 2:
        raise ValueError(f"w: expected shape (N, V, 2), got {w.shape}")
    N = w.shape[0]
    acc = np.broadcast_to(np.asarray(accuracy, dtype=np.float64), (N,))
    n = N // POLYGONS_PER_THREAD
    if n >= 2:
        n = min(n, kernel_threads() if threads is None else max(1, int(threads)))
    if n <= 1:
        return _polygon_masses(w, acc)
    return _in_parts(n, N, lambda p: _polygon_masses(w[p], acc[p]), (np.float64, np.float64))


def std_pair_mass(zs, wt, K, tol, marginals, screen=True, threads=None, frames=None):
    """P(z in zs, K z + u in wt) for z, u ~ N(0, I_2) independent.

    Per pair Mehler's series where the largest canonical correlation
    r1 = |K|_2 / sqrt(1 + |K|_2^2) is at most 0.6 and the a-priori truncation
    bound meets the tolerance within 24 orders, Plackett's identity otherwise
    (``_pair2d.pyx``). With ``screen``, first two rigorous upper bounds:
    one mass times the other polygon's largest conditional half-plane
    probability, then P(n.z <= d, m.y <= e) (each polygon inside its edge
    line of smallest offset, a bivariate normal probability); where one is
    within twice the tolerance, half of it is the value and half the
    error, no quadrature (``pair_mass_screened``; it pays on pairs of
    distant steps, not inside the triple probabilities' nodes).

    Parameters
    ----------
    zs : ndarray, shape (N, VA, 2)
        Whitened ccw polygon of x_s (padded by repeating a vertex).
    wt : ndarray, shape (N, VB, 2)
        Whitened ccw polygon of x_t in the conditional frame (y = K z + u).
    K : ndarray, shape (N, 2, 2)
    tol : ndarray, shape (N,)
        Absolute tolerance per value.
    marginals : tuple of 4 ndarray, shape (N,)
        (p_s, err_s, p_t, err_t): the two marginal masses and their error bounds.
    screen : bool
        Try the two bounds first (default).
    threads : int, optional
        Threads to share the pairs among (default :func:`kernel_threads`;
        at most one per WORK_PER_THREAD strongly correlated pairs). The
        values do not depend on it.
    frames : tuple (tables, ia, ib, C), optional
        Moment tables of the polygons in their steps' own whitened frames
        (:func:`moment_tables`), pair n's two at ia[n], ib[n], and C (N, 2, 2)
        the cross-covariance of those frames (``_events2d.whiten_pairs``):
        then the weakly correlated pairs (up to 62 orders a priori,
        r1 <= 0.72) take Mehler's series on the tables, shared among a
        polygon's pairs (``_kibble2d.pyx``), at a fraction of the cost, with
        the same proven error semantics. Needs ``screen``.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error: rigorous where ``certified``, else
        rigorous parts plus a Gauss-Kronrod estimate.
    certified : ndarray of bool, shape (N,)
    """
    val, err, flag = _threaded(3 if screen else 0, zs, wt, K, tol, marginals, threads,
                               frames if screen else None)
    return val, err, flag.astype(bool)


def moment_tables(polys, K, tol, marginals, ia, ib):
    """The Hermite moment tables that the pairs (polygons ia[n], ib[n] of
    polys (NT, V, 2), matrices K (N, 2, 2), tolerances and marginals as in
    :func:`std_pair_mass`) ask for on the shared-table series: one per
    polygon, to the largest order its pairs may need. Returns the
    ``tables`` of :func:`std_pair_mass`'s ``frames``."""
    orders = table_orders(K, tol, marginals, ia, ib, len(polys))
    if not orders.any():  # every pair strongly correlated (the chain's consecutive pairs): no table
        return np.zeros(1), np.full(len(polys), -1, dtype=np.intp)
    off, size = table_layout(orders)
    buf = np.empty(max(size, 1))
    # a table of order N costs about 2e-8 N^2 s (5 edges): threads from
    # TABLE_WORK_PER_THREAD seconds of it on, the orders dealt out from the
    # largest down so that the parts cost alike
    live = np.flatnonzero(orders > 0)
    live = live[np.argsort(-orders[live], kind="stable")]
    n = min(kernel_threads(), int(2e-8 * float(np.sum(orders[live].astype(float) ** 2)) / TABLE_WORK_PER_THREAD))
    if n <= 1:
        fill_tables(polys, orders, off, buf, live)
    else:
        def part(p):
            fill_tables(polys, orders, off, buf, live[p])
            return (np.zeros(p.size, dtype=np.int8),)

        _in_parts(n, live.size, part, (np.int8,))
    return buf, off


def plackett_pair_mass(zs, wt, K, tol, marginals):
    """:func:`std_pair_mass` by Plackett's identity for every pair (the
    compiled version of tests/oracles/plackett_numpy.py).

    Returns
    -------
    p, err : ndarray, shape (N,)
    certified : ndarray of bool, shape (N,)
        True where no edge pair needed the quadrature.
    """
    val, err, flag = _batch(1, zs, wt, K, tol, marginals)
    return val, err, flag.astype(bool)


def mehler_pair_mass(zs, wt, K, tol, marginals, nmax=64):
    """:func:`std_pair_mass` by Mehler's series for every pair, up to order
    ``nmax`` (<= 64).

    Returns
    -------
    p, err : ndarray, shape (N,)
        Rigorous error bound where ``converged``; undefined elsewhere.
    converged : ndarray of bool, shape (N,)
        The series met half the tolerance within ``nmax`` orders.
    """
    val, err, flag = _batch(2, zs, wt, K, tol, marginals, nmax)
    return val, err, flag.astype(bool)
