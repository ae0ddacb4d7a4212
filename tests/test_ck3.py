"""The compiled 3D kernels (trajrisk._ck3): closed forms, mpmath, today's
numpy kernels and Monte Carlo."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from mpmath import mp, mpf, ncdf, npdf, quad
from scipy.special import owens_t

from trajrisk import _ck3
from trajrisk._ck3._special import owens_t_py
from trajrisk.gaussian import polytope_mass_3d
from trajrisk.geometry import Polytope

from oracles.plackett3d_numpy import pair_mass_plackett_3d
from oracles.product_pairs import check_product_pair
from oracles.slicing3d import _polytope_edges, _std_polytope_mass_3d

LO = np.array([0.3, 0.3, 0.0])
HI = np.array([0.5, 0.5, 0.6])
BOX = Polytope.box(LO, HI)


def _rotation(seed):
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _rotated_box(seed, center=(0.4, 0.4, 0.3), half=(0.1, 0.15, 0.2)):
    R = _rotation(seed)
    corners = np.array(np.meshgrid(*[[-h, h] for h in half], indexing="ij")).reshape(3, -1).T
    return Polytope.from_vertices(corners @ R.T + np.asarray(center))


def _box_exact(m, sd, lo=LO, hi=HI):
    """Product of 1D normal probabilities, each from the tail it lies in (mpmath)."""
    mp.dps = 40
    r = mpf(1)
    for k in range(3):
        a, b = mpf(lo[k] - m[k]) / sd[k], mpf(hi[k] - m[k]) / sd[k]
        r *= (ncdf(b) - ncdf(a)) if b < 0 else (ncdf(-a) - ncdf(-b))
    return float(r)


def _rect(a1, b1, a2, b2, r):
    """P(X in [a1, b1], Y in [a2, b2]), correlation r (mpmath quadrature)."""
    mp.dps = 20
    s = mp.sqrt(1 - mpf(r) ** 2)
    return quad(lambda x: npdf(x) * (ncdf((b2 - r * x) / s) - ncdf((a2 - r * x) / s)), [a1, (a1 + b1) / 2, b1])


def _upper_owen(h, k, r):
    """P(X > h, Y > k), correlation r, by Owen's formula (Owen 1956, eq. 3.1) on scipy's owens_t."""
    from scipy.special import ndtr, owens_t

    s = np.sqrt((1 - r) * (1 + r))
    h = 1e-300 if h == 0 else h
    k = 1e-300 if k == 0 else k
    return float(0.5 * (ndtr(-h) + ndtr(-k)) - owens_t(h, (k - r * h) / (h * s)) - owens_t(k, (h - r * k) / (k * s))
                 - (0.5 if h * k < 0 else 0.0))


def _rect_owen(a1, b1, a2, b2, r):
    """P(X in [a1, b1], Y in [a2, b2]), correlation r."""
    return _upper_owen(a1, a2, r) - _upper_owen(b1, a2, r) - _upper_owen(a1, b2, r) + _upper_owen(b1, b2, r)


def test_rect_owen_is_the_quadrature():
    for args in [(-1.0, 0.5, -0.3, 2.0, 0.4), (0.2, 1.1, -2.0, -0.1, -0.45), (-3.0, 3.0, 1.0, 4.0, 0.1)]:
        assert abs(_rect_owen(*args) - float(_rect(*map(mpf, args)))) < 1e-15


# ------------------------------------------------------------------ Owen's T
def _owens_t_mpmath(h, a):
    """T(h, a) = 1/(2 pi) int_0^a exp(-h^2 (1 + x^2) / 2) / (1 + x^2) dx by mpmath, in
    y = h x (h > 0): exp(-h^2/2) / (2 pi h) int_0^{a h} exp(-y^2/2) / (1 + y^2/h^2) dy."""
    mp.dps = 30
    if h == 0.0:
        return mp.atan(mpf(a)) / (2 * mp.pi)
    H, top = mpf(h), mpf(a) * mpf(h)
    pts = [mpf(0)] + [mpf(k) for k in range(1, 12) if k < top] + [min(top, mpf(40))]
    return mp.exp(-H * H / 2) / (2 * mp.pi * H) * quad(lambda y: mp.exp(-y * y / 2) / (1 + y * y / (H * H)), pts)


_OWENS_T_REFS = Path(__file__).parent / "data" / "owens_t_mpmath.json"


@pytest.mark.slow
def test_owens_t_reference_values():
    for h, a, ref in json.loads(_OWENS_T_REFS.read_text())["values"]:
        want = _owens_t_mpmath(h, a)
        assert abs(mpf(ref) - want) <= mpf(10) ** -22 * abs(want)


def test_owens_t_against_mpmath_and_scipy():
    # against mpmath's values at 30 digits (stored; the slow suite recomputes them)
    worst = 0.0
    for h, a, ref in json.loads(_OWENS_T_REFS.read_text())["values"]:
        ref = float(ref)
        if ref > 1e-300:
            worst = max(worst, abs(owens_t_py(h, a) - ref) / ref)
            assert owens_t_py(h, -a) == -owens_t_py(h, a)
    assert worst < 5e-13
    # scipy agrees where it is accurate (it loses relative accuracy for tiny a and large h)
    hs, as_ = np.meshgrid(np.linspace(0, 8, 33), np.linspace(-3, 3, 25))
    ours = np.array([owens_t_py(h, a) for h, a in zip(hs.ravel(), as_.ravel())])
    assert np.allclose(ours, owens_t(hs.ravel(), as_.ravel()), rtol=1e-12, atol=1e-300)


# ---------------------------------------------------------------------- p_t
def test_box_masses_match_products_of_1d_probabilities():
    rng = np.random.default_rng(2)
    m = rng.uniform(-0.3, 1.1, (60, 3))
    sd = np.exp(rng.uniform(np.log(0.02), np.log(0.4), (60, 3)))
    p, err = _ck3.polytope_mass(m, np.stack([np.diag(s**2) for s in sd]), BOX)
    exact = np.array([_box_exact(a, b) for a, b in zip(m, sd)])
    assert np.all(np.abs(p - exact) <= err)
    # full relative accuracy within about 10 sigma of the box
    near = exact > 1e-20
    assert np.all(np.abs(p - exact)[near] <= 1e-14 * exact[near])
    assert np.all(err[exact < 1e-4] <= 1e-17)
    assert np.all(err[near] <= 1e-12 * exact[near])


def _check_near_singular(seeds, k, rel=1e-10):
    """Within the error bound of the exact mass of the given doubles
    (tests/oracles/exact_boxes.py), and the bound informative (at most
    ``rel`` of the mass, plus 1e-14)."""
    from oracles.exact_boxes import dyadic_parallelepiped

    worst = 0.0
    for seed in seeds:
        m, S, V, exact = dyadic_parallelepiped(seed, k)
        p, err = polytope_mass_3d(m[None], S[None], Polytope.from_vertices(V))
        assert abs(p[0] - exact) <= err[0], (seed, k, np.linalg.cond(S), p[0], exact, err[0])
        assert err[0] <= rel * exact + 1e-14, (seed, k, err[0], exact)
        worst = max(worst, abs(p[0] - exact) / err[0])
    return worst


@pytest.mark.parametrize("k", [4, 10])
def test_masses_under_near_singular_covariances(k):
    # condition numbers 1e2 to 1e10: the whitening in double precision was
    # off by up to 90 (k = 4) and 3e5 (k = 10) times the error bound, before
    # it was computed in double-double and the facets' slack counted
    _check_near_singular(range(12), k)


@pytest.mark.slow
@pytest.mark.parametrize("k", [4, 7, 10])
def test_masses_under_near_singular_covariances_many(k):
    # thin polytopes (2^-k across) have facets that tilt by more than an
    # ulp: their slack makes the bound up to 6e-7 of the mass at k = 10.
    # (From k = 13 on, condition numbers pass 1e12 = RANK_TOL and the
    # covariance counts as singular: not a whitening question.)
    assert _check_near_singular(range(100), k, rel=1e-6) <= 1.0


def test_facet_slack_is_zero_on_exact_facets_and_bounds_rounded_ones():
    from fractions import Fraction

    assert np.all(_ck3.facet_slack(_ck3.topology(BOX)) <= 1e-30)
    rng = np.random.default_rng(5)
    for _ in range(10):
        A = rng.normal(size=(3, 3))
        A[2] = A[0] + A[1] + 1e-6 * rng.normal(size=3)  # thin: its facets tilt by more than an ulp
        cube = np.array([[(j >> c) & 1 for c in range(3)] for j in range(8)], dtype=float)
        P = Polytope.from_vertices(cube @ A.T + rng.normal(size=3))
        top = _ck3.topology(P)
        slack = _ck3.facet_slack(top)
        for f in range(len(top.b)):
            for v in top.fvert[top.fstart[f] : top.fstart[f + 1]]:
                r = sum(Fraction(a) * Fraction(x) for a, x in zip(top.A[f], top.vertices[v])) - Fraction(top.b[f])
                assert abs(r) <= slack[f]


@pytest.mark.parametrize("m", [[0.2, 0.4, 0.6], [0.4, 0.4, 0.6], [0.2, 0.3, 0.6], [0.3, 0.3, 0.6]])
def test_mean_near_a_facet_plane_edge_or_vertex(m):
    # within 1e-13 to 1e-8 of a facet's plane (beside the box, above a face,
    # on an edge's line, at a vertex) the masses move by no more than the
    # offset allows (the density is at most 1 / sqrt(2 pi) per unit of
    # whitened distance, sd 0.05); the panels stop at the rounding of the
    # integrand's first factor instead of bisecting to depth 30 (28 s for
    # one mass before: benchmarks/bench_3d_boundary.py)
    S = np.diag([0.05, 0.05, 0.05]) ** 2
    box = Polytope.box([0.3, 0.3, 0.0], [0.5, 0.5, 0.6])
    p0, e0 = polytope_mass_3d(np.asarray(m, float)[None], S[None], box)
    for dz in (1e-13, 1e-10, 1e-8):
        p, e = polytope_mass_3d(np.add(m, [0, 0, dz])[None], S[None], box)
        assert abs(p[0] - p0[0]) <= dz / 0.05 * 0.4 + e[0] + e0[0], (m, dz, p[0], p0[0])
        assert e[0] <= 1e-13


def test_far_tail_relative_accuracy():
    # a box 10 to 30 standard deviations away: the relative error stays near eps * distance^2
    for dist in (10.0, 20.0, 30.0):
        m = np.array([0.4, 0.4, 0.6 + dist * 0.01])
        sd = np.array([0.05, 0.05, 0.01])
        p, err = _ck3.polytope_mass(m[None], np.diag(sd**2)[None], BOX)
        exact = _box_exact(m, sd)
        assert abs(p[0] - exact) <= err[0] <= 1e-11 * exact
        assert abs(p[0] - exact) <= 1e-12 * exact


def test_origin_on_the_boundary():
    # mean at a corner, on an edge, on a facet of a box, diagonal covariance: closed forms
    sd = np.array([0.1, 0.07, 0.2])
    cov = np.diag(sd**2)[None]
    for m in ([0.3, 0.3, 0.0], [0.3, 0.4, 0.0], [0.4, 0.4, 0.6], [0.5, 0.5, 0.6]):
        m = np.array(m, dtype=float)
        p, err = _ck3.polytope_mass(m[None], cov, BOX)
        assert abs(p[0] - _box_exact(m, sd)) <= err[0] + 1e-15


def test_rotated_polytopes_match_the_slicing_kernel_and_monte_carlo():
    rng = np.random.default_rng(5)
    for seed in range(3):
        P = _rotated_box(seed)
        tet = Polytope.from_vertices([[0.6, 0.3, 0.3], [0.8, 0.35, 0.4], [0.7, 0.5, 0.35], [0.7, 0.4, 0.6]])
        for poly in (P, tet):
            A = rng.normal(size=(3, 3)) * 0.08
            cov = A @ A.T + 0.002 * np.eye(3)
            m = rng.uniform(0.3, 0.7, 3)
            p, err = _ck3.polytope_mass(m[None], cov[None], poly)
            L = np.linalg.cholesky(cov)
            Z = (poly.vertices - m) @ np.linalg.inv(L).T
            q, qe = _std_polytope_mass_3d(Z[None], _polytope_edges(poly.vertices))
            assert abs(p[0] - q[0]) <= err[0] + qe[0]
            x = rng.multivariate_normal(m, cov, size=400_000)
            f = poly.contains(x).mean()
            assert abs(f - p[0]) <= 5 * math.sqrt(max(f * (1 - f), 1e-6) / x.shape[0]) + err[0]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 2.0), min_size=3, max_size=3), st.floats(0.005, 1.0), st.integers(0, 10**6))
def test_mass_is_a_probability_with_nonnegative_error(m, scale, seed):
    A = np.random.default_rng(seed).normal(size=(3, 3)) * scale
    cov = A @ A.T + 1e-4 * scale**2 * np.eye(3)
    p, err = _ck3.polytope_mass(np.array([m]), cov[None], _rotated_box(seed % 7))
    assert 0.0 <= p[0] <= 1.0 and err[0] >= 0.0 and np.isfinite(err[0])


# ------------------------------------------------------------------ moments
def _he(k, x):
    a, b = mpf(1), x
    if k == 0:
        return a
    for n in range(2, k + 1):
        a, b = b, x * b - (n - 1) * a
    return b


def test_moments_match_mpmath_on_a_box():
    # H(i, j, k) of a box under a diagonal covariance is a product of 1D moments,
    # int_l^u phi He_k = phi(l) He_{k-1}(l) - phi(u) He_{k-1}(u)
    mp.dps = 50
    m = np.array([0.35, 0.2, 0.5])
    sd = np.array([0.1, 0.08, 0.15])
    N = 30
    cov = np.diag(sd**2)[None]
    p, _ = _ck3.polytope_mass(m[None], cov, BOX)
    H, beta = _ck3.hermite_moments(m[None], cov, BOX, p, N)
    lo, hi = (LO - m) / sd, (HI - m) / sd

    def mom1(c, k):
        l, u = mpf(lo[c]), mpf(hi[c])
        return ncdf(u) - ncdf(l) if k == 0 else npdf(l) * _he(k - 1, l) - npdf(u) * _he(k - 1, u)

    tab = [[mom1(c, k) for k in range(N + 1)] for c in range(3)]
    worst = 0.0
    for n in range(N + 1):
        for mm in range(n + 1):
            for k in range(mm + 1):
                j, i = mm - k, n - mm
                idx = n * (n + 1) * (n + 2) // 6 + (j + k) * (j + k + 1) // 2 + k
                scale = math.sqrt(math.factorial(i) * math.factorial(j) * math.factorial(k))
                worst = max(worst, abs(H[0, idx] - float(tab[0][i] * tab[1][j] * tab[2][k])) / scale)
    assert worst < 1e-16
    assert beta.sum() <= p[0] * (1 + 1e-12)


def test_moments_generate_shifted_masses():
    # sum_alpha H(alpha) u^alpha / alpha! = P(z + u in P), z ~ N(0, I): for a rotated box
    rng = np.random.default_rng(1)
    P = _rotated_box(3)
    A = rng.normal(size=(3, 3)) * 0.06
    cov = A @ A.T + 0.003 * np.eye(3)
    m = np.array([0.45, 0.35, 0.3])
    N = 24
    p, _ = _ck3.polytope_mass(m[None], cov[None], P)
    H, _ = _ck3.hermite_moments(m[None], cov[None], P, p, N)
    u = np.array([0.3, -0.2, 0.25])
    s = 0.0
    for n in range(N + 1):
        for mm in range(n + 1):
            for k in range(mm + 1):
                j, i = mm - k, n - mm
                idx = n * (n + 1) * (n + 2) // 6 + (j + k) * (j + k + 1) // 2 + k
                s += H[0, idx] * u[0] ** i * u[1] ** j * u[2] ** k / (math.factorial(i) * math.factorial(j) * math.factorial(k))
    L = np.linalg.cholesky(cov)
    shifted, _ = _ck3.polytope_mass((m + L @ u)[None], cov[None], P)
    assert abs(s - shifted[0]) < 1e-14


# -------------------------------------------------------------------- pairs
def _pairs(mean, cov, cross, polys, tol=1e-12):
    """p_01 of one step pair through pair_masses (each obstacle pair)."""
    L = len(polys)
    pl = np.empty((2, L))
    el = np.empty((2, L))
    for j, P in enumerate(polys):
        pl[:, j], el[:, j] = _ck3.polytope_mass(mean, cov, P)
    ll, mm = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    ll, mm = ll.ravel(), mm.ravel()
    n = ll.size
    return _ck3.pair_masses(mean, cov, polys, np.zeros(n, int), np.ones(n, int), ll, mm, np.repeat(cross[None], n, 0),
                            np.full(n, tol), pl, el, singular=None)


def test_mehler_matches_products_of_bivariate_rectangles():
    # boxes, diagonal covariances and a diagonal cross-covariance: a product of
    # three bivariate rectangle probabilities
    ms, sds = np.array([0.35, 0.25, 0.55]), np.array([0.1, 0.08, 0.15])
    mt, sdt = np.array([0.42, 0.33, 0.62]), np.array([0.09, 0.1, 0.12])
    r = np.array([0.3, -0.2, 0.45])
    mean = np.stack([ms, mt])
    cov = np.stack([np.diag(sds**2), np.diag(sdt**2)])
    cross = np.diag(r * sds * sdt)
    p, err, cert = _pairs(mean, cov, cross, [BOX], tol=1e-11)
    exact = 1.0
    for c in range(3):
        exact *= _rect(mpf((LO[c] - ms[c]) / sds[c]), mpf((HI[c] - ms[c]) / sds[c]),
                       mpf((LO[c] - mt[c]) / sdt[c]), mpf((HI[c] - mt[c]) / sdt[c]), mpf(r[c]))
    assert cert[0] and abs(p[0] - float(exact)) <= err[0] <= 1e-11


def _pair_case(rho):
    rng = np.random.default_rng(3)
    polys = [_rotated_box(1, center=(0.4, 0.4, 0.3)), _rotated_box(2, center=(0.62, 0.42, 0.35), half=(0.08, 0.1, 0.12))]
    mean = np.array([[0.5, 0.42, 0.33], [0.52, 0.4, 0.36]])
    A = rng.normal(size=(3, 3)) * 0.05
    S = A @ A.T + 0.002 * np.eye(3)
    return polys, mean, np.stack([S, 1.1 * S]), rho * np.sqrt(1.1) * S


def test_pairs_match_a_product_of_rectangles_in_disguise():
    # canonical correlations (0.994, 0.984, -0.021), boxes mapped by general
    # matrices (tests/oracles/product_pairs.py): QUADPACK's scaled estimate of
    # |K15 - G7| reported an error too small at tol = 1e-11 (0.41e-12 for an
    # error of 0.49e-12); 16 of the first 60 seeds failed somewhere between
    # tol = 1e-13 and 1e-11
    check_product_pair(57, 3, tols=(1e-12, 3e-12, 1e-11))


@pytest.mark.slow
@pytest.mark.parametrize("seeds", [range(0, 20), range(20, 40)])
def test_pairs_match_products_of_rectangles_at_every_tolerance(seeds):
    for seed in seeds:
        check_product_pair(seed, 3)


@pytest.mark.parametrize("rho", [0.3, 0.9])
def test_pairs_match_monte_carlo(rho):
    # rotated boxes, a weakly (Mehler, certified) and a strongly (Plackett) correlated step pair
    polys, mean, cov, cross = _pair_case(rho)
    p, err, cert = _pairs(mean, cov, cross, polys, tol=1e-10)
    assert cert.all() == (rho < 0.5)
    joint = np.block([[cov[0], cross], [cross.T, cov[1]]])
    x = np.random.default_rng(11).multivariate_normal(mean.ravel(), joint, size=400_000)
    for k, (a, b) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        f = (polys[a].contains(x[:, :3]) & polys[b].contains(x[:, 3:])).mean()
        assert abs(f - p[k]) <= 5 * math.sqrt(max(f * (1 - f), 1e-6) / x.shape[0]) + err[k]


@pytest.mark.slow
@pytest.mark.parametrize("rho", [0.3, 0.9])
def test_pairs_match_the_numpy_kernel(rho):
    polys, mean, cov, cross = _pair_case(rho)
    p, err, _ = _pairs(mean, cov, cross, polys, tol=1e-10)
    for k, (a, b) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        marg = polytope_mass_3d(mean[:1], cov[:1], polys[a]) + polytope_mass_3d(mean[1:], cov[1:], polys[b])
        q, qe = pair_mass_plackett_3d(mean[:1], cov[:1], polys[a], mean[1:], cov[1:], polys[b], cross[None], np.array([1e-10]), marg)
        assert abs(p[k] - q[0]) <= err[k] + qe[0]


@settings(max_examples=15, deadline=None)
@given(st.floats(-0.45, 0.45), st.floats(-0.45, 0.45), st.floats(-0.45, 0.45), st.floats(0.03, 0.2), st.integers(0, 10**6))
def test_certified_mehler_bounds_hold(r1, r2, r3, sd, seed):
    # diagonal case against the closed form: any certified value is within its bound
    rng = np.random.default_rng(seed)
    ms, mt = rng.uniform(0.2, 0.7, 3), rng.uniform(0.2, 0.7, 3)
    r = np.array([r1, r2, r3])
    mean = np.stack([ms, mt])
    cov = np.stack([np.eye(3) * sd**2, np.eye(3) * sd**2])
    p, err, cert = _pairs(mean, cov, np.diag(r) * sd**2, [BOX], tol=1e-9)
    assert 0.0 <= p[0] <= 1.0 and err[0] >= 0.0
    if cert[0]:
        # the closed form: a product of bivariate rectangles, each by Owen's
        # formula on scipy's owens_t (within a few 1e-16; mpmath took seconds)
        exact = 1.0
        for c in range(3):
            exact *= _rect_owen((LO[c] - ms[c]) / sd, (HI[c] - ms[c]) / sd, (LO[c] - mt[c]) / sd, (HI[c] - mt[c]) / sd, r[c])
        assert abs(p[0] - exact) <= err[0] + 1e-14


AERIAL = """
workspace: {low: [0, 0, 0], high: [1, 1, 1]}
obstacles:
  - box: {low: [0.3, 0.3, 0.0], high: [0.5, 0.5, 0.6]}
  - vertices: [[0.7, 0.5, 0.2], [0.85, 0.65, 0.2], [0.7, 0.8, 0.2], [0.55, 0.65, 0.2],
               [0.7, 0.5, 1.0], [0.85, 0.65, 1.0], [0.7, 0.8, 1.0], [0.55, 0.65, 1.0]]
plan: {waypoints: [[0.1, 0.1, 0.62], [0.86, 0.45, 0.62], [0.9, 0.9, 0.5]], step: 0.03}
noise: {Z: 1.5e-2, V: 1.5e-2}
"""


@pytest.mark.slow
def test_aerial_variant_against_monte_carlo():
    # noise x3, a plan clipping the first box's top, the second box rotated by 45 degrees:
    # every p_t and p_st within its error plus 5 standard errors of Monte Carlo
    import yaml

    from trajrisk.events import event_probabilities
    from trajrisk.scenario import parse_scenario

    sc = parse_scenario(yaml.safe_load(AERIAL))
    dist, env = sc.distribution(), sc.environment
    ev = event_probabilities(dist, env, pairs="all")
    n = 1_000_000
    hit = np.zeros((n, dist.steps), dtype=bool)
    for k in range(0, n, 100_000):
        hit[k : k + 100_000] = env.in_collision(dist.sample(100_000, rng=k))
    h = hit.astype(float)
    emp = h.T @ h / n
    # the binomial standard error under the hypothesis tested (the computed value), not the
    # empirical one, which shrinks exactly where a small count falls short (52 hits against 90
    # expected once in these 2025 entries: 4.0 SE by the model's SE, 5.2 by the empirical one)
    p0 = np.clip(ev.p_pair, 0.0, 1.0)
    se = np.sqrt(np.maximum(p0 * (1 - p0), 1 / n) / n)
    assert np.all(np.abs(emp - ev.p_pair) <= ev.p_pair_err + 5 * se)
