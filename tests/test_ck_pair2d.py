"""Tests of the compiled 2D pair kernel (``trajrisk._ck``, ``_pair2d`` and
``_plackett2d``): the rule tables, random pairs against the numpy kernel
(oracles.plackett_numpy), the cell oracle (tests/oracles/cell_pairs.py) and
separable boxes (scipy.integrate.quad), degenerate inputs, and the driver's
screening and whitening against their numpy versions."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from trajrisk import _ck as CK
from trajrisk._ck import _plackett2d as P2
from trajrisk._linalg import RANK_TOL
import oracles.plackett_numpy as PK
from trajrisk.gaussian._frames import chol2 as _chol2
from trajrisk.gaussian._frames import whiten2 as _whiten2
from trajrisk.screening import greedy_skip

from oracles.cell_pairs import _fast_std_polygon_mass, std_pair_mass_cells
from oracles.product_pairs import check_product_pair
from test_plackett import bivariate_rect, box


pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


def test_rules_are_the_numpy_kernels():
    for r, (x, wk, wg) in enumerate(P2._rules()):
        X, WK, WG = PK.RULES[r]
        assert np.array_equal(x, X) and np.array_equal(wk, WK) and np.array_equal(wg, WG)
    # Patterson's extension of the (7, 15) rule (its exactness: tests/test_plackett.py)
    x, w, w15 = P2._patterson()
    assert np.array_equal(x, PK.PX) and np.array_equal(w, PK.PW) and np.array_equal(w15, PK.PW15)


# ------------------------------------------------------------ random pairs
def rand_poly(rng, center, scale, pad=7):
    P = center + rng.normal(size=(int(rng.integers(3, 7)), 2)) * scale
    V = P[ConvexHull(P).vertices]
    return np.concatenate([V, np.repeat(V[-1:], pad - len(V), axis=0)])


def random_pairs(kmag, n, seed, anisotropic=True):
    rng = np.random.default_rng(seed)
    zs = np.stack([rand_poly(rng, rng.normal(0, 2.5, 2), rng.uniform(0.5, 3)) for _ in range(n)])
    K = rng.normal(size=(n, 2, 2))
    if not anisotropic:
        th = rng.uniform(0, 2 * np.pi, n)
        K = np.stack([np.stack([np.cos(th), -np.sin(th)], -1), np.stack([np.sin(th), np.cos(th)], -1)], 1)
    K *= (kmag / np.linalg.norm(K, ord=2, axis=(1, 2)))[:, None, None]
    c = np.einsum("nij,nj->ni", K, zs.mean(axis=1)) + rng.normal(0, 2, (n, 2))
    wt = np.stack([rand_poly(rng, c[i], rng.uniform(0.5, 3) * max(1.0, kmag / 2)) for i in range(n)])
    return zs, wt, K


def marginals(zs, wt, K):
    N = zs.shape[0]
    St = K @ np.swapaxes(K, 1, 2) + np.eye(2)
    ps, pse = _fast_std_polygon_mass(zs)
    pt, pte = _fast_std_polygon_mass(_whiten2(wt, np.zeros((N, 2)), *_chol2(St)))
    return ps, pse, pt, pte


@pytest.mark.parametrize("kmag", [0.001, 0.05, 0.3, 1.0, 4.0, 20.0, 60.0])
def test_against_the_numpy_kernel(kmag):
    zs, wt, K = random_pairs(kmag, 40, seed=int(1000 * kmag) + 1)
    m = marginals(zs, wt, K)
    tol = np.full(len(K), 1e-10)
    old, eold, _ = PK.std_pair_mass_plackett(zs, wt, K, tol, m)
    new, enew, cert = CK.std_pair_mass(zs, wt, K, tol, m)
    assert np.all(np.abs(new - old) <= enew + eold)
    assert np.all(enew <= tol) and np.all(enew >= 0)
    # the compiled Plackett path is the numpy algorithm: the same intervals
    # (errors within the rectangles' different rounding allowances), and the
    # same values but for the tetrachoric series, which the compiled one
    # truncates within the allowance both count (_TRUNC_FRAC of each
    # interval's target: of the tolerance in all)
    pl, epl, _ = CK.plackett_pair_mass(zs, wt, K, tol, m)
    assert np.all(np.abs(pl - old) <= PK._TRUNC_FRAC * tol + 1e-14)
    assert np.allclose(epl, eold, rtol=0.05, atol=1e-15)


def _against_cells(kmag, n, seed, anisotropic=True):
    zs, wt, K = random_pairs(kmag, n, seed, anisotropic)
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(n, 1e-14))
    p, e, cert = CK.std_pair_mass(zs, wt, K, np.full(n, 1e-10), marginals(zs, wt, K))
    err = np.abs(p - ref)
    assert np.all(err <= e + ref_err + 1e-15), np.max(err - e - ref_err)
    assert np.all(e <= 1e-10)
    return err, e, cert


@pytest.mark.parametrize("kmag", [0.01, 0.3, 2.0])  # stronger: in the slow test
def test_against_cell_quadrature(kmag):
    _against_cells(kmag, 10, seed=int(100 * kmag) + 5)


def test_very_strong_pair_errors_hold_at_every_tolerance():
    # |K| = 30 (canonical correlation 0.9994, as consecutive steps of a fine
    # plan): an edge pair of correlation 0.49 whose integrand turns in the
    # last 2% of its range, where the rectangle probability follows the
    # pair's near-degenerate law. On one interval, the (7, 15) rule and its
    # embedded Gauss rule agreed within 7.8e-12 but were 2.2e-10 off, and the
    # error reported between tol = 1.05e-10 and 1e-9 was up to 6 times too
    # small; the mesh is now graded by the pair's correlation too
    zs, wt, K = random_pairs(30.0, 40, 317, anisotropic=False)
    k = slice(27, 28)
    zs, wt, K = zs[k], wt[k], K[k]
    m = marginals(zs, wt, K)
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(1, 1e-14))
    for tol in (1e-11, 1e-10, 1.05e-10, 1.1e-10, 1.5e-10, 3e-10, 1e-9, 3e-9):
        for p, e, _ in (CK.std_pair_mass(zs, wt, K, np.full(1, tol), m), PK.std_pair_mass_plackett(zs, wt, K, np.full(1, tol), m)):
            assert abs(p[0] - ref[0]) <= e[0] + ref_err[0] + 1e-15, tol
            assert e[0] <= tol


def test_products_of_rectangles_in_disguise():
    # canonical correlations up to 0.99997 (the cell oracle is slow there),
    # boxes mapped by general matrices (tests/oracles/product_pairs.py),
    # nine tolerances from 1e-13 to 1e-7
    for seed in range(10):
        check_product_pair(seed, 2)


@pytest.mark.slow
def test_products_of_rectangles_in_disguise_many():
    for seed in range(10, 400):
        check_product_pair(seed, 2)


@pytest.mark.slow
@pytest.mark.parametrize("kmag", [0.01, 0.1, 0.3, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 30.0, 60.0])
def test_against_cell_quadrature_many(kmag):
    _against_cells(kmag, 40, seed=17 + int(10 * kmag), anisotropic=kmag < 1)


@pytest.mark.parametrize("k1, k2", [(0.0, 0.3), (0.2, 0.4), (0.7, 2.0), (5.0, 12.0), (-3.0, 30.0), (300.0, -200.0)])
def test_separable_boxes_against_quad(k1, k2):
    rng = np.random.default_rng(int(10 * abs(k1) + k2) + 3)
    for _ in range(3):
        lo = rng.uniform(-3, 1, 2)
        hi = lo + rng.uniform(0.3, 4, 2)
        K = np.diag([k1, k2])
        c = K @ (0.5 * (lo + hi)) + rng.normal(0, 1.0, 2)
        half = rng.uniform(0.5, 3, 2) * np.maximum(1.0, np.abs([k1, k2]))
        lo2, hi2 = c - half, c + half
        want = bivariate_rect(lo[0], hi[0], lo2[0], hi2[0], k1) * bivariate_rect(lo[1], hi[1], lo2[1], hi2[1], k2)
        zs, wt = box(lo, hi)[None], box(lo2, hi2)[None]
        p, e, cert = CK.std_pair_mass(zs, wt, K[None], np.array([1e-12]), marginals(zs, wt, K[None]))
        assert abs(p[0] - want) <= e[0] + 1e-14, (p[0], want, e[0])


# ------------------------------------------------------------ degenerate inputs
def test_degenerate_inputs():
    K = np.array([[[1.5, 0.2], [0.1, 0.9]], [[0.1, 0.0], [0.0, 0.1]], [[3.0, -1.0], [2.0, 0.5]], [[0.2, 0.1], [0.0, 0.3]]])
    sq = box([-1, -1], [1, 1])
    far = box([80, 80], [81, 81])
    tail = box([35, -1], [36, 1])  # mass ~1e-270
    point = np.repeat(np.array([[0.3, 0.2]]), 4, axis=0)  # an emptied polygon: all vertices one point
    tri_pad = np.array([[0.0, -1.0], [2.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    cases = [(sq, far), (far, sq), (tail, tail), (sq, point), (point, sq), (sq, tri_pad), (tri_pad, sq), (sq, sq)]
    for A, B in cases:
        zs = np.repeat(A[None], len(K), axis=0)
        wt = np.repeat(B[None], len(K), axis=0)
        m = marginals(zs, wt, K)
        for f in (CK.std_pair_mass, CK.plackett_pair_mass):
            v, e, _ = f(zs, wt, K, np.full(len(K), 1e-10), m)
            assert np.all(np.isfinite(v)) and np.all(np.isfinite(e)) and np.all(e >= 0)
            assert np.all(v >= -e) and np.all(v <= np.minimum(m[0], m[2]) + e + 1e-15)
    # the padded triangle equals the unpadded one
    tri = tri_pad[:3]
    a, ea, _ = CK.std_pair_mass(sq[None], tri[None], K[:1], np.array([1e-12]), marginals(sq[None], tri[None], K[:1]))
    b, eb, _ = CK.std_pair_mass(sq[None], tri_pad[None], K[:1], np.array([1e-12]), marginals(sq[None], tri_pad[None], K[:1]))
    assert abs(a[0] - b[0]) <= ea[0] + eb[0]
    # independence: the product
    v, e, cert = CK.std_pair_mass(sq[None], tri[None], np.zeros((1, 2, 2)), np.array([1e-12]), marginals(sq[None], tri[None], np.zeros((1, 2, 2))))
    p1, _ = _fast_std_polygon_mass(sq[None])
    p2, _ = _fast_std_polygon_mass(tri[None])
    assert abs(v[0] - p1[0] * p2[0]) <= e[0] and cert[0]
    # empty batch
    v, e, cert = CK.std_pair_mass(np.zeros((0, 4, 2)), np.zeros((0, 4, 2)), np.zeros((0, 2, 2)), np.zeros(0),
                                  (np.zeros(0),) * 4)
    assert v.shape == e.shape == cert.shape == (0,)


# ------------------------------------------------------------ driver parts
def test_screening_is_the_numpy_greedy():
    from trajrisk._ck._events2d import screen_obstacle_pairs

    rng = np.random.default_rng(51)
    T1, L = 40, 6
    # bounds from tiny to large, with ties, so that both the no-sort shortcut and the sort are taken
    up = np.where(rng.uniform(size=(T1, L)) < 0.5, 10.0 ** rng.uniform(-30, -11, (T1, L)), 10.0 ** rng.uniform(-12, 0, (T1, L)))
    up[3, :] = up[4, :] = 1e-12
    s, t = np.triu_indices(T1, k=1)
    for budget in (2.5e-11, 1e-13, 1e-3):
        u = np.minimum(up[s][:, :, None], up[t][:, None, :])
        skip = greedy_skip(u.reshape(s.size, L * L), np.full(s.size, budget)).reshape(u.shape)
        kk, ll, mm, skipped, nlive = screen_obstacle_pairs(up, s, t, budget)
        k0, l0, m0 = np.nonzero(~skip)
        assert np.array_equal(kk, k0) and np.array_equal(ll, l0) and np.array_equal(mm, m0)
        assert np.allclose(skipped, np.sum(np.where(skip, u, 0.0), axis=(1, 2)), rtol=1e-13, atol=0)
        assert np.all(skipped <= budget) and np.array_equal(nlive, np.sum(~skip, axis=(1, 2)))


@pytest.mark.parametrize("seed", [8, 16])
def test_pairs_under_ill_conditioned_maps_and_near_full_correlation(seed):
    # boxes under dyadic near-singular maps whose doubles are exact, axes
    # correlated up to 1 - 2^-12 (tests/oracles/exact_boxes.py): with the
    # conditional covariance S_t - B B^T in double precision these two were
    # off by 6.7 and 7.6 times the error bound at tol 1e-12 (2e-11 for a mass
    # of 0.045); in double-double, within it
    from oracles.exact_boxes import dyadic_pair
    from trajrisk.gaussian import polytope_pair_mass

    args, exact, exact_err = dyadic_pair(seed, 9)
    for tol in (1e-12, 1e-10):
        p, e = polytope_pair_mass(*args, tol=tol)
        assert abs(p[0] - exact) <= e[0] + exact_err, (seed, tol, abs(p[0] - exact), e[0])


@pytest.mark.parametrize("k, seed", [(12, 22), (12, 8), (13, 8)])
def test_pairs_whose_whitening_is_ill_conditioned(k, seed):
    # the same at 2^-12 and 2^-13 from singular (condition numbers 6e7 to 1e10):
    # with the whitening solves in plain double these were off by 6.9, 4.0 and
    # 21 times the error bound at tol 1e-12; compensated, within it
    from oracles.exact_boxes import dyadic_pair
    from trajrisk.gaussian import polytope_pair_mass

    args, exact, exact_err = dyadic_pair(seed, k)
    for tol in (1e-12, 1e-10):
        p, e = polytope_pair_mass(*args, tol=tol)
        assert abs(p[0] - exact) <= e[0] + exact_err, (k, seed, tol, abs(p[0] - exact), e[0])


def test_compiled_whitening_of_nearly_fully_correlated_pairs():
    """K = L_c^-1 B of the compiled pair driver within 1e-12 (relative) of
    the 50-digit frame, at |K| ~ 1e5 (1 - r of 1e-11) and anisotropic steps:
    the conditional covariance in double-double (it was 2e-6 off)."""
    import mpmath as mp
    from trajrisk._ck._events2d import whiten_pairs

    rng = np.random.default_rng(3)
    T1 = 12
    Ls = rng.normal(size=(T1, 2, 2)) * np.array([1, 1e-2])
    cov = Ls @ np.swapaxes(Ls, 1, 2) + 1e-6 * np.eye(2)
    s = np.arange(T1 - 1)
    M = np.eye(2) + 1e-3 * rng.normal(size=(T1 - 1, 2, 2))
    cov[s + 1] = M @ cov[s] @ np.swapaxes(M, 1, 2) + 1e-10 * np.eye(2)
    cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    cross = cov[s] @ np.swapaxes(M, 1, 2)
    verts = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], float) - 0.5
    l = np.zeros(T1 - 1, dtype=int)
    _, _, K, ok, _, _ = whiten_pairs(rng.normal(size=(T1, 2)), cov, verts, s, s + 1, l, l, cross, RANK_TOL)
    assert ok.any()
    with mp.workdps(50):
        for n in np.flatnonzero(ok):
            Ss, St, X = (mp.matrix(x.tolist()) for x in (cov[n], cov[n + 1], cross[n]))
            B = X.T * (mp.cholesky(Ss).T) ** -1
            Kx = mp.cholesky(St - B * B.T) ** -1 * B
            assert np.abs(np.array(Kx.tolist(), dtype=float) - K[n]).max() <= 1e-12 * float(mp.norm(Kx)), n


def test_whitening_is_the_numpy_one():
    from trajrisk._ck._events2d import whiten_pairs
    from trajrisk.gaussian._frames import eig2_values as _eig2_values

    rng = np.random.default_rng(52)
    n, T1 = 300, 20
    A = rng.normal(size=(T1, 4, 4))
    J = A @ np.swapaxes(A, 1, 2) * 0.01
    cov = J[:, :2, :2].copy()
    cov[0] = 0.0  # a zero covariance: left to the numpy path
    mean = rng.normal(0, 1, (T1, 2))
    verts = np.stack([rand_poly(rng, rng.normal(0, 1, 2), 0.5, pad=6) for _ in range(5)])
    s = rng.integers(0, T1 - 1, n)
    t = s + 1 + rng.integers(0, T1 - 1 - s)
    l, m = rng.integers(0, 5, n), rng.integers(0, 5, n)
    # cross-covariances of a joint law: the conditional covariance is PD, or singular where t = s
    cross = 0.6 * np.einsum("nij,njk->nik", np.linalg.cholesky(cov[s] + 1e-300 * np.eye(2)), np.swapaxes(np.linalg.cholesky(cov[t] + 1e-300 * np.eye(2)), 1, 2))
    zs, wt, K, ok, C, polys = whiten_pairs(mean, cov, verts, s, t, l, m, cross, RANK_TOL)
    assert ok.any() and not ok.all()
    g = np.flatnonzero(ok)
    # the compensated solves and the double-double conditional covariance of
    # the numpy driver, bit for bit (tests/test_exact.py checks their accuracy)
    from trajrisk._exact import schur2_accurate, solve2_accurate
    from trajrisk.gaussian._frames import whiten2_accurate

    c = lambda x: x[:, None]  # noqa: E731
    l11, l21, l22 = _chol2(cov[s[g]])
    assert np.array_equal(zs[g], whiten2_accurate(verts[l[g]], mean[s[g]], l11, l21, l22))
    bt1, bt2 = solve2_accurate(cross[g, 0, :], cross[g, 1, :], 0.0, 0.0, c(l11), c(l21), c(l22))
    B = np.stack([bt1, bt2], axis=1).transpose(0, 2, 1)
    c11, c21, c22 = _chol2(schur2_accurate(cov[s[g]], cov[t[g]], cross[g]))
    assert np.array_equal(wt[g], whiten2_accurate(verts[m[g]], mean[t[g]], c11, c21, c22))
    k1, k2 = solve2_accurate(B[:, 0, :], B[:, 1, :], 0.0, 0.0, c(c11), c(c21), c(c22))
    assert np.array_equal(K[g], np.stack([k1, k2], axis=1))
    # the steps' own frames: polys[s L + l] is zs, C = L_s^-1 S_st L_t^-T
    L = len(verts)
    assert np.array_equal(polys[s[g] * L + l[g]], zs[g])
    t11, t21, t22 = _chol2(cov[t[g]])
    assert np.array_equal(polys[t[g] * L + m[g]], whiten2_accurate(verts[m[g]], mean[t[g]], t11, t21, t22))
    Ls = np.linalg.cholesky(cov[s[g]])
    Lt = np.linalg.cholesky(cov[t[g]])
    Cref = np.linalg.solve(Ls, cross[g]) @ np.swapaxes(np.linalg.inv(Lt), 1, 2)
    assert np.allclose(C[g], Cref, rtol=1e-10, atol=1e-12)
    assert not C[~ok].any()
    assert np.all(_eig2_values(cov[s[~ok]])[0] <= RANK_TOL * np.maximum(_eig2_values(cov[s[~ok]])[1], 0) + 1e-300)


# ------------------------------------------------------------ threads
def _mixed_batch(n_each=150):
    # weak and strong correlations, large enough to be split among threads
    parts = [random_pairs(k, n_each, seed=70 + i) for i, k in enumerate((0.05, 0.5, 4.0))]
    zs, wt, K = (np.concatenate([p[j] for p in parts]) for j in range(3))
    return zs, wt, K, marginals(zs, wt, K)


def _counting_batch(monkeypatch, fail_in_workers=False):
    """CK._on_threads wrapped: the threads that run a share of the batch,
    and optionally a failure in every thread but the calling one."""
    calls = []
    inner = CK._on_threads

    def on_threads(n, run):
        def share(j):
            calls.append(threading.current_thread())  # (idents are reused; thread objects are not)
            if fail_in_workers and threading.current_thread() is not threading.main_thread():
                raise RuntimeError("worker failed")
            return run(j)

        return inner(n, share)

    monkeypatch.setattr(CK, "_on_threads", on_threads)
    return calls


def test_threads_do_not_change_the_values(monkeypatch):
    zs, wt, K, m = _mixed_batch()
    tol = np.full(len(K), 1e-10)
    calls = _counting_batch(monkeypatch)
    one = CK.std_pair_mass(zs, wt, K, tol, m, threads=1)
    assert len(calls) == 1
    for n in (2, 3):
        calls.clear()
        got = CK.std_pair_mass(zs, wt, K, tol, m, threads=n)
        assert len(calls) == n and len(set(calls)) == n  # n shares, in n threads
        for a, b in zip(one, got):
            assert np.array_equal(a, b)


def test_small_batches_stay_in_the_calling_thread(monkeypatch):
    zs, wt, K, m = _mixed_batch(20)  # 60 pairs: fewer than two threads' worth
    calls = _counting_batch(monkeypatch)
    CK.std_pair_mass(zs, wt, K, 1e-10, m, threads=4)
    assert calls == [threading.current_thread()]


def test_kernel_threads_follow_omp_num_threads(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    assert CK.kernel_threads() == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert CK.kernel_threads() == 1
    monkeypatch.delenv("OMP_NUM_THREADS")
    default = CK.kernel_threads()
    assert 1 <= default <= CK.MAX_THREADS
    for bad in ("zero", "0", "-2"):  # ignored with a warning, as OpenMP runtimes do
        monkeypatch.setenv("OMP_NUM_THREADS", bad)
        with pytest.warns(RuntimeWarning, match="OMP_NUM_THREADS"):
            assert CK.kernel_threads() == default


def test_a_failing_thread_raises_in_the_caller(monkeypatch):
    zs, wt, K, m = _mixed_batch()
    _counting_batch(monkeypatch, fail_in_workers=True)
    with pytest.raises(RuntimeError, match="worker failed"):
        CK.std_pair_mass(zs, wt, K, 1e-10, m, threads=2)


def test_bad_shapes_fail_alike_with_threads():
    zs, wt, K, m = _mixed_batch()
    for n in (1, 2):
        with pytest.raises(ValueError, match="expected zs"):
            CK.std_pair_mass(zs, np.concatenate([wt, wt[:1]]), K, 1e-10, m, threads=n)
        with pytest.raises(ValueError, match="expected zs"):
            CK.std_pair_mass(zs, wt, K[:-1], 1e-10, m, threads=n)


@pytest.mark.parametrize("kmag", [0.2, 0.9, 3.0])
def test_the_marginals_error_comes_out_of_the_tolerance(kmag):
    # every kernel starts from p_s p_t, whose error (pse pt + pte ps + pse
    # pte) it cannot lower: with the marginals' errors at 45% of tol, the
    # whole error must still be within tol (weak correlation: Mehler's
    # series; strong: Plackett's identity). Before the kernels' tolerance
    # was net of that part, kmag 0.2 at 1e-13 came to 1.02 tol.
    zs, wt, K = random_pairs(kmag, 12, seed=int(10 * kmag) + 5)
    ps, _, pt, _ = marginals(zs, wt, K)
    for tol in (1e-13, 1e-11, 1e-9):
        m = (ps, np.full(12, 0.45 * tol), pt, np.full(12, 0.45 * tol))
        part = m[1] * pt + m[3] * ps + m[1] * m[3]
        assert np.any(part > 0.1 * tol)
        for f in (CK.std_pair_mass, CK.plackett_pair_mass):
            v, e, _ = f(zs, wt, K, np.full(12, tol), m)
            assert np.all(e >= part) and np.all(e <= tol), (f.__name__, tol, e.max() / tol)
