"""The half-plane expectations and the step events built on them, against
independent references: scipy's 2D and 3D quadrature of the closed-form
crossing over the Gaussian ends, and Monte Carlo of the ends."""

import numpy as np
import pytest
from scipy import integrate, stats

from trajrisk.closed_loop import closed_loop_distribution
from trajrisk.continuous import refine, step_event_probabilities
from trajrisk.continuous.bridge import crossing
from trajrisk.continuous.halfplane import line_crossing, line_pair_lower
from trajrisk.continuous.refine import subsample
from trajrisk.geometry import Environment, Polytope
from trajrisk.models import ground_robot
from trajrisk.plans import Plan

# (mean of D0, D1), their sd and correlation, sigma^2: a graze, a far pass, an
# end beyond the line, a negative correlation, a thin bridge, a degenerate end
CASES = [
    ((0.02, 0.03), (0.013, 0.013), 0.9, 2.5e-5),
    ((0.4, 0.5), (0.2, 0.3), 0.5, 0.05),
    ((-0.1, 0.2), (0.1, 0.1), 0.3, 0.02),
    ((0.1, 0.1), (0.1, 0.2), -0.6, 0.03),
    ((0.05, 0.02), (0.05, 0.04), 0.95, 1e-4),
    ((0.05, 0.04), (0.0, 0.02), 0.0, 1e-3),
]


def _reference(mean, sd, rho, s2):
    """E[crossing(D0, D1)] by scipy: P(D0 <= 0 or D1 <= 0) + dblquad over the positive quadrant."""
    if sd[0] == 0:
        f = lambda y: crossing(mean[0], y, s2) * stats.norm.pdf(y, mean[1], sd[1])  # noqa: E731
        lo, hi = mean[1] - 12 * sd[1], mean[1] + 12 * sd[1]
        return integrate.quad(f, lo, hi, points=[x for x in (0.0, mean[1]) if lo < x < hi], limit=400)[0]
    cov = np.array([[sd[0] ** 2, rho * sd[0] * sd[1]], [rho * sd[0] * sd[1], sd[1] ** 2]])
    mvn = stats.multivariate_normal(mean, cov)
    quad = 1.0 - mvn.cdf([np.inf, 0.0]) - mvn.cdf([0.0, np.inf]) + mvn.cdf([0.0, 0.0])  # P(both > 0)
    hi = [m + 9 * s for m, s in zip(mean, sd)]
    g = lambda y, x: np.exp(-2 * x * y / s2) * mvn.pdf([x, y])  # noqa: E731
    inner = integrate.dblquad(g, 0, hi[0], 0, hi[1], epsabs=1e-10, epsrel=1e-8)[0]
    return (1.0 - quad) + inner


def _arrays(cases):
    mean = np.array([c[0] for c in cases], float)
    cov = np.array([[[a * a, r * a * b], [r * a * b, b * b]] for (_, (a, b), r, _) in cases])
    return mean, cov, np.array([c[3] for c in cases])


@pytest.mark.parametrize("cases", [CASES[2::3], pytest.param(CASES, marks=pytest.mark.slow)])
def test_line_crossing_against_scipy_quadrature(cases):
    mean, cov, s2 = _arrays(cases)
    I = line_crossing(mean, cov, s2)
    for k, c in enumerate(cases):
        ref = _reference(*c)
        # the estimate is within its error estimate (and much closer), the bracket contains it
        assert abs(I.value[k] - ref) <= max(I.err[k], 1e-9), (c, I.value[k], ref, I.err[k])
        assert I.lo[k] <= ref + 1e-9 and ref <= I.up[k] + 1e-9, (c, I.lo[k], I.up[k], ref)
        assert I.up[k] - I.lo[k] < 0.05  # first order: widest at a graze (0.028 in the first case)


def test_line_crossing_is_symmetric_in_the_ends():
    mean, cov, s2 = _arrays(CASES)
    a = line_crossing(mean, cov, s2)
    b = line_crossing(mean[:, ::-1], cov[:, ::-1, ::-1], s2)
    assert np.allclose(a.value, b.value, atol=1e-8)


def test_line_pair_lower_is_below_a_monte_carlo_of_the_product():
    rng = np.random.default_rng(5)
    mean = np.array([[0.03, 0.02, 0.04], [0.2, 0.1, 0.15], [0.05, -0.02, 0.05]])
    base = np.array([[1.0, 0.9, 0.8], [0.9, 1.0, 0.9], [0.8, 0.9, 1.0]])
    cov = np.stack([base * 0.015**2, base * 0.1**2, np.diag([0.02, 0.03, 0.02]) ** 2])
    s2 = np.array([2.5e-5, 0.01, 1e-3])
    lo = line_pair_lower(mean, cov, s2, s2)
    for k in range(3):
        x = rng.multivariate_normal(mean[k], cov[k], size=100_000)
        c = crossing(x[:, 0], x[:, 1], s2[k]) * crossing(x[:, 1], x[:, 2], s2[k])
        assert lo.value[k] - lo.err[k] <= c.mean() + 4 * c.std() / np.sqrt(c.size)
        assert lo.lo[k] <= c.mean() + 4 * c.std() / np.sqrt(c.size)
        assert lo.value[k] > 0.5 * c.mean()  # and not vacuous


@pytest.fixture(scope="module")
def corner():
    plan = Plan.from_waypoints([[0.3, 0.3], [0.45, 0.35], [0.6, 0.4]], step=0.03)
    env = Environment(Polytope.box([0, 0], [1, 1]), (Polytope.box([0.44, 0.37], [0.6, 0.5]),))
    return closed_loop_distribution(ground_robot(plan, Z=2e-3, V=1e-3), plan), env


def test_step_events_against_a_monte_carlo_of_the_ends(corner):
    # P(S_t) from sampled ends and the exact pointwise bounds of q (bridge.touch_bounds)
    from trajrisk.continuous.bridge import Polygons, touch_bounds

    dist, env = corner
    ev = step_event_probabilities(dist, env)
    evp = step_event_probabilities(dist, env, error="proven")
    rng = np.random.default_rng(2)
    W = dist.intra_step.law.bridge_cov
    for t in range(dist.T):
        J = np.block([[dist.marginal_cov[t], dist.consecutive_cov[t]], [dist.consecutive_cov[t].T, dist.marginal_cov[t + 1]]])
        y = rng.multivariate_normal(np.concatenate([dist.mean[t], dist.mean[t + 1]]), J, size=4000)
        lo, up = touch_bounds(y[:, :2], y[:, 2:], Polygons(list(env.obstacles), W[t]))
        se = max(up.std(), lo.std()) / np.sqrt(y.shape[0]) + 2.0 / y.shape[0]  # rare masses: unseen in 4000 samples
        for e in (ev, evp):
            assert e.p[t] + e.p_err[t] >= lo.mean() - 4 * se
            assert e.p[t] - e.p_err[t] <= up.mean() + 4 * se
    # the proven brackets are wider; certified when the grid events are too
    assert np.all(evp.p_err >= ev.p_err * (1 - 1e-6) - 1e-12) and not ev.certified_p


def test_subsample_keeps_the_joint_law(corner):
    dist, _ = corner
    r = refine(dist, 4).distribution
    idx = np.array([1, 3, 5, 7, 12, 13])
    q = subsample(r, idx)
    assert np.allclose(q.mean, r.mean[idx]) and np.allclose(q.marginal_cov, r.marginal_cov[idx], atol=1e-18)
    for k in range(idx.size - 1):
        assert np.allclose(q.consecutive_cov[k], r.cov(idx[k], idx[k + 1]), atol=1e-18)
    with pytest.raises(ValueError, match="^index:"):
        subsample(r, [3, 2])


def test_step_events_clean_errors(corner):
    dist, env = corner
    with pytest.raises(ValueError, match="^error:"):
        step_event_probabilities(dist, env, error="loose")
    with pytest.raises(ValueError, match="^method:"):
        step_event_probabilities(dist, env, method="dice")


def _walls():
    plan = Plan.from_waypoints([[0.1, 0.5], [0.9, 0.5]], step=0.04)
    walls = (Polytope.box([0.2, 0.535], [0.8, 0.7]), Polytope.box([0.2, 0.3], [0.8, 0.465]))
    env = Environment(Polytope.box([0, 0], [1, 1]), walls)
    return closed_loop_distribution(ground_robot(plan, Z=2e-3, V=1e-3), plan), env


def test_two_walls_lower_values_add_up():
    # a corridor: the lower values sum over the walls minus the overlaps (opposite facets' products)
    dist, env = _walls()
    ev = step_event_probabilities(dist, env)
    one = step_event_probabilities(dist, Environment(env.workspace, env.obstacles[:1]))
    lo, lo1 = ev.p - ev.p_err, one.p - one.p_err
    assert np.all(lo >= lo1 - 1e-12) and lo.max() > 1.5 * lo1.max()
    assert np.all(ev.p + ev.p_err >= lo)


@pytest.mark.slow
def test_two_walls_bracket_the_continuous_monte_carlo():
    from trajrisk.bounds import BOUNDS
    from trajrisk.estimators import continuous_monte_carlo

    dist, env = _walls()
    ev = step_event_probabilities(dist, env)
    tab = continuous_monte_carlo(dist, env, samples=3000, depth=5, rng=4)
    risk, se = tab.value(), max(tab.std_error(), 1 / 3000)
    assert BOUNDS["hunter_chain"].func(ev) >= risk - 4 * se
    assert BOUNDS["frechet"].func(ev) <= risk + 4 * se
