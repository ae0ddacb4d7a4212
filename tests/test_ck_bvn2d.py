"""Tests of the compiled bivariate normal probabilities (``trajrisk._ck._bvn2d``):
Owen's T against scipy and mpmath, the orthant and rectangle probabilities
against Owen's formula on scipy's owens_t and mpmath quadrature (30 digits),
the far tails and |rho| -> 1 included."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from scipy.special import ndtr, owens_t

from trajrisk._ck import _bvn2d as B2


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


def random_rects(rng, n, spread, rmax):
    """n random rectangles [a1, b1] x [a2, b2] (lower limits N(0, spread^2),
    widths exponential of mean 2), correlations uniform in (-rmax, rmax),
    and their probabilities by four Owen corners."""
    a1 = rng.normal(0, spread, n)
    b1 = a1 + rng.exponential(2, n)
    a2 = rng.normal(0, spread, n)
    b2 = a2 + rng.exponential(2, n)
    r = rng.uniform(-rmax, rmax, n)
    return a1, b1, a2, b2, r, owen_upper(a1, a2, r) - owen_upper(b1, a2, r) - owen_upper(a1, b2, r) + owen_upper(b1, b2, r)


def test_bvn_rect_accuracy():
    # the rectangles' absolute error against four Owen corners (the kernel
    # assumes RECT_ERR = 2e-15), and the shared-node corners against four
    # separate bvn_upper calls near |rho| = 1
    rng = np.random.default_rng(1)
    n = 40_000
    a1, b1, a2, b2, r, want = random_rects(rng, n, 3.0, 0.99)
    got = B2.bvn_rect_array(a1, b1, a2, b2, r)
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


def test_rect_truncated_series_within_its_allowance():
    # below |rho| = 0.6 the rectangle is the tetrachoric series, stopped where
    # its proven tail bound meets the caller's allowance (the Plackett kernel
    # gives each node its share of the interval's target): within it of Owen's
    # formula, for every allowance, and no worse than the full series where
    # the allowance is below 1e-17
    n = 20_000
    a1, b1, a2, b2, r, want = random_rects(np.random.default_rng(7), n, 2.0, 0.6)
    full = B2.bvn_rect_array(a1, b1, a2, b2, r)
    used = []
    for tail in (1e-14, 1e-11, 1e-8, 1e-5, 1e-3):
        got = B2.bvn_rect_array(a1, b1, a2, b2, r, np.full(n, tail))
        assert np.max(np.abs(got - want)) <= tail + 1e-15
        used.append(np.max(np.abs(got - full)))
    assert used[-1] > 1e-6  # the series is truncated: the allowance is not an untested path
    assert np.array_equal(B2.bvn_rect_array(a1, b1, a2, b2, r, np.full(n, 1e-30)), full)
    # above |rho| = 0.6 the allowance is not used
    r2 = np.where(r < 0, -1.0, 1.0) * (0.6 + 0.65 * np.abs(r))  # |r2| in [0.6, 0.99]
    assert np.array_equal(B2.bvn_rect_array(a1, b1, a2, b2, r2, np.full(n, 1e-3)), B2.bvn_rect_array(a1, b1, a2, b2, r2))
