"""Tests of the Plackett pair kernel (trajrisk._plackett) against independent
references: polynomial exactness of its rules, a separable closed form
(boxes with a diagonal K: a product of two bivariate rectangles, each by
adaptive scipy.integrate.quad), and the 2D conditioned cell quadrature of
trajrisk.gaussian (a different method) on random pairs from weak to very
strong correlation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import ConvexHull
from scipy.stats import norm

from trajrisk import _plackett as PK
from trajrisk import gaussian as G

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


def box(lo, hi):
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], dtype=float)


def bivariate_rect(a, b, c, d, k):
    """P(z in [a, b], k z + u in [c, d]), z, u ~ N(0, 1): adaptive quad."""
    f = lambda z: norm.pdf(z) * (norm.cdf(d - k * z) - norm.cdf(c - k * z))  # noqa: E731
    pts = sorted({a, b, *(np.clip([c / k, d / k], a, b) if k else [])})
    return sum(integrate.quad(f, u, v, epsabs=1e-17, epsrel=1e-13, limit=400)[0] for u, v in zip(pts[:-1], pts[1:]))


@pytest.mark.parametrize("k1, k2", [(0.0, 0.3), (0.7, 2.0), (5.0, 12.0), (-3.0, 30.0)])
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
        p, e = PK.std_pair_mass_plackett(box(lo, hi)[None], box(lo2, hi2)[None], K[None], np.array([1e-12]))
        assert abs(p[0] - want) <= max(e[0], 1e-15) + 1e-14, (p[0], want, e[0])
        assert abs(p[0] - want) <= 1e-11


def test_independent_is_the_product():
    rng = np.random.default_rng(3)
    zs = box([-1, -2], [0.5, 1])[None]
    wt = box([0, 0], [2, 2])[None]
    p, e = PK.std_pair_mass_plackett(zs, wt, np.zeros((1, 2, 2)), np.array([1e-10]))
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
    ref, ref_err = G._std_pair_mass(zs, wt, K, np.full(n, 1e-14))
    p, e = PK.std_pair_mass_plackett(zs, wt, K, np.full(n, 1e-10))
    err = np.abs(p - ref)
    assert np.all(err <= 1e-10), err.max()
    # the reported error covers the measured one (up to the oracle's own)
    assert np.all(err <= e + ref_err + 1e-15), np.max(err - e - ref_err)
    assert np.all(e <= 1e-10)
    return err.max()


@pytest.mark.parametrize("kmag", [0.01, 0.5, 2.0, 8.0, 30.0])
def test_against_cell_quadrature(kmag):
    _against_cells(kmag, 12, seed=int(100 * kmag))


@pytest.mark.slow
@pytest.mark.parametrize("kmag", [0.01, 0.3, 1.0, 2.0, 4.0, 8.0, 16.0, 30.0, 60.0])
def test_against_cell_quadrature_many(kmag):
    _against_cells(kmag, 150, seed=7 + int(10 * kmag))


def test_far_and_degenerate_polygons():
    # a far obstacle has no mass; a padded triangle equals the unpadded one
    zs = box([-1, -1], [1, 1])[None]
    far = box([80, 80], [81, 81])[None]
    K = np.array([[[1.5, 0.2], [0.1, 0.9]]])
    p, e = PK.std_pair_mass_plackett(zs, far, K, np.array([1e-10]))
    assert p[0] < 1e-300 and e[0] < 1e-12
    tri = np.array([[0.0, -1.0], [2.0, 0.0], [0.0, 1.0]])
    tri_pad = np.concatenate([tri, tri[-1:], tri[-1:]])
    a, _ = PK.std_pair_mass_plackett(zs, tri[None], K, np.array([1e-12]))
    b, _ = PK.std_pair_mass_plackett(zs, tri_pad[None], K, np.array([1e-12]))
    assert abs(a[0] - b[0]) < 1e-13
