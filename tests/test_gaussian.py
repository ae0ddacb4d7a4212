"""Tests of the Gaussian polytope-mass kernels against independent references:
scipy.integrate (adaptive quadrature), mpmath (far tails), closed forms
(boxes, 1D intervals, exact identities of Owen's T) and Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import ConvexHull
from scipy.stats import norm

from trajrisk import gaussian as G
from trajrisk.gaussian._owens import corner_wedge, owens_t_rel
from trajrisk.geometry import Polytope

import mpmath as mp  # test extra: the high-precision reference of the far tails

# the adaptive references sometimes warn that rounding limits them (at 1e-16)
pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


# ------------------------------------------------------------------ helpers
def rand_convex(rng, center=(0.0, 0.0), scale=1.0):
    k = int(rng.integers(3, 9))
    P = np.asarray(center) + rng.normal(size=(k, 2)) * scale
    return P[ConvexHull(P).vertices]  # ccw


def rand_cov(rng, lo=0.05, hi=2.0):
    A = rng.normal(size=(2, 2))
    return A @ A.T * rng.uniform(lo, hi) + lo * np.eye(2)


def envelopes(W):
    """Lower/upper boundary functions of a ccw polygon W (k, 2) and its x-breakpoints."""
    e = np.roll(W, -1, axis=0) - W

    def env(x):
        lo, hi = -np.inf, np.inf
        for i in range(len(W)):
            if e[i, 0] > 0:
                lo = max(lo, W[i, 1] + e[i, 1] / e[i, 0] * (x - W[i, 0]))
            elif e[i, 0] < 0:
                hi = min(hi, W[i, 1] + e[i, 1] / e[i, 0] * (x - W[i, 0]))
        return lo, hi

    return env, np.unique(W[:, 0])


def ref_mass(m, S, V):
    """Adaptive scipy.integrate.quad over x-slabs of the whitened polygon of
    phi(x) (Phi(hi(x)) - Phi(lo(x)))."""
    L = np.linalg.cholesky(S)
    W = np.linalg.solve(L, (V - m).T).T
    env, xs = envelopes(W)
    tot = 0.0
    for a, b in zip(xs[:-1], xs[1:]):
        f = lambda x: norm.pdf(x) * (norm.cdf(env(x)[1]) - norm.cdf(env(x)[0]))  # noqa: E731
        tot += integrate.quad(f, a, b, epsabs=1e-16, epsrel=1e-14, limit=200)[0]
    return tot


def mp_std_mass(W, dps=25):
    """mpmath reference of the standard normal mass of a ccw polygon W (relative
    accuracy in the far tail: differences of Phi taken on the small side)."""
    mp.mp.dps = dps
    env, xs = envelopes(W)

    def f(x):
        lo, hi = env(float(x))
        lo, hi = mp.mpf(lo), mp.mpf(hi)
        d = mp.ncdf(-lo) - mp.ncdf(-hi) if lo >= 0 else mp.ncdf(hi) - mp.ncdf(lo)
        return mp.npdf(x) * d

    tot = mp.mpf(0)
    rmax = float(np.abs(W).max())
    for a, b in zip(xs[:-1], xs[1:]):
        # the integrand varies on the scale 1 / distance: subdivide accordingly
        pts = list(mp.linspace(mp.mpf(a), mp.mpf(b), int(6 + 3 * (b - a) * rmax)))
        tot += mp.quad(f, pts)
    return tot


EPSABS = 2e-13


def ref_pair(ms, Ss, Vs, mt, St, Vt, X):
    """dblquad of phi_2(z) P(x_t in Vt | z) over the whitened polygon of x_s
    (the conditioned integrand), inner by polygon_mass
    (itself checked against scipy.integrate above)."""
    L = np.linalg.cholesky(Ss)
    W = np.linalg.solve(L, (Vs - ms).T).T
    B = X.T @ np.linalg.inv(L).T
    C = St - B @ B.T

    def f(y, x):
        z = np.array([x, y])
        p, _ = G.polygon_mass((mt + B @ z)[None], C[None], Vt[None])
        return norm.pdf(x) * norm.pdf(y) * p[0]

    env, xs = envelopes(W)
    tot = 0.0
    for a, b in zip(xs[:-1], xs[1:]):
        if b - a < 1e-13:
            continue
        tot += integrate.dblquad(f, a, b, lambda x: env(x)[0], lambda x: env(x)[1], epsabs=EPSABS, epsrel=1e-12)[0]
    return tot


def rand_pair(rng, rho_max):
    """Random pair of 2D Gaussians with canonical correlations up to rho_max."""
    Ss, St = rand_cov(rng, 0.2, 1.0), rand_cov(rng, 0.2, 1.0)
    Ls, Lt = np.linalg.cholesky(Ss), np.linalg.cholesky(St)
    Q, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    rho = rng.uniform(0, rho_max, size=2)
    X = Ls @ np.diag(rho) @ Q @ Lt.T  # E[(x_s)(x_t)^T]
    ms, mt = rng.normal(size=2) * 0.5, rng.normal(size=2) * 0.5
    Vs = rand_convex(rng, rng.normal(size=2) * 0.7, rng.uniform(0.4, 1.5))
    Vt = rand_convex(rng, rng.normal(size=2) * 0.7, rng.uniform(0.4, 1.5))
    return ms, Ss, Vs, mt, St, Vt, X


# ------------------------------------------------------------- Owen's T parts
@pytest.mark.parametrize("h", [0.5, 3.0, 7.5, 12.0, 25.0])
def test_owens_t_identity_at_one(h):
    # T(h, 1) = Phi(h) Phi(-h) / 2 (Owen 1956)
    got = owens_t_rel(np.array([h]), np.array([1.0]))[0]
    want = 0.5 * norm.cdf(h) * norm.sf(h)
    assert abs(got - want) <= 1e-13 * want


def test_corner_wedge_against_mpmath():
    mp.mp.dps = 30
    rng = np.random.default_rng(7)
    cases = [(0.1, 0.05), (0.5, 3.0), (2.5, 2.5), (10.0, 3.0), (20.0, 20.0), (30.0, 1.0), (1.0, 30.0), (0.01, 20.0)]
    cases += [tuple(x) for x in rng.uniform(0, 25, (10, 2))]
    for h, t in cases:
        hh, a = mp.mpf(h), mp.mpf(t) / mp.mpf(h)
        c = hh * hh * a + hh
        f = lambda v: mp.exp(-hh * hh * (2 * a * (v / c) + (v / c) ** 2) / 2) / (1 + (a + v / c) ** 2)  # noqa: E731
        want = mp.exp(-hh * hh * (1 + a * a) / 2) / (2 * mp.pi) / c * mp.quad(f, [0, 0.5, 1, 3, 10, 30, 100, mp.inf])
        got = corner_wedge(np.array([h]), np.array([t]))[0]
        assert abs(got - float(want)) <= 1e-12 * float(want), (h, t)


# -------------------------------------------------------------- polygon_mass
def _check_polygons(n, seed):
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(n):
        V = rand_convex(rng, rng.normal(size=2), rng.uniform(0.2, 3.0))
        m = rng.normal(size=2)
        S = rand_cov(rng)
        p, e = G.polygon_mass(m[None], S[None], V[None])
        r = ref_mass(m, S, V)
        worst = max(worst, abs(p[0] - r))
        assert abs(p[0] - r) <= 1e-13, (V, m, S, p, r)
    return worst


def test_polygon_mass_against_quad():
    _check_polygons(10, seed=1)


@pytest.mark.slow
def test_polygon_mass_against_quad_500():
    _check_polygons(500, seed=2)


def _check_ill_conditioned(seeds):
    """|p - exact| <= err for boxes under maps of condition numbers up to
    1e12 (the exact mass of the given doubles, tests/oracles/polygon_mp.py),
    and err at most 1e-3 of the mass plus 1e-13 (informative)."""
    from oracles.polygon_mp import ill_conditioned_parallelogram, polygon_mass_mp

    worst = 0.0
    for seed in seeds:
        m, S, V = ill_conditioned_parallelogram(seed)
        p, e = G.polygon_mass(m[None], S[None], V[None])
        exact = polygon_mass_mp(m, S, V)
        assert abs(p[0] - exact) <= e[0], (seed, np.linalg.cond(S), p[0], exact, e[0])
        assert e[0] <= 1e-3 * exact + 1e-13, (seed, e[0], exact)
        worst = max(worst, abs(p[0] - exact) / e[0])
    return worst


def test_polygon_mass_counts_the_whitening_under_ill_conditioned_covariances():
    # seeds where, before the whitening was counted, the error exceeded the
    # reported one by 60 to 1e7 times (condition numbers 6e9 to 2e11); 18,
    # 20, 55 and 97 exceed it without the shift term, with the accurate l22
    _check_ill_conditioned([18, 20, 44, 50, 55, 85, 97, 166, 217, 297])


@pytest.mark.slow
def test_polygon_mass_counts_the_whitening_many():
    assert _check_ill_conditioned(range(300)) <= 1.0


def test_polygon_mass_with_the_mean_at_a_vertex_or_on_an_edge():
    """The mean exactly at a vertex or on an edge (dyadic vertices, so that
    an edge's midpoint is exact) under rotated covariances: the whitened
    edge through the origin has h within a few ulps of 0, not 0, and was
    once taken as passing beside it (one edge at the vertex seeing the
    origin inside, the other on its line: a mass of 0 for 0.24). Against
    the 40-digit reference (tests/oracles/polygon_mp.py), which takes such
    lines through the origin too, and the limit of the mass as the mean
    moves off the vertex."""
    from oracles.polygon_mp import polygon_mass_mp

    rng = np.random.default_rng(11)
    for trial in range(10):
        P = np.round(rand_convex(rng, scale=1.0) * 64) / 64
        P = P[ConvexHull(P).vertices]
        A = rng.normal(size=(2, 2))
        S = A @ A.T + 0.01 * np.eye(2)
        i = trial % len(P)
        m = P[i] if trial % 2 == 0 else 0.5 * (P[i] + P[(i + 1) % len(P)])
        p, e = G.polygon_mass(m[None], S[None], P[None])
        exact = polygon_mass_mp(m, S, P)
        assert abs(p[0] - exact) <= e[0], (trial, p[0], exact, e[0])
        if trial < 4:  # (a line 1e-5 from the origin is quick to integrate at 40 digits)
            off = polygon_mass_mp(m + 1e-5 * rng.normal(size=2), S, P)
            assert abs(exact - off) <= 1e-4, (trial, exact, off)


def test_chol2_is_accurate_however_ill_conditioned():
    """Every factor within 4 ulps of the exact Cholesky factor of the given
    doubles (mpmath), up to condition numbers of 1e14: l22 = sqrt(det / s11)
    with an error-free determinant, not s22 - l21^2."""
    from trajrisk._exact import det2_accurate
    from trajrisk.gaussian._frames import chol2

    rng = np.random.default_rng(3)
    th = rng.uniform(0, np.pi, 200)
    lam = np.exp(rng.uniform(np.log(1e-14), 0, 200)) * np.exp(rng.uniform(-300, 300, 200) / 10)
    big = np.exp(rng.uniform(-300, 300, 200) / 10)
    c, s = np.cos(th), np.sin(th)
    S = np.empty((200, 2, 2))
    S[:, 0, 0] = big * c * c + lam * s * s
    S[:, 1, 1] = big * s * s + lam * c * c
    S[:, 0, 1] = S[:, 1, 0] = (big - lam) * c * s
    l11, l21, l22 = chol2(S)
    det = det2_accurate(S[:, 0, 0], S[:, 1, 1], S[:, 1, 0], S[:, 1, 0])
    with mp.workdps(50):
        for i in range(200):
            a, b, d = (mp.mpf(float(S[i, j, k])) for j, k in ((0, 0), (1, 0), (1, 1)))
            if a * d - b * b <= 0:
                continue
            x11 = mp.sqrt(a)
            x21 = b / x11
            x22 = mp.sqrt(d - x21**2)
            for got, want in ((l11[i], x11), (l21[i], x21), (l22[i], x22), (det[i], a * d - b * b)):
                assert abs(mp.mpf(float(got)) - want) <= 4 * np.finfo(float).eps * abs(want), (i, got, want)


def scaled_std_mass(W):
    """Log-domain reference: the standard normal mass of a ccw polygon W far
    from the origin as exp(-D^2/2) times an adaptive scipy.integrate.quad of
    the rescaled integrand phi(x) (Phi(-lo(x)) - Phi(-hi(x))) exp(D^2/2),
    the difference of tails taken through log_ndtr and log1p (relative
    accuracy ~1e-13 however small the mass)."""
    from scipy.special import log_ndtr

    env, xs = envelopes(W)
    D2 = float(np.min(np.sum(W**2, axis=1)))  # any scale near the minimum works

    def logdiff(lo, hi):  # log(Phi(hi) - Phi(lo)), lo < hi
        if lo >= 0:  # Phi(-lo) - Phi(-hi)
            a, b = log_ndtr(-lo), log_ndtr(-hi)
        elif hi <= 0:
            a, b = log_ndtr(hi), log_ndtr(lo)
        else:
            return math.log(norm.cdf(hi) - norm.cdf(lo))
        return a + math.log1p(-math.exp(b - a)) if b < a else -math.inf

    def f(x):
        lo, hi = env(x)
        if not hi > lo:
            return 0.0
        return math.exp(-0.5 * x * x - 0.5 * math.log(2 * math.pi) + logdiff(lo, hi) + 0.5 * D2)

    tot = 0.0
    for a, b in zip(xs[:-1], xs[1:]):
        pts = np.linspace(a, b, 12)
        for u, v in zip(pts[:-1], pts[1:]):
            tot += integrate.quad(f, u, v, epsabs=0.0, epsrel=1e-13, limit=200)[0]
    return tot * math.exp(-0.5 * D2)


def _check_far(n, seed, reference=scaled_std_mass):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        D = rng.uniform(5, 30)
        ang = rng.uniform(0, 2 * np.pi)
        # polygon in whitened coordinates, then mapped back with a random Gaussian
        Wp = rand_convex(rng, D * np.array([np.cos(ang), np.sin(ang)]), rng.uniform(0.3, 2.0))
        # push it out so that its nearest point is at distance >= D - 2
        S = rand_cov(rng)
        L = np.linalg.cholesky(S)
        m = rng.normal(size=2)
        V = Wp @ L.T + m
        p, e = G.polygon_mass(m[None], S[None], V[None])
        W = np.linalg.solve(L, (V - m).T).T  # the polygon the kernel sees, up to rounding
        r = float(reference(W))
        assert r > 1e-220
        assert abs(p[0] - r) <= 1e-10 * r, (D, p[0], r)
        assert e[0] <= 1e-10 * r


def test_polygon_mass_far_tail_relative():
    _check_far(12, seed=3)


@pytest.mark.slow
def test_polygon_mass_far_tail_relative_mpmath():
    _check_far(1, seed=13, reference=mp_std_mass)


@pytest.mark.slow
def test_polygon_mass_far_tail_relative_many():
    _check_far(150, seed=4)
    _check_far(10, seed=14, reference=mp_std_mass)


def test_polygon_mass_down_to_1e_150():
    # an axis-aligned box far out: product of 1D tails, relative accuracy
    V = np.array([[25.0, -0.5], [26.0, -0.5], [26.0, 0.5], [25.0, 0.5]])
    p, _ = G.polygon_mass(np.zeros((1, 2)), np.eye(2)[None], V[None])
    mp.mp.dps = 30
    want = (mp.ncdf(-25) - mp.ncdf(-26)) * (mp.ncdf(0.5) - mp.ncdf(-0.5))
    assert abs(p[0] - float(want)) <= 1e-12 * float(want)
    # the same box at 45 degrees (both edge offsets and tangents large)
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    R = np.array([[c, -s], [s, c]])
    p2, _ = G.polygon_mass(np.zeros((1, 2)), np.eye(2)[None], (V @ R.T)[None])
    assert abs(p2[0] - float(want)) <= 1e-12 * float(want)


def test_polygon_mass_zero_and_rank_one_cov():
    V = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    means = np.array([[0.5, 0.5], [1.0, 1.0], [1.5, 0.5], [0.0, 0.3]])
    p, e = G.polygon_mass(means, np.zeros((4, 2, 2)), V)
    assert p.tolist() == [1.0, 1.0, 0.0, 1.0]  # closed set
    # rank one along x through y = 0.5: interval [0, 1] of N(0.2, 0.3^2)
    S = np.array([[0.09, 0.0], [0.0, 0.0]])
    p, e = G.polygon_mass(np.array([[0.2, 0.5]]), S[None], V)
    want = norm.cdf((1 - 0.2) / 0.3) - norm.cdf((0 - 0.2) / 0.3)
    assert abs(p[0] - want) < 1e-15
    # rank one along the diagonal
    u = np.array([1.0, 1.0]) / math.sqrt(2)
    S = 0.25 * np.outer(u, u)
    p, _ = G.polygon_mass(np.array([[0.5, 0.5]]), S[None], V)
    half = math.sqrt(2) * 0.5 / 0.5  # distance to the corners over sigma
    assert abs(p[0] - (norm.cdf(half) - norm.cdf(-half))) < 1e-14


def test_polygon_mass_padding_and_boundary_origin():
    V = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    Vp = np.concatenate([V, V[-1:], V[-1:]])
    S = np.array([[0.5, 0.1], [0.1, 0.3]])
    for m in ([1.0, 1.0], [0.0, 0.0], [1.0, 0.0], [3.0, -1.0]):
        a, _ = G.polygon_mass(np.array([m]), S[None], V[None])
        b, _ = G.polygon_mass(np.array([m]), S[None], Vp[None])
        assert abs(a[0] - b[0]) < 1e-16
        assert abs(a[0] - ref_mass(np.array(m), S, V)) < 1e-13


# --------------------------------------------------------------- pair kernel
def _check_pairs(n, seed, rho_max):
    rng = np.random.default_rng(seed)
    worst, ratio = 0.0, 0.0
    for _ in range(n):
        ms, Ss, Vs, mt, St, Vt, X = rand_pair(rng, rho_max)
        p, e = G.polygon_pair_mass(ms[None], Ss[None], Vs[None], mt[None], St[None], Vt[None], X[None])
        r = ref_pair(ms, Ss, Vs, mt, St, Vt, X)
        err = abs(p[0] - r)
        worst = max(worst, err)
        assert err <= 1e-9
        # the reported bound covers the measured error (reference tolerance 1e-12)
        assert err <= e[0] + 1e-12, (err, e[0])
        ratio = max(ratio, err / e[0])
    return worst, ratio


@pytest.mark.slow
def test_pair_against_conditioned_quadrature():
    _check_pairs(4, seed=5, rho_max=0.95)


def test_pair_strong_correlation():
    _check_pairs(1, seed=6, rho_max=0.9995)


@pytest.mark.slow
def test_pair_against_quadrature_300():
    w1, _ = _check_pairs(200, seed=7, rho_max=0.99)
    w2, _ = _check_pairs(100, seed=8, rho_max=0.9995)
    assert max(w1, w2) <= 1e-9


def test_pair_independent_factorizes():
    rng = np.random.default_rng(9)
    ms, Ss, Vs, mt, St, Vt, _ = rand_pair(rng, 0.0)
    p, e = G.polygon_pair_mass(ms[None], Ss[None], Vs[None], mt[None], St[None], Vt[None], np.zeros((1, 2, 2)))
    a, _ = G.polygon_mass(ms[None], Ss[None], Vs[None])
    b, _ = G.polygon_mass(mt[None], St[None], Vt[None])
    assert abs(p[0] - a[0] * b[0]) <= max(e[0], 1e-15)
    assert e[0] <= 1e-10


def test_pair_degenerate_cases():
    V1 = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    V2 = np.array([[0.5, -0.5], [1.5, 0.5], [0.5, 1.5], [-0.5, 0.5]])
    S = np.array([[0.4, 0.1], [0.1, 0.3]])
    m = np.array([0.4, 0.6])
    # zero covariance at s: indicator times the mass at t
    p, e = G.polygon_pair_mass(m[None], np.zeros((1, 2, 2)), V1, m[None], S[None], V2, np.zeros((1, 2, 2)))
    want, _ = G.polygon_mass(m[None], S[None], V2[None])
    assert abs(p[0] - want[0]) < 1e-15
    # x_t = x_s exactly (zero conditional covariance): mass of the intersection
    p, e = G.polygon_pair_mass(m[None], S[None], V1, m[None], S[None], V2, S[None])
    both = Polytope.from_halfspaces(
        np.vstack([Polytope.from_vertices(V1).A, Polytope.from_vertices(V2).A]),
        np.concatenate([Polytope.from_vertices(V1).b, Polytope.from_vertices(V2).b]),
    )
    want, _ = G.polygon_mass(m[None], S[None], both.vertices[None])
    assert abs(p[0] - want[0]) < 1e-13
    # x_t = 2 x_s: {z : x_s in V1, 2 x_s in V2}
    p, e = G.polygon_pair_mass(m[None], S[None], V1, 2 * m[None], 4 * S[None], V2, 2 * S[None])
    both = Polytope.from_halfspaces(
        np.vstack([Polytope.from_vertices(V1).A, Polytope.from_vertices(V2 / 2).A]),
        np.concatenate([Polytope.from_vertices(V1).b, Polytope.from_vertices(V2 / 2).b]),
    )
    want, _ = G.polygon_mass(m[None], S[None], both.vertices[None])
    assert abs(p[0] - want[0]) < 1e-13


def test_pair_batch_matches_single():
    rng = np.random.default_rng(10)
    items = [rand_pair(rng, 0.95) for _ in range(5)]
    V = max(len(it[2]) for it in items), max(len(it[5]) for it in items)

    def pad(P, k):
        return np.concatenate([P, np.repeat(P[-1:], k - len(P), axis=0)])

    args = [np.stack([it[i] for it in items]) if i not in (2, 5) else np.stack([pad(it[i], V[i // 3]) for it in items]) for i in range(7)]
    p, e = G.polygon_pair_mass(*args)
    for k, it in enumerate(items):
        q, _ = G.polygon_pair_mass(*(a[None] for a in it))
        assert abs(p[k] - q[0]) <= e[k] + 1e-15


# ---------------------------------------------------------------------- 3D
def test_3d_boxes_against_products():
    rng = np.random.default_rng(11)
    box = Polytope.box([0.1, -0.3, 0.2], [0.9, 0.5, 1.1])
    lo, hi = box.vertices.min(0), box.vertices.max(0)
    for _ in range(6):
        m = rng.normal(size=3) * 0.6
        sd = rng.uniform(0.1, 1.0, 3)
        p, e = G.polytope_mass_3d(m[None], np.diag(sd**2)[None], box)
        want = np.prod(norm.cdf((hi - m) / sd) - norm.cdf((lo - m) / sd))
        assert abs(p[0] - want) <= 1e-12
        assert e[0] <= 1e-12


def test_3d_rotated_against_monte_carlo():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(12)
    for k in range(2):
        R = Rotation.random(random_state=k).as_matrix()
        P = Polytope.from_vertices(Polytope.box([-0.4, -0.2, -0.3], [0.5, 0.6, 0.4]).vertices @ R.T + 0.2)
        A = rng.normal(size=(3, 3))
        S = A @ A.T * 0.2 + 0.05 * np.eye(3)
        m = rng.normal(size=3) * 0.3
        p, e = G.polytope_mass(m[None], S[None], P)
        n = 400_000
        x = rng.multivariate_normal(m, S, size=n)
        f = P.contains(x).mean()
        se = math.sqrt(f * (1 - f) / n)
        assert abs(p[0] - f) <= 5 * se


def test_3d_degenerate():
    box = Polytope.box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    p, _ = G.polytope_mass_3d(np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5]]), np.zeros((2, 3, 3)), box)
    assert p.tolist() == [1.0, 0.0]
    # rank 2 (no spread along z): the 2D mass of the square section
    S = np.diag([0.04, 0.09, 0.0])
    p, _ = G.polytope_mass_3d(np.array([[0.3, 0.6, 0.5]]), S[None], box)
    want = (norm.cdf(0.7 / 0.2) - norm.cdf(-0.3 / 0.2)) * (norm.cdf(0.4 / 0.3) - norm.cdf(-0.6 / 0.3))
    assert abs(p[0] - want) < 1e-13
    # rank 1 along x
    S = np.diag([0.04, 0.0, 0.0])
    p, _ = G.polytope_mass_3d(np.array([[0.3, 0.6, 0.5]]), S[None], box)
    assert abs(p[0] - (norm.cdf(0.7 / 0.2) - norm.cdf(-0.3 / 0.2))) < 1e-14


def test_3d_pair_singular_cov_gets_the_free_interval():
    # a singular marginal covariance is not integrated: the free interval
    box = Polytope.box([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    S = np.diag([0.1, 0.1, 0.0])
    m = np.full((1, 3), 0.5)
    p, e = G.polytope_pair_mass(m, S[None], box, m, 0.1 * np.eye(3)[None], box, np.zeros((1, 3, 3)))
    ps, _ = G.polytope_mass_3d(m, S[None], box)
    pt, _ = G.polytope_mass_3d(m, 0.1 * np.eye(3)[None], box)
    assert p[0] - e[0] <= ps[0] * pt[0] + 1e-12 <= p[0] + e[0] + 2e-12
    assert abs(e[0] - 0.5 * (min(ps[0], pt[0]) - max(0.0, ps[0] + pt[0] - 1))) < 1e-9


# ------------------------------------------------------------------ bad input
def test_bad_input_messages():
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    S = np.eye(2)[None]
    with pytest.raises(ValueError, match="mean"):
        G.polygon_mass(np.zeros(2), S, V)
    with pytest.raises(ValueError, match="mean"):
        G.polygon_mass(np.array([[np.nan, 0.0]]), S, V)
    with pytest.raises(ValueError, match="cov"):
        G.polygon_mass(np.zeros((1, 2)), np.eye(2), V)
    with pytest.raises(ValueError, match="cov"):
        G.polygon_mass(np.zeros((1, 2)), np.array([[[1.0, 0.0], [0.5, 1.0]]]), V)
    with pytest.raises(ValueError, match="cov"):
        G.polygon_mass(np.zeros((1, 2)), -np.eye(2)[None], V)
    with pytest.raises(ValueError, match="vertices"):
        G.polygon_mass(np.zeros((1, 2)), S, V[:2])
    with pytest.raises(ValueError, match="vertices"):
        G.polygon_mass(np.zeros((1, 2)), S, np.full((3, 2), np.inf))
    with pytest.raises(ValueError, match="cross"):
        G.polygon_pair_mass(np.zeros((1, 2)), S, V, np.zeros((1, 2)), S, V, np.eye(2))
    with pytest.raises(ValueError, match="cross"):
        G.polygon_pair_mass(np.zeros((1, 2)), S, V, np.zeros((1, 2)), S, V, 2 * np.eye(2)[None])
    with pytest.raises(ValueError, match="tol"):
        G.polygon_pair_mass(np.zeros((1, 2)), S, V, np.zeros((1, 2)), S, V, np.zeros((1, 2, 2)), tol=-1)
    with pytest.raises(ValueError, match="mean"):
        G.polytope_mass(np.zeros((1, 4)), np.eye(4)[None], V)


def _large_cell_case():
    # a large whitened polygon far in a corner with |K| = 4.4 (like a
    # fine-step consecutive pair of the ground robot), where two neighbouring
    # Gauss-Legendre rules once agreed by accident below the true error
    Vs = np.array([[-23.08, 3.48], [-2.91, 3.48], [-2.91, 23.64], [-23.08, 23.64]])
    b, c = 0.88, 0.2
    X = b * np.eye(2)
    St = (b * b + c * c) * np.eye(2)
    Vt = b * Vs + np.array([0.05, -0.03])
    z = np.zeros(2)
    return z, np.eye(2), Vs, z, St, Vt, X


def test_pair_large_cell_sharp_feature():
    case = _large_cell_case()
    p, e = G.polygon_pair_mass(*(a[None] for a in case))
    # a much tighter run takes a different mesh and rules: must agree within the bounds
    q, f = G.polygon_pair_mass(*(a[None] for a in case), tol=1e-14)
    assert f[0] <= 1e-13
    assert abs(p[0] - q[0]) <= e[0] + f[0]
    assert e[0] <= 1e-10


@pytest.mark.slow
def test_pair_large_cell_sharp_feature_quadrature():
    case = _large_cell_case()
    p, e = G.polygon_pair_mass(*(a[None] for a in case))
    r = ref_pair(*case)
    assert abs(p[0] - r) <= e[0] + 1e-13


# ---------------------------------------------------------- degenerate laws
def test_rank_one_marginals_give_a_bivariate_rectangle():
    # x_s = (0.5, y1), x_t = (0.5, y2): no noise along x at either step; the
    # pair mass is P(y1 in [a1, b1], y2 in [a2, b2]) for a correlated pair
    from scipy.stats import multivariate_normal

    sq = np.array([[0.3, 0.3], [0.7, 0.3], [0.7, 0.6], [0.3, 0.6]])
    m = np.array([[0.5, 0.4]])
    s1, s2, rho = 0.1, 0.15, 0.8
    cov_s = np.array([[[0.0, 0.0], [0.0, s1**2]]])
    cov_t = np.array([[[0.0, 0.0], [0.0, s2**2]]])
    cross = np.array([[[0.0, 0.0], [0.0, rho * s1 * s2]]])
    p, e = G.polygon_pair_mass(m, cov_s, sq, m, cov_t, sq, cross)
    F = multivariate_normal([0, 0], [[1, rho], [rho, 1]]).cdf
    a = (np.array([0.3, 0.3]) - 0.4) / [s1, s2]
    b = (np.array([0.6, 0.6]) - 0.4) / [s1, s2]
    want = F([b[0], b[1]]) - F([a[0], b[1]]) - F([b[0], a[1]]) + F([a[0], a[1]])
    assert abs(p[0] - want) < 1e-7 and e[0] < 1e-12  # scipy's cdf is the coarser of the two


def test_rank_one_marginal_against_monte_carlo():
    # one step on a line, the other free: a polytope in 3D under N(0, I3)
    rng = np.random.default_rng(4)
    sq = np.array([[0.3, 0.3], [0.7, 0.3], [0.7, 0.6], [0.3, 0.6]])
    L = np.array([[0.0, 0.0, 0.0], [0.12, 0.0, 0.0], [0.05, 0.08, 0.0], [0.06, 0.02, 0.09]])  # (x_s, x_t) = m + L xi
    C = L @ L.T
    m = np.array([0.5, 0.35, 0.45, 0.4])
    p, e = G.polygon_pair_mass(m[None, :2], C[None, :2, :2], sq, m[None, 2:], C[None, 2:, 2:], sq, C[None, :2, 2:])
    x = m + rng.standard_normal((400_000, 3)) @ L.T
    inside = lambda y: (y[:, 0] >= 0.3) & (y[:, 0] <= 0.7) & (y[:, 1] >= 0.3) & (y[:, 1] <= 0.6)  # noqa: E731
    hits = inside(x[:, :2]) & inside(x[:, 2:])
    se = np.sqrt(hits.mean() * (1 - hits.mean()) / hits.size)
    assert abs(p[0] - hits.mean()) < 5 * se and e[0] < 1e-9


def test_noise_free_coordinate_gives_sharp_bounds():
    # the demo without process noise along x (a robot on rails in x): Hunter
    # well below Boole, at Monte Carlo, with a tiny error bar
    import yaml

    import trajrisk
    from trajrisk.scenario import bundled_path, parse_scenario

    d = yaml.safe_load(bundled_path("demo").read_text())
    d["noise"] = {"Z": [[0, 0], [0, 1.0e-3]]}
    r = trajrisk.evaluate(parse_scenario(d), samples=20_000, rng=0, bounds=["boole", "hunter", "hunter_chain", "dawson_sankoff"])
    mc = r.estimates["monte_carlo"]
    assert r.events.max_abs_error < 1e-9
    assert r.bounds["hunter"].value < r.bounds["boole"].value - 0.05
    assert r.bounds["hunter"].value >= mc.value - 4 * mc.std_error
    assert r.bounds["hunter"].value <= mc.value + 4 * mc.std_error + 0.01
    assert r.bounds["dawson_sankoff"].value <= mc.value + 4 * mc.std_error


def test_noise_free_height_in_3d():
    # the drone of the bundled aerial scenario at a fixed height: every step on
    # a horizontal plane, the pairs as 2D pair masses of the boxes' sections
    import yaml

    import trajrisk
    from trajrisk.scenario import bundled_path, parse_scenario

    d = yaml.safe_load(bundled_path("aerial").read_text())
    d["noise"] = {"Z": [[5e-3, 0, 0], [0, 5e-3, 0], [0, 0, 0]], "V": 5e-3}
    r = trajrisk.evaluate(parse_scenario(d), samples=20_000, rng=0, bounds=["boole", "hunter_chain"])
    mc = r.estimates["monte_carlo"]
    assert r.events.max_abs_error < 1e-9
    assert r.bounds["hunter_chain"].value < 0.7 * r.bounds["boole"].value
    assert mc.value - 4 * mc.std_error <= r.bounds["hunter_chain"].value <= mc.value + 4 * mc.std_error + 0.01


# ------------------------------------------------- thin directions of a singular law
def _strip(a, b, c, d, beta, v):
    """P(X in [a, b], beta X + sqrt(v) Z in [c, d]), X, Z standard normal, by quad."""
    sv = math.sqrt(v)

    def f(x):
        return norm.pdf(x) * (norm.cdf((d - beta * x) / sv) - norm.cdf((c - beta * x) / sv))

    pts = [q + k * sv / abs(beta) for q in (c / beta, d / beta) for k in (-8.0, -2.0, 0.0, 2.0, 8.0)]
    pts = sorted(p for p in pts if a < p < b)
    return integrate.quad(f, a, b, points=pts or None, epsabs=1e-16, epsrel=1e-12, limit=500)[0]


@pytest.mark.parametrize("delta", [1e-14, 1e-13, 5e-13])
def test_pairs_with_a_thin_conditional_direction_are_bracketed(delta):
    # x_t = x_s + e with e of variance delta (crank 0: x_t given x_s is taken as
    # fixed) or only in its first coordinate (crank 1): the rank decision drops
    # e, and the mass of the singular law is off by about sqrt(delta) times a
    # boundary density (5e-8 at delta = 1e-13, where the error said 4e-14
    # before the bracket). The value must be within its error of the law given.
    lo, hi = np.array([0.5, -1.0]), np.array([2.0, 1.0])
    box = np.array([[[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]])
    m = np.zeros((1, 2))
    cases = [  # (cov_t, cross, the two coordinates' (beta, conditional variance))
        (np.eye(2) * (1 + delta), np.eye(2), [(1.0, delta), (1.0, delta)]),
        (np.diag([1 + delta, 1.5]), np.diag([1.0, 0.5]), [(1.0, delta), (0.5, 1.25)]),
    ]
    for ct, cx, coords in cases:
        want = np.prod([_strip(lo[c], hi[c], lo[c], hi[c], beta, v) for c, (beta, v) in enumerate(coords)])
        p, e = G.polygon_pair_mass(m, np.eye(2)[None], box, m, ct[None], box, cx[None], tol=1e-12)
        assert abs(p[0] - want) <= e[0] + 1e-12, (delta, p[0], want, e[0])
        assert e[0] <= 1e-5  # a bracket, not the free interval


def test_a_thin_marginal_direction_is_bracketed():
    # cov = diag(1, 1e-13): rank one by RANK_TOL; a strip of half-width 1e-6
    # along the thin axis holds 0.998 of the mass in that axis, not all of it
    from scipy.special import ndtr

    sig = math.sqrt(1e-13)
    for half in (1e-6, 3e-6, 1e-5):
        strip = np.array([[[-1.0, -half], [2.0, -half], [2.0, half], [-1.0, half]]])
        p, e = G.polygon_mass(np.zeros((1, 2)), np.diag([1.0, 1e-13])[None], strip)
        want = (ndtr(2.0) - ndtr(-1.0)) * (ndtr(half / sig) - ndtr(-half / sig))
        assert abs(p[0] - want) <= e[0], (half, p[0], want, e[0])
    # a direction at rounding level is still exact (a robot on rails): v v^T
    v = np.array([0.6, 0.8])
    p, e = G.polygon_mass(np.zeros((1, 2)), np.outer(v, v)[None] * 2.0, strip)
    assert e[0] <= 1e-14


def test_exact_masses_of_thin_dyadic_laws():
    # the dyadic references are exact for the given doubles (tests/oracles/exact_boxes.py):
    # 2D pairs whose conditional (seed 4) or marginal (seed 16) thin direction
    # the rank decision drops, off by 3e-2 with an error of 1e-14 before
    # the bracket; 3D boxes at condition numbers 1e15 to 1e19
    from oracles.exact_boxes import dyadic_pair, dyadic_parallelepiped

    for k, seed in ((16, 4), (18, 16), (13, 16)):
        args, exact, ee = dyadic_pair(seed, k)
        p, e = G.polytope_pair_mass(*args, tol=1e-12)
        assert abs(p[0] - exact) <= e[0] + ee, (k, seed, p[0], exact, e[0])
    for k in (13, 16):
        for seed in range(6):
            m, S, V, exact = dyadic_parallelepiped(seed, k)
            p, e = G.polytope_mass_3d(m[None], S[None], Polytope.from_vertices(V))
            assert abs(p[0] - exact) <= e[0] + 1e-15, (k, seed, p[0], exact, e[0])


def test_a_thin_bracket_polytope_in_3d_keeps_its_mass():
    # a rotated pair whose conditional covariance has one thin direction: the
    # joint has rank 3, and the bracket's shrunk and grown polytopes of R^3
    # are thin. Rebuilt from Qhull's vertices alone one kept two facets 3.5e-6
    # apart in normal, and the mass came out 3.7e-6 +- 3.9e-7 for 5.28e-5
    # (found in review); from its half-spaces it is within its error
    th = 0.18937256371963504
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    d, b, dl = np.array([1.0, 1.59479985]), np.array([0.43633699, 1.10283319]), np.array([6.56543196e-13, 0.384463641])
    mu = np.array([-0.032255, -0.04291168])
    D, B, Dl = np.diag(d), np.diag(b), np.diag(dl)  # x_s = R u, x_t = R (B u + e), u ~ N(mu, D), e ~ N(0, Dl)
    cs, cx, ct = R @ D @ R.T, R @ D @ B @ R.T, R @ (B @ D @ B + Dl) @ R.T
    cs, ct = (cs + cs.T) / 2, (ct + ct.T) / 2

    def box(lo, hi):
        return (np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]) @ R.T)[None]

    lo_s, hi_s = (-0.26773116, -0.08168071), (0.52159894, 1.57508098)
    lo_t, hi_t = (-0.09342349, -1.6178718), (-0.09327208, 1.98145312)
    p, e = G.polygon_pair_mass((R @ mu)[None], cs[None], box(lo_s, hi_s), (R @ B @ mu)[None], ct[None], box(lo_t, hi_t),
                               cx[None], tol=1e-12)
    sd = np.sqrt(d)
    want = np.prod([_strip((lo_s[k] - mu[k]) / sd[k], (hi_s[k] - mu[k]) / sd[k], lo_t[k] - b[k] * mu[k], hi_t[k] - b[k] * mu[k],
                           b[k] * sd[k], dl[k]) for k in range(2)])
    assert abs(p[0] - want) <= e[0] + 1e-14, (p[0], want, e[0])
