"""Tests of trajrisk.estimators.importance (ALOE mixture importance sampling)."""

import numpy as np
import pytest
from scipy.special import ndtr, roots_legendre
from scipy.stats import truncnorm

from trajrisk.distribution import TrajectoryDistribution
from trajrisk.estimators import monte_carlo
from trajrisk.estimators.importance import _TruncatedSampler, _log_interval_mass, _truncnorm, importance_sampling
from trajrisk.geometry import Environment, Polytope
from conftest import kron_chain

WORKSPACE = Polytope.box([-10, -10], [10, 10])


def rotated_box(center, half, angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    return Polytope.from_vertices(corners @ R.T + center), (np.asarray(center, float), np.asarray(half, float), R)


def rotated_box_mass_isotropic(m, var, box):
    """Exact mass of a rotated box under N(m, var I2): independent in the box frame."""
    center, half, R = box
    u = R.T @ (m - center)
    sd = np.sqrt(var)
    return float(np.prod(ndtr((half - u) / sd) - ndtr((-half - u) / sd)))


def p_table(dist, boxes):
    X = dist.marginal_cov
    out = np.zeros((dist.steps, len(boxes)))
    for t in range(dist.steps):
        var = X[t, 0, 0]
        assert np.allclose(X[t], var * np.eye(2), atol=1e-15)
        if var == 0:
            continue
        for l, b in enumerate(boxes):
            out[t, l] = rotated_box_mass_isotropic(dist.mean[t], var, b)
    return out


def box_mass_gauss_legendre(m, X, lo, hi, n=200):
    """Mass of the axis box [lo, hi] under N(m, X) in 2D by conditioning on
    x1 (Gauss-Legendre on x1, exact normal cdf for x2 | x1)."""
    s1 = np.sqrt(X[0, 0])
    a, b = max(lo[0], m[0] - 14 * s1), min(hi[0], m[0] + 14 * s1)
    if a >= b:
        return 0.0
    x, w = roots_legendre(n)
    x1 = (a + b) / 2 + (b - a) / 2 * x
    dens = np.exp(-0.5 * ((x1 - m[0]) / s1) ** 2) / (np.sqrt(2 * np.pi) * s1)
    cm = m[1] + X[1, 0] / X[0, 0] * (x1 - m[0])
    cs = np.sqrt(X[1, 1] - X[1, 0] ** 2 / X[0, 0])
    inner = ndtr((hi[1] - cm) / cs) - ndtr((lo[1] - cm) / cs)
    return float((b - a) / 2 * np.sum(w * dens * inner))


# --------------------------------------------------------------------------- pieces
def test_truncnorm_tails_and_middle():
    rng = np.random.default_rng(0)
    for lo, hi in [(-1.0, 2.0), (3.0, 3.5), (12.0, 13.0), (-30.0, -29.0), (-0.5, 40.0)]:
        x = _truncnorm(np.full(200_000, lo), np.full(200_000, hi), rng.random(200_000))
        assert np.all((x >= lo) & (x <= hi))
        ref = truncnorm(lo, hi)
        assert abs(x.mean() - ref.mean()) < 5 * ref.std() / np.sqrt(x.size)
        assert x.std() == pytest.approx(ref.std(), rel=0.02)


def test_log_interval_mass():
    lo = np.array([-1.0, 5.0, -31.0, 30.0])
    hi = np.array([2.0, 6.0, -30.0, 31.0])
    got = _log_interval_mass(lo, hi)
    assert got[0] == pytest.approx(np.log(ndtr(2) - ndtr(-1)), rel=1e-14)
    assert got[1] == pytest.approx(np.log(ndtr(-5) - ndtr(-6)), rel=1e-12)
    assert got[2] == pytest.approx(got[3], rel=1e-12)  # symmetric tails
    assert np.isfinite(got).all()


def test_truncated_sampler_is_exact_on_a_rotated_box():
    """Far rotated box under an anisotropic Gaussian: the draws lie inside and
    their distribution matches rejection from the untruncated Gaussian."""
    rng = np.random.default_rng(1)
    ob, _ = rotated_box([1.0, 0.5], [0.3, 0.1], 0.6)
    m = np.array([0.2, 0.1])
    X = np.array([[0.09, 0.03], [0.03, 0.04]])
    smp = _TruncatedSampler(m, np.linalg.cholesky(X), ob)
    y = smp.sample(50_000, rng, p_hint=1e-2)
    assert ob.contains(y).all()
    ref = m + rng.standard_normal((3_000_000, 2)) @ np.linalg.cholesky(X).T
    ref = ref[ob.contains(ref)]
    assert ref.shape[0] > 5000
    se = np.sqrt(ref.var(axis=0) / ref.shape[0] + y.var(axis=0) / y.shape[0])
    assert np.all(np.abs(y.mean(axis=0) - ref.mean(axis=0)) < 4 * se)
    assert np.allclose(np.cov(y.T), np.cov(ref.T), rtol=0.1, atol=1e-5)


# --------------------------------------------------------------------------- estimator
def test_single_event_gives_its_probability_exactly():
    dist = kron_chain(20)
    ob, box = rotated_box([0.5, 0.4], [0.05, 0.05], 0.3)
    env = Environment(WORKSPACE, [ob])
    p = np.zeros((21, 1))
    p[10, 0] = 0.0123
    e = importance_sampling(dist, env, p, samples=500, rng=0)
    assert e.value == pytest.approx(0.0123, rel=1e-15) and e.std_error == pytest.approx(0.0, abs=1e-18)


def test_exact_union_on_independent_steps():
    """Positions independent across steps (a dense history chain, singular
    Sigma, pseudo-inverses in the backward recursion): union = 1 - prod(1 - p_t)."""
    means = np.array([[0.0, 0.0], [0.5, 0.1], [1.0, 0.0], [1.5, -0.2]])
    sds = np.array([[0.3, 0.2], [0.25, 0.3], [0.2, 0.2], [0.3, 0.25]])
    dist = TrajectoryDistribution.from_dense(means, np.diag((sds**2).ravel()))
    obs = [Polytope.box([0.3, 0.3], [1.2, 0.8]), Polytope.box([0.8, -0.9], [1.6, -0.4])]
    env = Environment(WORKSPACE, obs)
    p = np.array([[np.prod(ndtr((o.vertices.max(0) - m) / s) - ndtr((o.vertices.min(0) - m) / s)) for o in obs]
                  for m, s in zip(means, sds)])
    union = 1 - np.prod(1 - p.sum(axis=1))
    e = importance_sampling(dist, env, p, samples=20_000, rng=1)
    assert abs(e.value - union) < 4 * e.std_error
    assert e.std_error < 0.01 * union


def test_agrees_with_monte_carlo_moderately_rare():
    """p ~ 1e-2 on a correlated chain with two rotated boxes: IS and naive MC
    within 4 combined standard errors."""
    dist = kron_chain(30)
    ob1, b1 = rotated_box([0.45, 0.4], [0.08, 0.05], 0.5)
    ob2, b2 = rotated_box([0.8, 0.45], [0.05, 0.05], -0.3)
    env = Environment(WORKSPACE, [ob1, ob2])
    p = p_table(dist, [b1, b2])
    e = importance_sampling(dist, env, p, samples=20_000, rng=2)
    mc = monte_carlo(dist, env, samples=400_000, rng=3)
    assert 3e-3 < mc.value < 3e-2, mc.value
    z = abs(e.value - mc.value) / np.hypot(e.std_error, mc.std_error)
    assert z < 4, (e, mc)
    # ALOE variance bound: var <= P (S1 - P) / n
    S1 = p.sum()
    assert e.std_error**2 <= 1.5 * e.value * (S1 - e.value) / e.samples
    assert p.max(axis=1).max() - 4 * e.std_error <= e.value <= S1 + 4 * e.std_error


def test_agrees_with_monte_carlo_anisotropic_axis_box():
    """Anisotropic, correlated positions (rotated frames in the sampler);
    p_t by Gauss-Legendre quadrature."""
    T = 25
    rng = np.random.default_rng(7)
    N = 4
    A = np.broadcast_to(np.array([[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 0.8, 0.1], [0, 0, -0.1, 0.8]]), (T, N, N))
    Bw = rng.normal(size=(N, N)) * 0.01
    W = np.broadcast_to(Bw @ Bw.T + 1e-6 * np.eye(N), (T, N, N))
    s = np.linspace(0, 1, T + 1)
    mean = np.stack([s, 0.1 * s], axis=1)
    dist = TrajectoryDistribution.from_chain(mean, A, W, np.hstack([np.eye(2), np.zeros((2, 2))]))
    lo, hi = np.array([0.5, 0.27]), np.array([0.7, 0.4])
    env = Environment(WORKSPACE, [Polytope.box(lo, hi)])
    X = dist.marginal_cov
    p = np.array([[box_mass_gauss_legendre(dist.mean[t], X[t], lo, hi) if X[t, 0, 0] > 0 else 0.0] for t in range(T + 1)])
    assert 1e-3 < p.sum() < 0.2
    e = importance_sampling(dist, env, p, samples=20_000, rng=4)
    mc = monte_carlo(dist, env, samples=400_000, rng=5)
    z = abs(e.value - mc.value) / np.hypot(e.std_error, mc.std_error)
    assert z < 4, (e, mc)


def test_rare_event_where_naive_mc_sees_nothing():
    dist = kron_chain(30)
    ob, b = rotated_box([0.5, 0.66], [0.1, 0.05], 0.2)
    env = Environment(WORKSPACE, [ob])
    p = p_table(dist, [b])
    S1 = p.sum()
    mc = monte_carlo(dist, env, samples=100_000, rng=0)
    e = importance_sampling(dist, env, p, samples=10_000, rng=1)
    assert 1e-7 < e.value < 1e-5, e
    assert mc.hits == 0
    assert np.isfinite(e.value) and e.std_error / e.value < 0.2
    assert p.max() - 4 * e.std_error <= e.value <= S1 + 4 * e.std_error


def test_validation_and_trivial_cases():
    dist = kron_chain(5)
    env = Environment(WORKSPACE, [Polytope.box([0.5, 0.5], [0.6, 0.6])])
    with pytest.raises(ValueError, match="shape"):
        importance_sampling(dist, env, np.zeros((5, 1)))
    with pytest.raises(ValueError):
        importance_sampling(dist, env, np.full((6, 1), 2.0))
    e = importance_sampling(dist, env, np.zeros((6, 1)), samples=100, rng=0)
    assert e.value == 0.0 and e.ci95 == (0.0, 0.0)
    # deterministic start inside an obstacle: p_0 = 1, union = 1
    env0 = Environment(WORKSPACE, [Polytope.box([-0.05, -0.05], [0.05, 0.05])])
    p = np.zeros((6, 1))
    p[0, 0] = 1.0
    assert importance_sampling(dist, env0, p, samples=100, rng=0).value == 1.0
    calls = []
    importance_sampling(dist, env0, p, samples=250, rng=0, chunk=100, progress=lambda d, t: calls.append(d))
    assert calls == [100, 200, 250]


def ground_robot_case(steps=60, rare=False):
    from trajrisk.closed_loop import closed_loop_distribution
    from trajrisk.events import obstacle_masses
    from trajrisk.plans import Plan
    from trajrisk.models import ground_robot

    plan = Plan.from_waypoints([[0.1, 0.1], [0.5, 0.8], [0.9, 0.9]], steps=steps)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    dist = closed_loop_distribution(system, plan)
    # convex polygons beside the two legs of the plan, at about 3 (moderate)
    # or 5 (rare) position standard deviations (sd ~ 0.0125)
    d = 0.062 if rare else 0.04
    t1, n1 = np.array([0.4, 0.7]) / np.hypot(0.4, 0.7), np.array([0.7, -0.4]) / np.hypot(0.4, 0.7)
    c1 = np.array([0.3, 0.45])
    t2, n2 = np.array([0.4, 0.1]) / np.hypot(0.4, 0.1), np.array([-0.1, 0.4]) / np.hypot(0.4, 0.1)
    c2 = np.array([0.7, 0.85])
    obs = [
        Polytope.from_vertices([c1 + d * n1 - 0.05 * t1, c1 + d * n1 + 0.05 * t1, c1 + (d + 0.05) * n1 + 0.08 * t1,
                                c1 + (d + 0.06) * n1 - 0.03 * t1]),
        Polytope.from_vertices([c2 + d * n2 - 0.04 * t2, c2 + d * n2 + 0.06 * t2, c2 + (d + 0.04) * n2,
                                c2 + (d + 0.02) * n2 - 0.06 * t2, c2 + (d + 0.01) * n2 + 0.07 * t2]),
    ]
    env = Environment(Polytope.box([0, 0], [1, 1]), obs)
    p, _ = obstacle_masses(dist, env)
    return dist, env, p


@pytest.mark.slow
def test_ground_robot_closed_loop_against_monte_carlo():
    """The paper's LQG-tracked ground robot (singular Sigma_0 = 0, augmented
    state with the estimate), p_{t,l} from trajrisk.gaussian."""
    dist, env, p = ground_robot_case()
    e = importance_sampling(dist, env, p, samples=100_000, rng=0)
    mc = monte_carlo(dist, env, samples=2_000_000, rng=1)
    assert 1e-3 < mc.value < 0.2, mc
    z = abs(e.value - mc.value) / np.hypot(e.std_error, mc.std_error)
    assert z < 4, (e, mc)
    dist, env, p = ground_robot_case(rare=True)
    e = importance_sampling(dist, env, p, samples=20_000, rng=2)
    assert e.std_error / e.value < 0.2 and p.max() - 4 * e.std_error <= e.value <= p.sum() + 4 * e.std_error


def test_three_dimensions_independent_steps():
    """d = 3: boxes under independent diagonal Gaussians; IS and MC against
    the exact union 1 - prod(1 - p_t)."""
    means = np.array([[0.0, 0.0, 0.0], [0.5, 0.1, 0.2], [1.0, 0.0, 0.1]])
    sds = np.array([[0.3, 0.2, 0.25], [0.25, 0.3, 0.2], [0.2, 0.2, 0.3]])
    dist = TrajectoryDistribution.from_dense(means, np.diag((sds**2).ravel()))
    obs = [Polytope.box([0.4, 0.3, -0.2], [1.2, 0.8, 0.5]), Polytope.box([0.6, -0.9, -0.5], [1.6, -0.3, 0.4])]
    env = Environment(Polytope.box([-10] * 3, [10] * 3), obs)
    p = np.array([[np.prod(ndtr((o.vertices.max(0) - m) / s) - ndtr((o.vertices.min(0) - m) / s)) for o in obs]
                  for m, s in zip(means, sds)])
    union = 1 - np.prod(1 - p.sum(axis=1))
    e = importance_sampling(dist, env, p, samples=20_000, rng=5)
    assert abs(e.value - union) < 4 * e.std_error
    mc = monte_carlo(dist, env, samples=100_000, rng=6)
    assert abs(mc.value - union) < 4 * mc.std_error


def test_estimate_never_exceeds_one_and_lies_in_its_interval():
    # a plan straight through a box with tiny noise: every step inside is a
    # near-certain event, S1 is large and the weights' mean can pass 1
    from trajrisk.closed_loop import closed_loop_distribution
    from trajrisk.events import obstacle_masses
    from trajrisk.models import ground_robot
    from trajrisk.plans import Plan

    plan = Plan.from_waypoints([[0.1, 0.5], [0.9, 0.5]], steps=40)
    dist = closed_loop_distribution(ground_robot(plan, Z=1e-8, V=1e-8), plan)
    env = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.box([0.3, 0.45], [0.7, 0.55])])
    p, _ = obstacle_masses(dist, env)
    e = importance_sampling(dist, env, p, samples=2000, rng=1)
    assert 0.0 <= e.ci95[0] <= e.value <= e.ci95[1] <= 1.0
    assert e.value == pytest.approx(1.0, abs=1e-12)


def test_interval_not_degenerate_when_no_overlap_was_seen():
    # two far-apart rare events that never occur together in the samples:
    # every weight equals S1, yet the union may be (slightly) below S1
    dist = kron_chain(20)
    ob, _ = rotated_box([0.5, 0.4], [0.05, 0.05], 0.3)
    env = Environment(WORKSPACE, [ob])
    p = np.zeros((21, 1))
    p[5, 0], p[15, 0] = 1e-6, 2e-6
    e = importance_sampling(dist, env, p, samples=500, rng=0)
    assert e.value == pytest.approx(3e-6, rel=1e-12)
    assert e.ci95[0] < e.value and e.std_error > 0
    assert e.ci95[1] - e.ci95[0] <= 3e-6 * 0.05  # an honest width, not a vacuous one
