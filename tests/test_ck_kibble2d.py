"""Tests of Mehler's series on shared moment tables (``trajrisk._ck._kibble2d``,
through :func:`trajrisk._ck.std_pair_mass` with ``frames``): the tables
against ``_mehler2d``'s moments, the series in general and in diagonal
frames against the cell oracle (tests/oracles/cell_pairs.py) and Plackett's
identity, with its certified bound, and the tables' sharing among pairs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajrisk import _ck as CK
from trajrisk._ck import _kibble2d as K2
from trajrisk._ck import _mehler2d as M2
from trajrisk._ck._pair2d import _batch, table_orders

from oracles.cell_pairs import std_pair_mass_cells
from test_ck_pair2d import marginals, rand_poly, random_pairs

pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


def rot(th):
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


def own_frames(zs, wt, K, angles):
    """The pairs' polygons in frames of their own, as the driver's are: z
    as it is, y = K z + u whitened by G = R(angle) L^-1 (I + K K^T = L L^T),
    and C = E[z (G y)^T] = K^T G^T. Returns (polys, ia, ib, C), polygon n of
    zs at 2 n and of wt at 2 n + 1."""
    N = len(K)
    L = np.linalg.cholesky(np.eye(2) + K @ np.swapaxes(K, 1, 2))
    G = np.stack([rot(a) for a in angles]) @ np.linalg.inv(L)
    polys = np.empty((2 * N,) + zs.shape[1:])
    polys[0::2] = zs
    polys[1::2] = np.einsum("nij,nvj->nvi", G, wt)
    C = np.swapaxes(K, 1, 2) @ np.swapaxes(G, 1, 2)
    return polys, 2 * np.arange(N), 2 * np.arange(N) + 1, C


def aligned_batch(kmag, n, seed, tol):
    """random_pairs(kmag, n, seed), their marginals, tol as an array, and
    their own frames at angle 0: (zs, wt, K, m, tol, (polys, ia, ib, C))."""
    zs, wt, K = random_pairs(kmag, n, seed=seed)
    return zs, wt, K, marginals(zs, wt, K), np.full(n, tol), own_frames(zs, wt, K, np.zeros(n))


def with_tables(zs, wt, K, tol, m, polys, ia, ib, C):
    tables = CK.moment_tables(polys, K, tol, m, ia, ib)
    return CK.std_pair_mass(zs, wt, K, tol, m, frames=(tables, ia, ib, C))


def test_tables_are_the_scaled_moments():
    P = np.array([[-1.1, -0.6], [0.9, -1.2], [1.8, 0.4], [0.2, 1.5], [-1.4, 0.7]])
    N = 30
    buf, off = K2.hermite_tables(np.stack([P, P + 0.3]), np.array([N, 0]))
    assert off[0] == 0 and off[1] == -1
    M, eM = M2.polygon_moments(P, N)
    head = 4 + 4 * (N + 1)
    assert buf[0] == N and buf[3] == 5  # order, edges
    cum, slk, nrm, enr = (buf[4 + i * (N + 1) : 4 + (i + 1) * (N + 1)] for i in range(4))
    for n in range(1, N + 1):
        h = buf[head + n * (n + 1) // 2 : head + (n + 1) * (n + 2) // 2]
        want = np.array([M[n - c, c] * math.sqrt(math.factorial(n - c) * math.factorial(c)) for c in range(n + 1)])
        assert np.allclose(h, want, rtol=1e-13, atol=0)
        Hn = np.array([M[n - c, c] for c in range(n + 1)])
        assert nrm[n] >= np.linalg.norm(Hn) and nrm[n] <= np.linalg.norm(Hn) * (1 + 1e-13)
        assert enr[n] >= np.linalg.norm([eM[n - c, c] for c in range(n + 1)])
        assert np.isclose(cum[n], np.sum(M[np.add.outer(np.arange(N + 1), np.arange(N + 1)) <= n] ** 2), rtol=1e-13)
    assert np.all(np.diff(slk) >= 0)


@pytest.mark.parametrize("kmag, aniso, seed",
                         [(0.2, True, 1), (0.5, True, 2), (0.7, True, 3), (0.9, False, 4), (0.95, True, 5)])
def test_series_against_the_cell_oracle(kmag, aniso, seed):
    # random polygons and cross-covariances (r1 = kmag / sqrt(1 + kmag^2)
    # from 0.2 to 0.69), each in a random frame of its own: the values
    # within their proven errors of the oracle's, and certified
    rng = np.random.default_rng(seed)
    zs, wt, K = random_pairs(kmag, 12, seed=100 + seed, anisotropic=aniso)
    m = marginals(zs, wt, K)
    tol = np.full(len(K), 1e-11)
    frames = own_frames(zs, wt, K, rng.uniform(0, 2 * np.pi, len(K)))
    v, e, cert = with_tables(zs, wt, K, tol, m, *frames)
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(len(K), 1e-13))
    assert np.all(np.abs(v - ref) <= e + ref_err)
    assert np.all(e <= tol * (1 + 1e-12))
    # the table series took the pairs it may take, and proved their errors
    taken = table_orders(K, tol, m, frames[1], frames[2], len(frames[0]))[frames[1]] > 0
    assert taken.any() and cert[taken].all()


def test_diagonal_frames():
    # decoupled axes (K diagonal, frames unrotated): C is diagonal, the series
    # takes its diagonal path; the same values within the errors as in a
    # rotated frame (the general path) and as the oracle
    rng = np.random.default_rng(7)
    zs, wt, _ = random_pairs(0.6, 16, seed=77)
    K = np.zeros((16, 2, 2))
    K[:, 0, 0] = rng.uniform(-0.8, 0.8, 16)
    K[:, 1, 1] = rng.uniform(-0.8, 0.8, 16)
    m = marginals(zs, wt, K)
    tol = np.full(16, 1e-11)
    fd = own_frames(zs, wt, K, np.zeros(16))
    assert not fd[3][:, 0, 1].any() and not fd[3][:, 1, 0].any()
    vd, ed, cd = with_tables(zs, wt, K, tol, m, *fd)
    vg, eg, _ = with_tables(zs, wt, K, tol, m, *own_frames(zs, wt, K, rng.uniform(0.1, 6, 16)))
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(16, 1e-13))
    assert np.all(np.abs(vd - vg) <= ed + eg)
    assert np.all(np.abs(vd - ref) <= ed + ref_err) and cd.all()


def test_tables_are_shared_and_results_do_not_depend_on_threads():
    # many pairs on few polygons: one table each, the values the same with
    # 1 or 2 threads and equal (within the errors) to the series without tables
    rng = np.random.default_rng(9)
    polysA = np.stack([rand_poly(rng, rng.normal(0, 1.5, 2), 1.0) for _ in range(4)])
    polysB = np.stack([rand_poly(rng, rng.normal(0, 1.5, 2), 1.0) for _ in range(4)])
    N = 400
    ia, ib = rng.integers(0, 4, N), 4 + rng.integers(0, 4, N)
    k = rng.uniform(0.05, 0.8, N)
    th = rng.uniform(0, 2 * np.pi, N)
    K = k[:, None, None] * np.stack([rot(a) for a in th])
    # polysB in each pair's frame: y' = G^-1 y with G = L^-1 (no rotation)
    L = np.linalg.cholesky(np.eye(2) + K @ np.swapaxes(K, 1, 2))
    polys = np.concatenate([polysA, polysB])
    zs = polysA[ia]
    wt = np.einsum("nij,nvj->nvi", L, polysB[ib - 4])
    C = np.swapaxes(K, 1, 2) @ np.swapaxes(np.linalg.inv(L), 1, 2)
    m = marginals(zs, wt, K)
    tol = np.full(N, 1e-10)
    tables = CK.moment_tables(polys, K, tol, m, ia, ib)
    assert np.count_nonzero(tables[1] >= 0) <= 8
    v1, e1, c1 = CK.std_pair_mass(zs, wt, K, tol, m, threads=1, frames=(tables, ia, ib, C))
    v2, e2, c2 = CK.std_pair_mass(zs, wt, K, tol, m, threads=2, frames=(tables, ia, ib, C))
    assert np.array_equal(v1, v2) and np.array_equal(e1, e2) and np.array_equal(c1, c2)
    v0, e0, _ = CK.std_pair_mass(zs, wt, K, tol, m)
    assert np.all(np.abs(v1 - v0) <= e1 + e0)
    assert not np.array_equal(v1, v0)  # the tables were used


def test_missing_tables_fall_back():
    # a pair whose tables are absent (off = -1) or too short takes the
    # per-pair kernel: the same values as without frames
    zs, wt, K, m, tol, (polys, ia, ib, C) = aligned_batch(0.4, 10, 31, 1e-11)
    buf, off = CK.moment_tables(polys, K, tol, m, ia, ib)
    off = off.copy()
    off[ia[:5]] = -1
    v, e, c = CK.std_pair_mass(zs, wt, K, tol, m, frames=((buf, off), ia, ib, C))
    v0, e0, c0 = CK.std_pair_mass(zs, wt, K, tol, m)
    assert np.array_equal(v[:5], v0[:5]) and np.array_equal(e[:5], e0[:5])
    short = CK.moment_tables(polys, K, np.full(10, 1e-3), m, ia, ib)  # orders for a loose tol
    v, e, c = CK.std_pair_mass(zs, wt, K, tol, m, frames=(short, ia, ib, C))
    assert np.all(np.abs(v - v0) <= e + e0) and np.all(e <= tol * (1 + 1e-12))


def test_strongly_correlated_pairs_ask_for_no_tables():
    # beyond the series' reach (r1 > 0.72) no pair asks for a table: none is
    # built, and the values are those of the per-pair kernel
    zs, wt, K, m, tol, (polys, ia, ib, C) = aligned_batch(3.0, 8, 32, 1e-11)
    buf, off = CK.moment_tables(polys, K, tol, m, ia, ib)
    assert np.all(off == -1) and buf.size == 1
    v, e, c = CK.std_pair_mass(zs, wt, K, tol, m, frames=((buf, off), ia, ib, C))
    v0, e0, c0 = CK.std_pair_mass(zs, wt, K, tol, m)
    assert np.array_equal(v, v0) and np.array_equal(e, e0)


def test_bad_frames_are_refused():
    zs, wt, K = random_pairs(0.4, 4, seed=3)
    m = marginals(zs, wt, K)
    polys, ia, ib, C = own_frames(zs, wt, K, np.zeros(4))
    tables = CK.moment_tables(polys, K, 1e-10, m, ia, ib)
    with pytest.raises(ValueError, match="C"):
        _batch(3, zs, wt, K, np.full(4, 1e-10), m, frames=(tables[0], tables[1], ia, ib, C[:3]))
    with pytest.raises(ValueError, match="method 3"):
        _batch(0, zs, wt, K, np.full(4, 1e-10), m, frames=(tables[0], tables[1], ia, ib, C))
    with pytest.raises(ValueError, match="ia, ib"):
        CK.std_pair_mass(zs, wt, K, 1e-10, m, frames=(tables, ia + len(polys), ib, C))
    with pytest.raises(ValueError, match="ia, ib"):
        CK.moment_tables(polys, K, 1e-10, m, ia[:2], ib)
    with pytest.raises(ValueError, match="offset"):
        CK.std_pair_mass(zs, wt, K, 1e-10, m, frames=((tables[0][:2], tables[1]), ia, ib, C))
    with pytest.raises(ValueError, match="polys"):
        K2.hermite_tables(polys[:, :, 0], np.zeros(len(polys), dtype=int))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), kmag=st.floats(0.01, 1.0), angle=st.floats(0, 2 * np.pi),
       tol=st.sampled_from([1e-8, 1e-10, 1e-12]))
def test_certified_bound_holds(seed, kmag, angle, tol):
    # the proven bound holds against the oracle for any pair, frame and tolerance
    zs, wt, K = random_pairs(kmag, 1, seed=seed)
    m = marginals(zs, wt, K)
    v, e, cert = with_tables(zs, wt, K, np.array([tol]), m, *own_frames(zs, wt, K, [angle]))
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.array([1e-13]))
    assert abs(v[0] - ref[0]) <= e[0] + ref_err[0]
    assert e[0] <= tol * (1 + 1e-12)
