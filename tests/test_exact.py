"""trajrisk._exact: error-free sums and products against exact rationals
(fractions), the accurate determinant and conditional covariance against
mpmath at 60 digits."""

from __future__ import annotations

from fractions import Fraction

import mpmath as mp
import numpy as np
from hypothesis import given, settings, strategies as st

from trajrisk._exact import det2_accurate, schur2_accurate, two_product, two_sum

EPS = np.finfo(float).eps
finite = st.floats(min_value=-1e150, max_value=1e150, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(finite, finite)
def test_two_sum_and_two_product_are_exact(a, b):
    s, e = two_sum(np.float64(a), np.float64(b))
    assert Fraction(float(s)) + Fraction(float(e)) == Fraction(a) + Fraction(b)
    p, e = two_product(np.float64(a), np.float64(b))
    if a == 0 or b == 0 or abs(a * b) > 1e-280:  # (exact barring underflow)
        assert Fraction(float(p)) + Fraction(float(e)) == Fraction(a) * Fraction(b)


def test_det2_accurate_however_close_to_singular():
    rng = np.random.default_rng(0)
    a, d = rng.uniform(0.5, 2, 500), rng.uniform(0.5, 2, 500)
    b = np.sqrt(a * d) * (1 - 10.0 ** rng.uniform(-15, 0, 500))  # det from 1e-15 of a d up
    c = b * (1 + 1e-3 * rng.normal(size=500))
    scale = 2.0 ** rng.integers(-500, 500, 500)  # scaled exactly: no over- or underflow either
    got = det2_accurate(a * scale, d * scale, b * scale, c * scale)
    for i in range(500):
        want = Fraction(a[i] * scale[i]) * Fraction(d[i] * scale[i]) - Fraction(b[i] * scale[i]) * Fraction(c[i] * scale[i])
        assert abs(Fraction(float(got[i])) - want) <= 2 * EPS * abs(want) + 3 * EPS**2 * Fraction(a[i] * d[i] * scale[i] ** 2)


def test_schur2_accurate_near_full_correlation():
    """S_t - S_ts S_s^-1 S_st within 2 eps of |C| at conditional variances
    down to 1e-10 of the marginal ones (where double precision keeps none
    of its digits)."""
    rng = np.random.default_rng(1)
    N = 200
    L = rng.normal(size=(N, 2, 2))
    S_s = L @ np.swapaxes(L, 1, 2) + 1e-3 * np.eye(2)
    M = np.eye(2) + 0.01 * rng.normal(size=(N, 2, 2))
    S_t = M @ S_s @ np.swapaxes(M, 1, 2) + np.exp(rng.uniform(np.log(1e-10), 0, N))[:, None, None] * np.eye(2)
    S_t = 0.5 * (S_t + np.swapaxes(S_t, 1, 2))
    X = S_s @ np.swapaxes(M, 1, 2)
    C = schur2_accurate(S_s, S_t, X)
    assert np.array_equal(C, np.swapaxes(C, 1, 2))
    with mp.workdps(60):
        for n in range(N):
            Ss, St, Xn = (mp.matrix(x.tolist()) for x in (S_s[n], S_t[n], X[n]))
            Cx = St - Xn.T * Ss**-1 * Xn
            nrm = max(abs(v) for v in Cx)
            assert max(abs(Cx[i, j] - C[n, i, j]) for i in range(2) for j in range(2)) <= 2 * EPS * nrm, n


def test_solve2_accurate_however_ill_conditioned():
    # L = [[l11, 0], [l21, l22]] of a covariance with condition numbers to 1e16
    # (l22 / l11 down to 1e-8), points along its long axis, where a - m - l21 y1
    # cancels: each y within 4 ulps of the exact L^-1 (a - m) of the given doubles
    from trajrisk._exact import solve2_accurate

    rng = np.random.default_rng(3)
    n = 400
    l11 = rng.uniform(0.5, 2, n)
    l21 = rng.uniform(-2, 2, n)
    l22 = l11 * 10.0 ** rng.uniform(-8, -1.3, n)  # (at 8 l22 >= l11 + |l21| the plain solve: below)
    m1, m2 = rng.normal(size=n), rng.normal(size=n)
    y1 = rng.normal(size=n) * 3
    a1 = m1 + l11 * y1
    a2 = m2 + l21 * y1 + l22 * rng.normal(size=n)  # on the long axis but for l22
    g1, g2 = solve2_accurate(a1, a2, m1, m2, l11, l21, l22)
    F = Fraction
    for i in range(n):
        w1 = (F(a1[i]) - F(m1[i])) / F(l11[i])
        w2 = ((F(a2[i]) - F(m2[i])) - F(l21[i]) * w1) / F(l22[i])
        assert abs(F(float(g1[i])) - w1) <= 2 * EPS * abs(w1)
        assert abs(F(float(g2[i])) - w2) <= 4 * EPS * abs(w2) + 4 * EPS * abs(w1) * F(abs(l21[i])) / F(l22[i]) * EPS, i
    # plain double loses digits like l11 / l22 there
    p2 = ((a2 - m2) - l21 * ((a1 - m1) / l11)) / l22
    assert np.max(np.abs(p2 - g2) / np.abs(g2)) > 1e-10
    # well-conditioned L: the plain solve, within 16 ulps of the whitened scale
    l22 = (l11 + np.abs(l21)) * rng.uniform(0.125, 2, n)
    a2 = m2 + l21 * y1 + l22 * rng.normal(size=n)
    g1, g2 = solve2_accurate(a1, a2, m1, m2, l11, l21, l22)
    for i in range(n):
        w1 = (F(a1[i]) - F(m1[i])) / F(l11[i])
        w2 = ((F(a2[i]) - F(m2[i])) - F(l21[i]) * w1) / F(l22[i])
        assert abs(F(float(g2[i])) - w2) <= 16 * EPS * (abs(w1) + abs(w2)), i
