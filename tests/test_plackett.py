"""Tests of the pair kernels (the compiled trajrisk._ck and the numpy reference oracles.plackett_numpy) against independent
references: polynomial exactness of its rules, a separable closed form
(boxes with a diagonal K: a product of two bivariate rectangles, each by
adaptive scipy.integrate.quad), and the 2D conditioned cell quadrature of
tests/oracles/cell_pairs.py (a different method) on random pairs from weak
to very strong correlation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import ConvexHull
from scipy.stats import norm

from trajrisk import _ck as CK
from trajrisk import gaussian as G
import oracles.plackett_numpy as PK
from trajrisk.gaussian._frames import chol2, whiten2

from oracles.cell_pairs import std_pair_mass_cells

pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


@pytest.mark.parametrize(
    "x, wk, wl, dk, dl",
    [(PK.X15, PK.W15, PK.W7, 22, 13), (PK.X7, PK.W7K, PK.W3, 11, 5)],
)
def test_kronrod_rules_exact(x, wk, wl, dk, dl):
    for d in range(dk + 1):
        exact = (1 - (-1) ** (d + 1)) / (d + 1)
        assert abs(wk @ x**d - exact) < 1e-15
        if d <= dl:
            assert abs(wl @ x**d - exact) < 1e-15
    # the embedded rule is the Gauss rule of its size
    n = int(np.count_nonzero(wl))
    gx, gw = np.polynomial.legendre.leggauss(n)
    assert np.allclose(np.sort(x[wl > 0]), gx, atol=1e-15)
    assert np.allclose(wl[wl > 0][np.argsort(x[wl > 0])], gw, atol=1e-15)


def test_patterson_extension_nests_the_kronrod_rule_and_is_exact():
    # Patterson's 31-point rule: the (7, 15) rule's 15 nodes (with the
    # weights PW15) and 16 more, between and beyond them, exact to degree 47,
    # and not to 48 (so not some other rule of that size), positive weights
    x = np.concatenate([PK.X15, PK.PX])
    w = np.concatenate([PK.PW15, PK.PW])
    assert (w > 0).all() and np.all(np.abs(PK.PX) < 1)
    xs = np.sort(x)
    assert np.all(np.diff(xs) > 1e-3)
    # interlacing: exactly one new node between consecutive old ones, and one beyond each end
    assert np.array_equal(np.searchsorted(PK.X15, np.sort(PK.PX)), np.arange(16))
    # in the Legendre basis (int P_d = 2 [d = 0]), where the monomials are too alike near 1
    P = np.polynomial.legendre.legvander(x, 48)
    assert np.allclose(w @ P[:, :48], np.r_[2.0, np.zeros(47)], rtol=0, atol=2e-15)
    assert abs(w @ P[:, 48]) > 1e-4
    # the reference's values were computed in high precision: the rule's 31
    # weights are the interpolatory ones of its nodes to the last bits
    V = np.polynomial.legendre.legvander(x, 30).T
    mom = np.zeros(31)
    mom[0] = 2.0
    assert np.allclose(np.linalg.solve(V, mom), w, rtol=0, atol=1e-14)


def test_padded_rule_tables_are_the_rules():
    # the kernel evaluates every stage's rule as 16 nodes, padded by zero
    # weights: the (3, 7) and (7, 15) rules, Patterson's nodes, the (7, 15) rule again
    stages = ((*PK.RULES[0], 0 * PK.W7K), (*PK.RULES[1], PK.PW15), (PK.PX, PK.PW, 0 * PK.PW, 0 * PK.PW),
              (*PK.RULES[1], 0 * PK.W15))
    for r, (x, wk, wg, wp) in enumerate(stages):
        n = PK._RN[r]
        assert n == x.size
        assert np.array_equal(PK._RX[r, :n], x) and np.array_equal(PK._RWK[r, :n], wk)
        assert np.array_equal(PK._RWG[r, :n], wg) and np.array_equal(PK._RWP[r, :n], wp)
        assert not PK._RWK[r, n:].any() and not PK._RWG[r, n:].any() and not PK._RWP[r, n:].any()


def pair_kernel(zs, wt, K, tol):
    """The production (compiled) pair kernel on whitened polygons, its marginals
    computed here: p_s from zs, p_t from wt in the marginal frame of
    y = K z + u (covariance I + K K^T)."""
    n = zs.shape[0]
    St = K @ np.swapaxes(K, 1, 2) + np.eye(2)
    ps, pse = G.std_polygon_mass(zs)
    pt, pte = G.std_polygon_mass(whiten2(wt, np.zeros((n, 2)), *chol2(St)))
    p, e, _ = CK.std_pair_mass(zs, wt, K, np.asarray(tol, float), (ps, pse, pt, pte))
    return p, e


def box(lo, hi):
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], dtype=float)


def bivariate_rect(a, b, c, d, k):
    """P(z in [a, b], k z + u in [c, d]), z, u ~ N(0, 1): adaptive quad."""
    f = lambda z: norm.pdf(z) * (norm.cdf(d - k * z) - norm.cdf(c - k * z))  # noqa: E731
    pts = sorted({a, b, *(np.clip([c / k, d / k], a, b) if k else [])})
    return sum(integrate.quad(f, u, v, epsabs=1e-17, epsrel=1e-13, limit=400)[0] for u, v in zip(pts[:-1], pts[1:]))


@pytest.mark.parametrize("k1, k2", [(0.0, 0.3), (0.7, 2.0), (5.0, 12.0), (-3.0, 30.0), (300.0, -200.0), (1000.0, 3.0)])
def test_separable_boxes_against_quad(k1, k2):
    rng = np.random.default_rng(int(10 * abs(k1) + k2))
    for _ in range(3):
        lo = rng.uniform(-3, 1, 2)
        hi = lo + rng.uniform(0.3, 4, 2)
        K = np.diag([k1, k2])
        # the second box near the image of the first, so the value is not tiny
        c = K @ (0.5 * (lo + hi)) + rng.normal(0, 1.0, 2)
        half = rng.uniform(0.5, 3, 2) * np.maximum(1.0, np.abs([k1, k2]))
        lo2, hi2 = c - half, c + half
        want = bivariate_rect(lo[0], hi[0], lo2[0], hi2[0], k1) * bivariate_rect(lo[1], hi[1], lo2[1], hi2[1], k2)
        p, e = pair_kernel(box(lo, hi)[None], box(lo2, hi2)[None], K[None], np.array([1e-12]))
        assert abs(p[0] - want) <= max(e[0], 1e-15) + 1e-14, (p[0], want, e[0])
        assert abs(p[0] - want) <= 1e-11


def test_independent_is_the_product():
    rng = np.random.default_rng(3)
    zs = box([-1, -2], [0.5, 1])[None]
    wt = box([0, 0], [2, 2])[None]
    p, e = pair_kernel(zs, wt, np.zeros((1, 2, 2)), np.array([1e-10]))
    want = (norm.cdf(0.5) - norm.cdf(-1)) * (norm.cdf(1) - norm.cdf(-2)) * (norm.cdf(2) - norm.cdf(0)) ** 2
    assert abs(p[0] - want) < 1e-15 and e[0] < 1e-13
    del rng


def rand_poly(rng, center, scale, pad=7):
    P = center + rng.normal(size=(int(rng.integers(3, 7)), 2)) * scale
    V = P[ConvexHull(P).vertices]
    return np.concatenate([V, np.repeat(V[-1:], pad - len(V), axis=0)])  # ccw, padded


def _against_cells(kmag, n, seed):
    rng = np.random.default_rng(seed)
    zs = np.stack([rand_poly(rng, rng.normal(0, 2.5, 2), rng.uniform(0.5, 3)) for _ in range(n)])
    K = rng.normal(size=(n, 2, 2))
    K *= (kmag / np.linalg.norm(K, ord=2, axis=(1, 2)))[:, None, None]
    c = np.einsum("nij,nj->ni", K, zs.mean(axis=1)) + rng.normal(0, 2, (n, 2))
    wt = np.stack([rand_poly(rng, c[i], rng.uniform(0.5, 3) * max(1.0, kmag / 2)) for i in range(n)])
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(n, 1e-14))
    p, e = pair_kernel(zs, wt, K, np.full(n, 1e-10))
    err = np.abs(p - ref)
    assert np.all(err <= 1e-10), err.max()
    # the reported error covers the measured one (up to the oracle's own)
    assert np.all(err <= e + ref_err + 1e-15), np.max(err - e - ref_err)
    assert np.all(e <= 1e-10)
    return err.max()


@pytest.mark.parametrize("kmag", [0.01, 0.5, 2.0, 8.0])  # 16 to 60: in the slow test
def test_against_cell_quadrature(kmag):
    _against_cells(kmag, 5, seed=int(100 * kmag))


@pytest.mark.slow
@pytest.mark.parametrize("kmag", [0.01, 0.3, 1.0, 2.0, 4.0, 8.0, 16.0, 30.0, 60.0])
def test_against_cell_quadrature_many(kmag):
    _against_cells(kmag, 150, seed=7 + int(10 * kmag))


def test_far_and_degenerate_polygons():
    # a far obstacle has no mass; a padded triangle equals the unpadded one
    zs = box([-1, -1], [1, 1])[None]
    far = box([80, 80], [81, 81])[None]
    K = np.array([[[1.5, 0.2], [0.1, 0.9]]])
    p, e = pair_kernel(zs, far, K, np.array([1e-10]))
    assert p[0] < 1e-300 and e[0] < 1e-12
    tri = np.array([[0.0, -1.0], [2.0, 0.0], [0.0, 1.0]])
    tri_pad = np.concatenate([tri, tri[-1:], tri[-1:]])
    a, _ = pair_kernel(zs, tri[None], K, np.array([1e-12]))
    b, _ = pair_kernel(zs, tri_pad[None], K, np.array([1e-12]))
    assert abs(a[0] - b[0]) < 1e-13


# ------------------------------------------------------------------- 3D pairs
def _bivariate_1d(a, b, c, d, ms, mt, ss, st, rho):
    """P(x in [a, b], y in [c, d]), (x, y) bivariate normal: adaptive quad."""
    s = np.sqrt(1 - rho**2)
    f = lambda x: norm.pdf(x) * (norm.cdf(((d - mt) / st - rho * x) / s) - norm.cdf(((c - mt) / st - rho * x) / s))  # noqa: E731
    return integrate.quad(f, (a - ms) / ss, (b - ms) / ss, epsabs=1e-17, epsrel=1e-13, limit=300)[0]


def test_3d_separable_boxes_against_quad():
    from trajrisk.geometry import Polytope

    rng = np.random.default_rng(11)
    for trial in range(4):
        lo = rng.uniform(-1, 0.5, 3)
        hi = lo + rng.uniform(0.3, 1.5, 3)
        lo2 = lo + rng.normal(0, 0.3, 3)
        hi2 = lo2 + rng.uniform(0.3, 1.5, 3)
        ms = rng.normal(0, 0.5, 3)
        mt = ms + rng.normal(0, 0.2, 3)
        ss, st = rng.uniform(0.2, 0.6, 3), rng.uniform(0.2, 0.6, 3)
        rho = rng.uniform(0.9, 0.999, 3) if trial < 2 else rng.uniform(-0.9, 0.9, 3)
        want = np.prod([_bivariate_1d(lo[k], hi[k], lo2[k], hi2[k], ms[k], mt[k], ss[k], st[k], rho[k]) for k in range(3)])
        p, e = G.polytope_pair_mass(ms[None], np.diag(ss**2)[None], Polytope.box(lo, hi), mt[None],
                                    np.diag(st**2)[None], Polytope.box(lo2, hi2), np.diag(rho * ss * st)[None])
        assert abs(p[0] - want) <= e[0] + 1e-14, (p[0], want, e[0])
        assert e[0] <= 1e-10


def test_3d_prism_equals_the_2d_pair():
    # a tall prism over a polygon, with a third coordinate independent of the
    # rest, has the 2D pair mass times P(both heights inside) (~1 here)
    from trajrisk.geometry import Polytope

    rng = np.random.default_rng(12)
    V = np.array([[0.0, 0.0], [1.0, 0.2], [0.8, 1.0], [0.1, 0.7]])
    W = V + np.array([0.3, -0.2])
    H = 30.0
    prism = lambda P: Polytope.from_vertices(np.concatenate([np.c_[P, -H * np.ones(len(P))], np.c_[P, H * np.ones(len(P))]]))  # noqa: E731
    A = rng.normal(size=(4, 4))
    J = A @ A.T * 0.05 + 0.02 * np.eye(4)
    ms, mt = np.array([0.4, 0.3]), np.array([0.6, 0.2])
    p2, e2 = G.polygon_pair_mass(ms[None], J[None, :2, :2], V, mt[None], J[None, 2:, 2:], W, J[None, :2, 2:], tol=1e-12)
    S3s, S3t, C3 = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    S3s[:2, :2], S3t[:2, :2], C3[:2, :2] = J[:2, :2], J[2:, 2:], J[:2, 2:]
    S3s[2, 2] = S3t[2, 2] = 1.0
    C3[2, 2] = 0.5
    p3, e3 = G.polytope_pair_mass(np.r_[ms, 0.0][None], S3s[None], prism(V), np.r_[mt, 0.0][None], S3t[None], prism(W), C3[None])
    assert abs(p3[0] - p2[0]) <= e3[0] + e2[0] + 1e-14, (p3[0], p2[0], e3[0])
    assert e3[0] <= 1e-10


def test_3d_rotated_pairs_against_monte_carlo():
    from scipy.spatial.transform import Rotation

    from trajrisk.geometry import Polytope

    rng = np.random.default_rng(13)
    Rm = Rotation.from_euler("xyz", [0.4, -0.3, 0.7]).as_matrix()
    cube = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float) - 0.5
    A = Polytope.from_vertices(0.8 * cube @ Rm.T + [0.3, 0.0, 0.1])
    B = Polytope.from_vertices(np.array([[0, 0, 0], [1.2, 0, 0], [0, 1.0, 0], [0, 0, 0.9]]) - [0.2, 0.3, 0.1])
    M = rng.normal(size=(6, 6))
    J = M @ M.T * 0.04 + 0.05 * np.eye(6)
    m = rng.normal(0, 0.2, 6)
    p, e = G.polytope_pair_mass(m[None, :3], J[None, :3, :3], A, m[None, 3:], J[None, 3:, 3:], B, J[None, :3, 3:])
    n = 400_000
    x = rng.multivariate_normal(m, J, size=n)
    hit = A.contains(x[:, :3]) & B.contains(x[:, 3:])
    est = hit.mean()
    se = np.sqrt(est * (1 - est) / n)
    assert abs(p[0] - est) <= 5 * se + e[0], (p[0], est, se)
    assert e[0] <= 1e-10
