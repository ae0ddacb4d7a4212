"""Tests of Mehler's series for the 2D pair mass (``trajrisk._ck._mehler2d``):
the Hermite moments against mpmath and quadrature, Parseval, the SVD frames,
the series against Plackett's identity and the cell oracle
(tests/oracles/cell_pairs.py), and its certified bound (hypothesis)."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajrisk import _ck as CK
from trajrisk._ck import _mehler2d as M2

from oracles.cell_pairs import _fast_std_polygon_mass, std_pair_mass_cells
from test_ck_pair2d import marginals, rand_poly, random_pairs


pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


# ------------------------------------------------------------ Mehler pieces
def hermite_moment_mp(P, a, c):
    """int_P phi_2 He_a(x) He_c(y) / sqrt(a! c!) by mpmath, over vertical slabs."""
    xs = sorted(set(P[:, 0]))
    E = np.roll(P, -1, axis=0) - P

    def bounds(x):
        lo, hi = -mpmath.inf, mpmath.inf
        for (px, py), (ex, ey) in zip(P, E):
            if ex == 0:
                continue
            y = py + ey / ex * (x - px)
            if ex > 0:  # bottom edge of a ccw polygon
                lo = y if lo == -mpmath.inf else max(lo, y)
            else:
                hi = y if hi == mpmath.inf else min(hi, y)
        return lo, hi

    def inner(x):
        lo, hi = bounds(x)
        g = lambda y: mpmath.npdf(y) * mpmath.hermite(c, y / mpmath.sqrt(2)) * mpmath.mpf(2) ** (-c / 2.0)  # noqa: E731
        return mpmath.quad(g, [lo, hi])

    tot = 0
    for u, v in zip(xs[:-1], xs[1:]):
        f = lambda x: mpmath.npdf(x) * mpmath.hermite(a, x / mpmath.sqrt(2)) * mpmath.mpf(2) ** (-a / 2.0) * inner(x)  # noqa: E731
        tot += mpmath.quad(f, [u, v])
    return float(tot / mpmath.sqrt(mpmath.factorial(a) * mpmath.factorial(c)))


@pytest.mark.slow
def test_moments_against_mpmath():
    # He_n(x) = 2^(-n/2) H_n(x / sqrt 2): mpmath's physicists' Hermite
    mpmath.mp.dps = 20
    P = np.array([[-0.7, -0.4], [1.3, -0.9], [1.6, 0.8], [0.1, 1.2]])
    M, eM = M2.polygon_moments(P, 6)
    for a, c in [(1, 0), (0, 1), (2, 1), (1, 3), (4, 2), (0, 6), (5, 0)]:
        want = hermite_moment_mp(P, a, c)
        assert abs(M[a, c] - want) <= max(eM[a, c], 1e-16) + 1e-15, (a, c, M[a, c], want, eM[a, c])


def _normalized_hermite(x, n):
    """He_k(x) / sqrt(k!) for k = 0..n (list of arrays), by the recurrence."""
    out = [np.ones_like(x), x.copy()]
    for k in range(1, n):
        out.append((x * out[k] - np.sqrt(k) * out[k - 1]) / np.sqrt(k + 1))
    return out


def test_moments_high_order_against_quadrature():
    # orders up to 40 against a 2D Gauss-Legendre product rule (120^2 nodes
    # per fan triangle, Duffy map; exact to ~1e-15 for these smooth
    # integrands): the running error bounds cover the differences
    P = np.array([[-1.1, -0.6], [0.9, -1.2], [1.8, 0.4], [0.2, 1.5], [-1.4, 0.7]])
    nmax = 40
    M, eM = M2.polygon_moments(P, nmax)
    x, w = np.polynomial.legendre.leggauss(120)
    u = 0.5 * (x + 1)
    U, V = np.meshgrid(u, u, indexing="ij")
    W = np.outer(w, w) * 0.25
    pts, wts = [], []
    for i in range(1, len(P) - 1):
        A, B, Cc = P[0], P[i], P[i + 1]
        jac = (1 - U) * abs((B[0] - A[0]) * (Cc[1] - A[1]) - (Cc[0] - A[0]) * (B[1] - A[1]))
        pts.append((A + U[..., None] * (B - A) + (V * (1 - U))[..., None] * (Cc - A)).reshape(-1, 2))
        wts.append((W * jac).ravel())
    pts, wts = np.concatenate(pts), np.concatenate(wts)
    wts = wts * np.exp(-0.5 * np.sum(pts**2, axis=1)) / (2 * np.pi)
    HX = np.array(_normalized_hermite(pts[:, 0], nmax))
    HY = np.array(_normalized_hermite(pts[:, 1], nmax))
    want = (HX * wts) @ HY.T  # [a, c]
    a, c = np.indices(M.shape)
    use = (a + c >= 1) & (a + c <= nmax)
    assert np.all(np.abs(M - want)[use] <= eM[use] + 2e-15)  # 2e-15: the reference's own rounding
    # the measured error stays at rounding level; the first-order running
    # bound grows (about 6x per 10 orders: it adds the coefficients'
    # magnitudes) but stays far below what matters after the factor r1^n
    assert np.max(np.abs(M - want)[use]) < 1e-14
    assert np.max(eM[use & (a + c <= 20)]) < 1e-13 and np.max(eM[use]) < 1e-11


def test_parseval_of_the_moments():
    # sum over all orders n >= 1 of Hn^2 = p (1 - p) (orthonormal basis): the
    # partial sums stay below it and approach it (slowly: an indicator's
    # coefficients decay slowly, which is why the bound needs r1^n)
    P = np.array([[-0.5, -0.4], [0.8, -0.3], [0.6, 0.9], [-0.3, 0.5]])
    M, _ = M2.polygon_moments(P, 60)
    p, _ = _fast_std_polygon_mass(P[None])
    s = np.sum(M**2)
    assert s <= p[0] * (1 - p[0]) + 1e-14
    assert p[0] * (1 - p[0]) - s < 0.03


def test_mehler_frames():
    rng = np.random.default_rng(5)
    for _ in range(50):
        K = rng.normal(size=(2, 2)) * rng.uniform(0.01, 5)
        MA, MB, r1, r2 = M2.mehler_frames(K)
        # MA and MB whiten: cov(MA z) = I, cov(MB y) = I with y = K z + u
        assert np.allclose(MA @ MA.T, np.eye(2), atol=1e-14)
        assert np.allclose(MB @ (np.eye(2) + K @ K.T) @ MB.T, np.eye(2), atol=1e-13)
        assert np.allclose(MA @ K.T @ MB.T, np.diag([r1, r2]), atol=1e-13)  # E[(MA z)(MB y)^T]
        assert np.linalg.det(MA) > 0 and np.linalg.det(MB) > 0
        assert r1 >= abs(r2) and r1 < 1


# ------------------------------------------------------------ Mehler path
def test_mehler_against_plackett_tight():
    # weakly correlated pairs: the two paths agree within their errors at 1e-14
    zs, wt, K = random_pairs(0.3, 30, seed=21)
    zs2, wt2, K2 = random_pairs(0.1, 30, seed=22, anisotropic=False)
    zs, wt, K = np.concatenate([zs, zs2]), np.concatenate([wt, wt2]), np.concatenate([K, K2])
    m = marginals(zs, wt, K)
    vm, em, ok = CK.mehler_pair_mass(zs, wt, K, np.full(len(K), 1e-14), m)
    vp, ep, _ = CK.plackett_pair_mass(zs, wt, K, np.full(len(K), 1e-14), m)
    assert ok.all()
    assert np.all(np.abs(vm - vp) <= em + ep)
    ps, pse, pt, pte = m
    # the marginals' errors, and the frames' rounding (~1e-14 here), come on top of the tolerance
    assert np.all(em <= 2e-14 + pse * pt + pte * ps + pse * pte)


def test_mehler_bound_is_certified_against_cells():
    # the proven bound covers the measured error, at a tolerance where the
    # truncation bound is what is reported
    zs, wt, K = random_pairs(0.4, 30, seed=31)
    ref, ref_err = std_pair_mass_cells(zs, wt, K, np.full(len(K), 1e-14))
    vm, em, ok = CK.mehler_pair_mass(zs, wt, K, np.full(len(K), 1e-9), marginals(zs, wt, K))
    assert ok.all()
    assert np.all(np.abs(vm - ref) <= em + ref_err)


polys = st.integers(0, 2**32 - 1)


@settings(max_examples=40, deadline=None)
@given(seed=polys, r1=st.floats(0.0, 0.5), tol=st.sampled_from([1e-6, 1e-9, 1e-11]))
def test_mehler_certified_property(seed, r1, tol):
    rng = np.random.default_rng(seed)
    zs = rand_poly(rng, rng.normal(0, 2, 2), rng.uniform(0.3, 3))[None]
    K = rng.normal(size=(2, 2))
    s = np.linalg.norm(K, ord=2)
    k = r1 / np.sqrt(1 - r1 * r1)  # |K| of canonical correlation r1
    K = K * (k / s) if s > 0 else K
    wt = rand_poly(rng, K @ zs[0].mean(axis=0) + rng.normal(0, 1.5, 2), rng.uniform(0.3, 3))[None]
    m = marginals(zs, wt, K[None])
    vm, em, ok = CK.mehler_pair_mass(zs, wt, K[None], np.array([tol]), m)
    vp, ep, _ = CK.plackett_pair_mass(zs, wt, K[None], np.array([1e-13]), m)
    assert ok[0]
    assert abs(vm[0] - vp[0]) <= em[0] + ep[0] + 1e-16
    assert em[0] <= tol


def test_certified_flags():
    zs, wt, K = random_pairs(0.05, 20, seed=41)
    m = marginals(zs, wt, K)
    _, _, cert = CK.std_pair_mass(zs, wt, K, np.full(20, 1e-10), m)
    assert cert.all()  # weak: every value by Mehler
    zs, wt, K = random_pairs(8.0, 20, seed=42)
    _, e, cert = CK.std_pair_mass(zs, wt, K, np.full(20, 1e-10), marginals(zs, wt, K))
    assert not cert.all()  # strong: Plackett, quadrature estimates
