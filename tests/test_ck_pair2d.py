"""Tests of the compiled 2D pair kernel (trajrisk._ck): its Owen's T and
bivariate normal CDF (``_bvn2d``) against scipy's Owen's T and mpmath, the Mehler moments against mpmath
quadrature, the Mehler and Plackett paths against each other, the numpy
kernel (oracles.plackett_numpy), the cell oracle (tests/oracles/cell_pairs.py)
and separable boxes (scipy.integrate.quad), and degenerate inputs."""

from __future__ import annotations


import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import ndtr, owens_t
from scipy.spatial import ConvexHull

from trajrisk import _ck as CK
from trajrisk._ck import _bvn2d as B2
from trajrisk._ck import _mehler2d as M2
from trajrisk._ck import _plackett2d as P2
from trajrisk._ck import _polygon2d as G2
from trajrisk._ck import _screen2d as S2
from trajrisk._linalg import RANK_TOL
import oracles.plackett_numpy as PK
from trajrisk.gaussian._frames import chol2 as _chol2
from trajrisk.gaussian._frames import whiten2 as _whiten2
from trajrisk.screening import greedy_skip

from oracles.cell_pairs import _fast_std_polygon_mass, std_pair_mass_cells
from test_plackett import bivariate_rect, box

pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


# ------------------------------------------------------------ bivariate CDF
def owen_upper(h, k, r):
    """P(X > h, Y > k) by Owen's formula (Owen 1956, eq. 3.1) on scipy's owens_t."""
    s = np.sqrt((1 - r) * (1 + r))
    hh = np.where(h == 0, 1e-300, h)
    kk = np.where(k == 0, 1e-300, k)
    lower = (0.5 * (ndtr(-h) + ndtr(-k)) - owens_t(hh, (kk - r * hh) / (hh * s)) - owens_t(kk, (hh - r * kk) / (kk * s))
             - np.where(hh * kk < 0, 0.5, 0.0))  # P(X <= -h, Y <= -k) of (-X, -Y), same correlation
    return lower


def test_rules_are_the_numpy_kernels():
    for r, (x, wk, wg) in enumerate(P2._rules()):
        X, WK, WG = PK.RULES[r]
        assert np.array_equal(x, X) and np.array_equal(wk, WK) and np.array_equal(wg, WG)


def mp_upper(h, k, r):
    """P(X > h, Y > k) = int_h^inf phi(x) Phi((r x - k) / s) dx by mpmath (30 digits)."""
    mpmath.mp.dps = 30
    s = mpmath.sqrt(1 - mpmath.mpf(r) ** 2)
    f = lambda x: mpmath.npdf(x) * mpmath.ncdf((r * x - k) / s)  # noqa: E731
    # break at the step of Phi((r x - k) / s) (x = k / r) and around it
    pts = sorted({h, max(h, 0.0), h + 3.0, h + 10.0} | {x for x in (k / r + d * float(s) for d in (-8, -1, 0, 1, 8)) if x > h})
    return float(mpmath.quad(f, pts + [mpmath.inf]))


def test_owens_t_against_scipy():
    # the compiled Patefield-Tandy T (every method and the a > 1 identity)
    # against scipy's implementation of the same algorithm
    rng = np.random.default_rng(2)
    n = 200_000
    h = rng.normal(0, 3, n)
    a = np.exp(rng.normal(0, 2, n)) * np.sign(rng.normal(size=n))
    assert np.max(np.abs(B2.owens_t_array(h, a) - owens_t(h, a))) < 3e-16


def mp_owens_t(h, a):
    mpmath.mp.dps = 30
    f = lambda x: mpmath.exp(-mpmath.mpf(h) ** 2 * (1 + x * x) / 2) / (1 + x * x)  # noqa: E731
    return float(mpmath.quad(f, [0, a]) / (2 * mpmath.pi))


def test_owens_t_against_mpmath():
    # one point in each of Patefield and Tandy's method regions (T1..T6), and a > 1
    cases = [(0.01, 0.02), (0.05, 0.5), (0.5, 0.05), (0.3, 0.3), (1.0, 0.7), (2.0, 0.1), (2.0, 0.95),
             (3.0, 0.6), (4.0, 0.3), (5.5, 0.05), (6.0, 0.8), (1.5, 0.999995), (8.0, 0.2), (0.7, 3.0), (2.0, 50.0)]
    for h, a in cases:
        got = B2.owens_t_array(np.array([h]), np.array([a]))[0]
        assert abs(got - mp_owens_t(h, a)) < 2e-16, (h, a)


def test_bvn_against_owens_t():
    # Owen's formula on scipy's owens_t is accurate to ~1e-16 away from |rho| = 1
    rng = np.random.default_rng(0)
    n = 200_000
    h = rng.normal(0, 3, n)
    k = rng.normal(0, 3, n)
    r = rng.uniform(-0.99, 0.99, n)
    got = B2.bvn_upper_array(h, k, r)
    assert np.max(np.abs(got - owen_upper(h, k, r))) < 1e-15


@pytest.mark.slow
def test_bvn_near_one_against_mpmath():
    # near |rho| = 1 (Genz's asymptotic branch) Owen's formula itself loses
    # digits (1e-14 at h = k): mpmath instead, on a random sample
    rng = np.random.default_rng(1)
    n = 60
    h = rng.normal(0, 2, n)
    k = np.where(rng.uniform(size=n) < 0.5, h + rng.normal(0, 0.01, n), rng.normal(0, 2, n))
    r = np.sign(rng.normal(size=n)) * (1 - 10 ** rng.uniform(-10, np.log10(0.075), n))
    k = np.where(r < 0, -k, k)  # near the diagonal of the negative case too
    got = B2.bvn_upper_array(h, k, r)
    want = np.array([mp_upper(*a) for a in zip(h, k, r)])
    assert np.max(np.abs(got - want)) < 1e-15


@pytest.mark.slow
def test_bvn_rect_owen_region_against_mpmath():
    # Owen's formula (|rho| >= 0.925): rectangles near the diagonal, where
    # its numerator k - rho h cancels, against four mpmath corners; RECT_ERR
    # of the Plackett path (2e-15) is twice the bound asserted here
    rng = np.random.default_rng(3)
    for _ in range(30):
        r = np.sign(rng.normal()) * (1 - 10 ** rng.uniform(-10, np.log10(0.075)))
        a1 = rng.normal(0, 2)
        b1 = a1 + rng.exponential(1.0)
        a2 = (a1 if r > 0 else -b1) + rng.normal(0, 0.01)
        b2 = a2 + rng.exponential(1.0)
        want = mp_upper(a1, a2, r) - mp_upper(b1, a2, r) - mp_upper(a1, b2, r) + mp_upper(b1, b2, r)
        got = B2.bvn_rect_array(np.array([a1]), np.array([b1]), np.array([a2]), np.array([b2]), np.array([r]))[0]
        assert abs(got - want) < 1e-15, (a1, b1, a2, b2, r, got - want)


# |rho| -> 1, far tails, and the corners of the branches: (h, k, rho, P(X > h, Y > k))
# with the values of mp_upper (30 digits; test_bvn_extremes_reference_values recomputes them)
BVN_EXTREMES = [
    (0.3, -0.2, 0.999999, 0.3820885778110474),
    (-1.0, 2.0, -0.9999999, 0.0),
    (5.0, 5.0, 0.93, 9.275010194822952e-08),
    (-6.0, -6.5, 0.926, 0.9999999989992955),
    (8.0, -8.0, -0.95, 5.017050956203478e-16),
    (1.0, 1.0, 0.75, 0.09045695072001238),
    (2.5, 2.6, 0.999999999999, 0.004661188023718749),
    (-0.5, 0.4, -0.9999999999, 0.03604071966368893),
]


def test_bvn_against_mpmath_extremes():
    for h, k, r, want in BVN_EXTREMES:
        got = B2.bvn_upper_array(np.array([h]), np.array([k]), np.array([r]))[0]
        assert abs(got - want) < 1e-15, (h, k, r, got, want)


@pytest.mark.slow
def test_bvn_extremes_reference_values():
    for h, k, r, want in BVN_EXTREMES:
        assert abs(mp_upper(h, k, r) - want) <= 1e-17 + 1e-15 * want


def test_bvn_rect_accuracy():
    # the rectangles' absolute error against four Owen corners (the kernel
    # assumes RECT_ERR = 2e-15), and the shared-node corners against four
    # separate bvn_upper calls near |rho| = 1
    rng = np.random.default_rng(1)
    n = 40_000
    a1 = rng.normal(0, 3, n)
    b1 = a1 + rng.exponential(2, n)
    a2 = rng.normal(0, 3, n)
    b2 = a2 + rng.exponential(2, n)
    r = rng.uniform(-0.99, 0.99, n)
    got = B2.bvn_rect_array(a1, b1, a2, b2, r)
    want = owen_upper(a1, a2, r) - owen_upper(b1, a2, r) - owen_upper(a1, b2, r) + owen_upper(b1, b2, r)
    assert np.max(np.abs(got - want)) < 1e-15
    # infinite sides (a limit beyond +-9 counts as infinite): P(W1 < b1, W2 > a2), P(W1 > a1, W2 < b2), P(W2 in [a2, b2])
    inf = np.full(n, 40.0)
    U = owen_upper
    assert np.max(np.abs(B2.bvn_rect_array(-inf, b1, a2, inf, r) - (U(-inf, a2, r) - U(b1, a2, r)))) < 1e-15
    assert np.max(np.abs(B2.bvn_rect_array(a1, inf, -inf, b2, r) - (U(a1, -inf, r) - U(a1, b2, r)))) < 1e-15
    assert np.max(np.abs(B2.bvn_rect_array(-inf, inf, a2, b2, r) - (ndtr(b2) - ndtr(a2)))) < 1e-15
    r = np.sign(rng.normal(size=n)) * (1 - 10 ** rng.uniform(-12, -0.5, n))
    U = B2.bvn_upper_array
    got = B2.bvn_rect_array(a1, b1, a2, b2, r)
    assert np.max(np.abs(got - (U(a1, a2, r) - U(b1, a2, r) - U(a1, b2, r) + U(b1, b2, r)))) < 1e-15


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
    # the compiled Plackett path is the numpy algorithm: the same values to rounding
    pl, epl, _ = CK.plackett_pair_mass(zs, wt, K, tol, m)
    assert np.all(np.abs(pl - old) <= 1e-14)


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



# ------------------------------------------------------------ half-plane screen
def test_halfplane_bound_of_boxes_is_owens_formula():
    # far boxes: the half-planes of smallest offset are {z1 >= a} and {y1 >= c},
    # y1 = K[0].z + u1, so the bound is P(z1 >= a, y1 / sd >= c / sd) with
    # correlation K[0, 0] / sd, sd = sqrt(1 + |K[0]|^2)
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, c = rng.uniform(2, 6, 2)
        K = rng.normal(size=(2, 2))
        zs = box(np.array([a, -0.5]), np.array([a + 1, 0.5]))[None]
        sd = np.sqrt(1 + K[0] @ K[0])
        wt = box(np.array([c * sd, -0.5]), np.array([c * sd + 2, 0.5]))[None]
        want = owen_upper(a, c, K[0, 0] / sd)
        got = S2.halfplane_bounds(zs, wt, K[None])[0]
        assert want <= got <= want * (1 + 1e-9) + 1e-14, (got, want)


def _screened_pairs(n, seed):
    """Pairs the screen is for: a polygon far in a tail of z met by a weak
    correlation, or two polygons on opposite sides along K."""
    rng = np.random.default_rng(seed)
    zs, wt, Ks = [], [], []
    for i in range(n):
        u = rng.normal(size=2)
        u /= np.linalg.norm(u)
        K = rng.normal(size=(2, 2)) * rng.uniform(0.2, 3)
        zs.append(rand_poly(rng, u * rng.uniform(3, 7), rng.uniform(0.3, 1.0)))
        side = -1.0 if i % 2 else 1.0  # half of them on the far side of K z's mean
        wt.append(rand_poly(rng, side * K @ u * rng.uniform(2, 5) + rng.normal(0, 1, 2), rng.uniform(0.5, 2.0)))
        Ks.append(K)
    return np.stack(zs), np.stack(wt), np.stack(Ks)


@pytest.mark.parametrize("seed", [1, 2])
def test_screen_agrees_with_the_quadrature(seed):
    zs, wt, K = _screened_pairs(60, seed)
    m = marginals(zs, wt, K)
    tol = np.full(len(K), 1e-10)
    ref, eref, _ = CK.plackett_pair_mass(zs, wt, K, np.full(len(K), 1e-13), m)
    ps, pse, pt, pte = m
    bound = np.minimum(S2.halfplane_bounds(zs, wt, K), S2.product_bounds(zs, wt, K, ps + pse, pt + pte))
    assert np.all(bound >= ref - eref)  # an upper bound
    p, e, cert = CK.std_pair_mass(zs, wt, K, tol, m)
    q, eq, _ = CK.std_pair_mass(zs, wt, K, tol, m, screen=False)
    assert np.all(np.abs(p - ref) <= e + eref) and np.all(np.abs(q - ref) <= eq + eref)
    assert np.all(e <= tol) and np.all(e >= 0)
    # where the screen answered: half the bound, with the other half (and its rounding) as a proven error
    fired = p != q
    assert fired.sum() >= 10 and (~fired).sum() >= 10  # both kinds of pair are tested
    assert np.all(cert[fired]) and np.all(2 * p[fired] <= bound[fired] + 1e-15)
    assert np.all(e[fired] >= p[fired])
    assert np.all(bound[fired] <= 2 * tol[fired] + 1e-15)


def test_random_pairs_screen_bounds_hold():
    for kmag in (0.05, 0.5, 3.0, 30.0):
        zs, wt, K = random_pairs(kmag, 40, seed=int(10 * kmag) + 77)
        ps, pse, pt, pte = m = marginals(zs, wt, K)
        ref, eref, _ = CK.plackett_pair_mass(zs, wt, K, np.full(len(K), 1e-13), m)
        assert np.all(S2.halfplane_bounds(zs, wt, K) >= ref - eref)
        assert np.all(S2.product_bounds(zs, wt, K, ps + pse, pt + pte) >= ref - eref)


def test_product_bound_closed_forms():
    rng = np.random.default_rng(8)
    for _ in range(20):
        zs, wt = (rand_poly(rng, rng.normal(0, 3, 2), rng.uniform(0.3, 2))[None] for _ in range(2))
        pa, pb = rng.uniform(0.01, 1, 2)
        # independent (K = 0): the smaller mass times the other polygon's best half-plane
        best = [min(ndtr(-h) for h in edge_offsets(P)) for P in (zs[0], wt[0])]
        want = min(pa * best[1], pb * best[0])
        got = S2.product_bounds(zs, wt, np.zeros((1, 2, 2)), [pa], [pb])[0]
        assert want <= got <= want * (1 + 1e-11)  # the rounding pads
        # with correlation (the second bound made void by a huge p_B): p_A times
        # min over B's edge lines of the largest P(m.u <= e - m.K z) over z in A,
        # attained at a vertex (no sampled point of A beats the vertices)
        K = rng.normal(size=(2, 2))
        got = S2.product_bounds(zs, wt, K[None], [pa], [1e300])[0]
        pts = rng.dirichlet(np.ones(zs.shape[1]), 200) @ zs[0]  # points of A (convex combinations)
        per_edge = []
        for h, m in zip(edge_offsets(wt[0]), edge_normals(wt[0])):
            at_vertices = ndtr(-h - zs[0] @ (K.T @ m)).max()
            assert np.all(ndtr(-h - pts @ (K.T @ m)) <= at_vertices * (1 + 1e-12))
            per_edge.append(pa * at_vertices)
        assert min(per_edge) <= got <= min(per_edge) * (1 + 1e-11)
        # and the other: z | y ~ N(G y, C), G = K^T (I + K K^T)^-1, C = I - G K
        G = K.T @ np.linalg.inv(np.eye(2) + K @ K.T)
        C = np.eye(2) - G @ K
        got = S2.product_bounds(zs, wt, K[None], [1e300], [pb])[0]
        per_edge = [pb * ndtr((-h - wt[0] @ (G.T @ n)) / np.sqrt(n @ C @ n)).max()
                    for h, n in zip(edge_offsets(zs[0]), edge_normals(zs[0]))]
        assert min(per_edge) <= got <= min(per_edge) * (1 + 1e-9)  # pads of ~1e-12 on arguments near -13


def edge_normals(P):
    E = np.roll(P, -1, axis=0) - P
    L = np.hypot(E[:, 0], E[:, 1])
    return np.stack([E[L > 0, 1], -E[L > 0, 0]], -1) / L[L > 0, None]


def edge_offsets(P):
    """-e for the edge lines {m.x <= e} of a ccw polygon (so that Phi(e) = ndtr(-(-e)))."""
    n = edge_normals(P)
    E = np.roll(P, -1, axis=0) - P
    V = P[np.hypot(E[:, 0], E[:, 1]) > 0]
    return -np.einsum("ij,ij->i", n, V)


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
    zs, wt, K, ok = whiten_pairs(mean, cov, verts, s, t, l, m, cross, RANK_TOL)
    assert ok.any() and not ok.all()
    g = np.flatnonzero(ok)
    l11, l21, l22 = _chol2(cov[s[g]])
    assert np.array_equal(zs[g], _whiten2(verts[l[g]], mean[s[g]], l11, l21, l22))
    bt1 = cross[g, 0, :] / l11[:, None]
    bt2 = (cross[g, 1, :] - l21[:, None] * bt1) / l22[:, None]
    B = np.stack([bt1, bt2], axis=1).transpose(0, 2, 1)
    Cc = cov[t[g]] - B @ np.swapaxes(B, 1, 2)
    Cc = 0.5 * (Cc + np.swapaxes(Cc, 1, 2))
    c11, c21, c22 = _chol2(Cc)
    # equal to rounding (numpy's matmul may fuse the products of B B^T)
    assert np.allclose(wt[g], _whiten2(verts[m[g]], mean[t[g]], c11, c21, c22), rtol=1e-13, atol=1e-13)
    k1 = B[:, 0, :] / c11[:, None]
    assert np.allclose(K[g], np.stack([k1, (B[:, 1, :] - c21[:, None] * k1) / c22[:, None]], axis=1), rtol=1e-13, atol=1e-13)
    assert np.all(_eig2_values(cov[s[~ok]])[0] <= RANK_TOL * np.maximum(_eig2_values(cov[s[~ok]])[1], 0) + 1e-300)


# ------------------------------------------------------------ polygon masses
def test_compiled_polygon_masses_are_the_numpy_ones():
    # branch for branch the numpy function of the oracle (origin inside, outside,
    # on an edge, at a vertex; far edges), and within error of the accurate mass
    from trajrisk.gaussian import std_polygon_mass

    rng = np.random.default_rng(12)
    W = np.stack([rand_poly(rng, rng.normal(0, 4, 2), rng.uniform(0.1, 3)) for _ in range(3000)])
    sq = np.array([[0, -1], [2, -1], [2, 1], [0, 1.0]])
    tri = np.array([[0, 0], [2, 0], [0, 2.0]])
    pad = lambda P: np.concatenate([P, np.repeat(P[-1:], 7 - len(P), axis=0)])  # noqa: E731
    W = np.concatenate([W, np.stack([pad(sq), pad(tri), pad(sq - [1, 0]), pad(sq + [20, 0])])])
    a, ea = _fast_std_polygon_mass(W)
    b, eb = G2.std_polygon_masses(W)
    assert np.all(np.abs(a - b) <= 1e-15) and np.allclose(ea, eb, rtol=0, atol=1e-18)
    ref, eref = std_polygon_mass(W)
    assert np.all(np.abs(b - ref) <= eb + eref)
    # boxes in closed form: the origin on an edge, and inside
    band = ndtr(1) - ndtr(-1)
    assert b[-4] == pytest.approx((ndtr(2) - 0.5) * band, abs=1e-15)
    assert b[-2] == pytest.approx(band * band, abs=1e-15)


@pytest.mark.parametrize("accuracy", [1e-12, 1e-8, 1e-4])
def test_polygon_masses_to_an_accuracy(accuracy):
    # edges whose bound 2 Q(h) is within the accuracy are bounded, not integrated
    from trajrisk.gaussian import std_polygon_mass

    rng = np.random.default_rng(int(-np.log10(accuracy)))
    W = np.stack([rand_poly(rng, rng.normal(0, 4, 2), rng.uniform(0.1, 3)) for _ in range(2000)])
    p, e = G2.std_polygon_masses(W, accuracy)
    ref, eref = std_polygon_mass(W)
    assert np.all(np.abs(p - ref) <= e + eref)
    assert np.all(e <= 1e-14 + 7 * accuracy)
    full, _ = G2.std_polygon_masses(W)
    assert np.any(p != full)  # something was bounded
