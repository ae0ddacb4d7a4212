"""Tests of trajrisk.planning.safety: the exact instantaneous safety check and safe planning.

The oracle below does not call the module under test: it samples the
ellipse boundary densely and tests it with Polytope.contains, and tests the
polygons' vertices and dense edge points for membership of the ellipse.
"""

from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.stats import chi2

from trajrisk.distribution import TrajectoryDistribution
from trajrisk.geometry import Environment, Polytope
from trajrisk.planning import (
    PlanningError,
    confidence_radius,
    is_safe,
    mahalanobis_distances,
    plan_nominal,
    plan_safe,
    random_environment,
    safety_margins,
)

DEMO = Path(__file__).resolve().parents[1] / "src" / "trajrisk" / "data" / "demo.yaml"
LEVELS = (0.25, 0.5, 0.75, 0.99)


def demo_environment() -> Environment:
    data = yaml.safe_load(DEMO.read_text())
    obs = []
    for o in data["obstacles"]:
        if "vertices" in o:
            obs.append(Polytope.from_vertices(o["vertices"]))
        else:
            obs.append(Polytope.box(o["box"]["low"], o["box"]["high"]))
    ws = data["workspace"]
    return Environment(Polytope.box(ws["low"], ws["high"]), obs)


# ------------------------------------------------------------------ oracle
def _edge_points(poly: Polytope, per_edge: int = 200) -> np.ndarray:
    v = poly.vertices
    s = np.linspace(0, 1, per_edge, endpoint=False)[:, None]
    return np.concatenate([a + s * (b - a) for a, b in zip(v, np.roll(v, -1, axis=0))])


def oracle_step_safe(m, X, r, obstacles, n_angles: int = 2000) -> bool:
    """Sampling oracle: the ellipse {(x-m)^T X^-1 (x-m) <= r^2} meets no obstacle."""
    for ob in obstacles:
        if ob.contains(m):
            return False
    if np.allclose(X, 0):
        return True
    lam, U = np.linalg.eigh(X)
    L = U * np.sqrt(np.clip(lam, 0, None))
    th = np.linspace(0, 2 * np.pi, n_angles, endpoint=False)
    boundary = m + r * np.stack([np.cos(th), np.sin(th)], axis=1) @ L.T
    Xi = np.linalg.pinv(X)
    for ob in obstacles:
        if np.any(ob.contains(boundary)):
            return False
        pts = np.concatenate([ob.vertices, _edge_points(ob)])
        d = pts - m
        q = np.einsum("ni,ij,nj->n", d, Xi, d)
        if np.any(q <= r**2):
            return False
    return True


def oracle_plan_safe(dist, env, alpha) -> bool:
    r = np.sqrt(chi2.ppf(alpha, 2))
    return all(oracle_step_safe(m, X, r, env.obstacles) for m, X in zip(dist.mean, dist.marginal_cov))


def brute_mahalanobis(m, X, poly) -> float:
    """Min Mahalanobis distance from m to the polygon's dense boundary (m outside)."""
    pts = np.concatenate([poly.vertices, _edge_points(poly, 4000)])
    d = pts - m
    return float(np.sqrt(np.einsum("ni,ij,nj->n", d, np.linalg.inv(X), d).min()))


def _dist(mean, cov) -> TrajectoryDistribution:
    """A TrajectoryDistribution with the given marginal covariances (independent steps)."""
    mean = np.asarray(mean, float)
    cov = np.asarray(cov, float)
    T1 = len(mean)
    K = np.zeros((2 * T1, 2 * T1))
    for t in range(T1):
        K[2 * t : 2 * t + 2, 2 * t : 2 * t + 2] = cov[t]
    return TrajectoryDistribution.from_dense(mean, K)


# ------------------------------------------------------------- exact check
def test_confidence_radius():
    assert confidence_radius(0.99) == pytest.approx(np.sqrt(-2 * np.log(0.01)))
    with pytest.raises(ValueError):
        confidence_radius(1.0)


def test_mahalanobis_distance_matches_brute_force():
    rng = np.random.default_rng(1)
    poly = Polytope.from_vertices([[0.0, 0.0], [1.0, 0.1], [0.8, 0.9], [0.1, 0.7]])
    for _ in range(40):
        m = rng.uniform(-1.5, 2.5, 2)
        B = rng.normal(size=(2, 2))
        X = B @ B.T * rng.uniform(0.01, 0.5) + 1e-3 * np.eye(2)
        got = mahalanobis_distances(m[None], X[None], poly)[0]
        if poly.contains(m):
            assert got < 0
            # minus the distance to the boundary
            assert -got == pytest.approx(brute_mahalanobis(m, X, poly), rel=1e-3, abs=1e-3)
        else:
            assert got == pytest.approx(brute_mahalanobis(m, X, poly), rel=1e-3, abs=1e-3)


def test_margins_agree_with_oracle_on_random_ellipses():
    rng = np.random.default_rng(2)
    env = demo_environment()
    n = 80
    means = rng.uniform(0, 1, (n, 2))
    covs = []
    for _ in range(n):
        B = rng.normal(size=(2, 2))
        covs.append(B @ B.T * rng.uniform(1e-5, 3e-4))
    covs = np.array(covs)
    for alpha in LEVELS:
        r = np.sqrt(chi2.ppf(alpha, 2))
        marg = np.full(n, np.inf)
        for ob in env.obstacles:
            marg = np.minimum(marg, mahalanobis_distances(means, covs, ob) - r)
        for t in range(n):
            if abs(marg[t]) < 2e-3 * (1 + r):  # too close to call by sampling
                continue
            assert (marg[t] > 0) == oracle_step_safe(means[t], covs[t], r, env.obstacles), (alpha, t)


def test_singular_covariances():
    sq = Polytope.box([0, 0], [1, 1])
    zero = np.zeros((2, 2))
    out = mahalanobis_distances([[2.0, 0.5], [0.5, 0.5]], [zero, zero], sq)
    assert out[0] == np.inf and out[1] == -np.inf
    # rank 1 along x with variance 0.25: the line y = 0.5 meets the square at x in [0, 1]
    X = np.diag([0.25, 0.0])
    assert mahalanobis_distances([[2.0, 0.5]], [X], sq)[0] == pytest.approx(1.0 / 0.5)
    assert mahalanobis_distances([[2.0, 1.5]], [X], sq)[0] == np.inf  # the line misses it
    env = Environment(Polytope.box([-5, -5], [5, 5]), [sq])
    dist = _dist([[2.0, 0.5], [2.0, 1.5]], [zero, X])
    m = safety_margins(dist, env, 0.5)
    assert m[0] == np.inf and m[1] == np.inf


def test_is_safe_simple_disc():
    sq = Polytope.box([0, 0], [1, 1])
    env = Environment(Polytope.box([-5, -5], [5, 5]), [sq])
    sigma = 0.1
    # centre 0.3 from the square: safe iff r sigma < 0.3, i.e. r < 3
    dist = _dist([[1.3, 0.5], [1.3, 0.5]], [np.zeros((2, 2)), sigma**2 * np.eye(2)])
    margins = safety_margins(dist, env, 0.9)
    assert margins[1] == pytest.approx(3.0 - confidence_radius(0.9))
    assert is_safe(dist, env, 0.9)  # r = 2.146
    assert not is_safe(dist, env, 0.999)  # r = 3.717


# ------------------------------------------------------------ safe plans
def _check_plan(res, env, alpha):
    states = res.plan.states
    assert not env.in_collision(states).any()
    assert env.segments_free(states[:-1], states[1:]).all()
    np.testing.assert_array_equal(states[0], res.waypoints[0])
    np.testing.assert_array_equal(states[-1], res.waypoints[-1])
    if alpha is not None:
        assert np.all(res.margins > 0)
        assert oracle_plan_safe(res.distribution, env, alpha)


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_plan_safe_random_environments(seed):
    env, start, goal = random_environment(seed)
    for alpha in LEVELS:
        res = plan_safe(env, start, goal, alpha, seed=seed)
        _check_plan(res, env, alpha)
        np.testing.assert_array_equal(res.plan.states[0], start)
        np.testing.assert_array_equal(res.plan.states[-1], goal)


@pytest.mark.slow
def test_plan_safe_hundred_random_environments():
    # plans found at every level in at least 95 of 100 environments (their
    # time is not asserted here: it depends on the machine's load)
    found = 0
    for seed in range(100):
        env, start, goal = random_environment(seed)
        ok = True
        for alpha in LEVELS:
            try:
                res = plan_safe(env, start, goal, alpha, seed=seed)
            except PlanningError:
                ok = False
                continue
            _check_plan(res, env, alpha)
        found += ok
    assert found >= 95


def test_plan_nominal_demo():
    env = demo_environment()
    res = plan_nominal(env, [0.05, 0.05], [0.95, 0.95], step=0.02, seed=0)
    _check_plan(res, env, None)
    assert res.alpha is None and res.margins is None


def _mc_probability(dist, env, n, rng):
    """Collision frequency of sampled trajectories (independent of trajrisk.estimators)."""
    hits = 0
    for k in range(0, n, 20000):
        x = dist.sample(min(20000, n - k), rng)
        hits += int(env.in_collision(x).any(axis=1).sum())
    return hits / n


def _monotone(plans, samples):
    env = demo_environment()
    probs = []
    for alpha, res in zip(LEVELS, plans):
        _check_plan(res, env, alpha)
        probs.append(_mc_probability(res.distribution, env, samples, np.random.default_rng(0)))
    assert all(a > b for a, b in zip(probs, probs[1:])), probs
    return probs


def test_higher_safety_lower_collision_probability_demo(demo_safe_plans):
    assert [r.alpha for r in demo_safe_plans] == list(LEVELS)
    _monotone(demo_safe_plans, 20000)


@pytest.mark.slow
def test_higher_safety_lower_collision_probability_demo_1e5():
    env = demo_environment()
    plans = [plan_safe(env, [0.05, 0.05], [0.95, 0.95], a, seed=0, fresh_process=True) for a in LEVELS]
    _monotone(plans, 100000)


def test_plan_safe_errors():
    env = demo_environment()
    with pytest.raises(PlanningError, match="inside an obstacle"):
        plan_safe(env, [0.3, 0.3], [0.95, 0.95], 0.9)
    with pytest.raises(PlanningError, match="outside the workspace"):
        plan_safe(env, [0.05, 0.05], [1.5, 0.95], 0.9)
    # start 0.02 from an obstacle: closer than the 99% ellipse radius
    with pytest.raises(PlanningError, match="clearance"):
        plan_safe(env, [0.5, 0.02], [0.95, 0.95], 0.99)
    wall = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.box([0.45, -0.1], [0.55, 1.1])])
    with pytest.raises(PlanningError, match="no plan satisfying"):
        plan_safe(wall, [0.2, 0.5], [0.8, 0.5], 0.5, iterations=200, max_attempts=2)
