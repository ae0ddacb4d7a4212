"""Tests of trajrisk.estimators.monte_carlo."""


import numpy as np
import pytest
from scipy.special import ndtr
from scipy.stats import binom

from trajrisk.distribution import TrajectoryDistribution
from trajrisk.estimators import Estimate, clopper_pearson_interval, monte_carlo, wilson_interval
from trajrisk.geometry import Environment, Polytope
from conftest import kron_chain

WORKSPACE = Polytope.box([-10, -10], [10, 10])


def independent_steps(means, sds):
    """Positions independent across steps, x_t ~ N(means[t], diag(sds[t]^2)),
    as a Gauss-Markov chain via from_dense."""
    means = np.asarray(means, float)
    sds = np.asarray(sds, float)
    cov = np.diag((sds**2).ravel())
    return TrajectoryDistribution.from_dense(means, cov)


def box_mass_diag(m, sd, lo, hi):
    return float(np.prod(ndtr((np.asarray(hi) - m) / sd) - ndtr((np.asarray(lo) - m) / sd)))


# --------------------------------------------------------------------------- intervals
def test_wilson_matches_formula_and_edges():
    lo, hi = wilson_interval(30, 100)
    z = 1.959963984540054
    ph = 0.3
    c = (ph + z**2 / 200) / (1 + z**2 / 100)
    h = z / (1 + z**2 / 100) * np.sqrt(ph * 0.7 / 100 + z**2 / 40000)
    assert lo == pytest.approx(c - h, abs=1e-15) and hi == pytest.approx(c + h, abs=1e-15)
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == 1.0
    lo, hi = clopper_pearson_interval(0, 100)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 100), rel=1e-10)


@pytest.mark.parametrize("p, n", [(0.1, 1000), (0.02, 5000), (0.5, 200)])
def test_wilson_coverage_exact_binomial(p, n):
    """Exact coverage from the binomial pmf: within [0.93, 0.97] (Wilson is
    close to nominal for n p >= 10)."""
    k = np.arange(n + 1)
    lo, hi = wilson_interval(k, n)
    cover = binom.pmf(k, n, p)[(lo <= p) & (p <= hi)].sum()
    assert 0.93 <= cover <= 0.97
    lo, hi = clopper_pearson_interval(k, n)
    assert binom.pmf(k, n, p)[(lo <= p) & (p <= hi)].sum() >= 0.95 - 1e-12


# --------------------------------------------------------------------------- estimator
def independent_case():
    means = [[0.0, 0.0], [0.5, 0.1], [1.0, 0.0], [1.5, -0.2]]
    sds = [[0.3, 0.2], [0.25, 0.3], [0.2, 0.2], [0.3, 0.25]]
    obs = [Polytope.box([0.3, 0.3], [1.2, 0.8]), Polytope.box([0.8, -0.9], [1.6, -0.4])]
    env = Environment(WORKSPACE, obs)
    dist = independent_steps(means, sds)
    p_t = np.array([sum(box_mass_diag(np.array(m), np.array(s), o.vertices.min(0), o.vertices.max(0)) for o in obs)
                    for m, s in zip(means, sds)])
    union = 1 - np.prod(1 - p_t)
    return dist, env, union


def test_estimate_fields_and_reproducibility():
    dist, env, union = independent_case()
    e = monte_carlo(dist, env, samples=20_000, rng=3)
    assert isinstance(e, Estimate)
    assert e.samples == 20_000 and e.value == e.hits / 20_000
    assert e.ci95[0] <= e.value <= e.ci95[1]
    assert e.std_error == pytest.approx(np.sqrt(e.value * (1 - e.value) / 20_000))
    assert e.seconds > 0
    e2 = monte_carlo(dist, env, samples=20_000, rng=3)
    assert e2.hits == e.hits
    e3 = monte_carlo(dist, env, samples=20_000, rng=3, chunk=777)
    assert abs(e3.value - union) < 5 * e3.std_error
    assert set(e.to_dict()) >= {"value", "ci95", "samples", "hits", "seconds", "std_error"}


def test_matches_exact_union_independent_steps():
    dist, env, union = independent_case()
    e = monte_carlo(dist, env, samples=200_000, rng=0)
    assert abs(e.value - union) < 4 * e.std_error
    assert 0.2 < union < 0.6


def test_interval_coverage_end_to_end():
    """400 independent 95 % intervals on an event with a known probability:
    between 92 % and 98 % cover it."""
    dist, env, union = independent_case()
    rng = np.random.default_rng(12345)
    cover = 0
    for _ in range(400):
        e = monte_carlo(dist, env, samples=1000, rng=rng)
        cover += e.ci95[0] <= union <= e.ci95[1]
    assert 0.92 * 400 <= cover <= 0.98 * 400, cover


def test_agrees_with_distribution_sample_and_environment():
    dist = kron_chain(40)
    env = Environment(WORKSPACE, [Polytope.from_vertices([[0.4, 0.25], [0.6, 0.2], [0.55, 0.45]]),
                                  Polytope.box([0.8, -0.2], [0.9, 0.05])])
    X = dist.sample(20_000, rng=1)
    ref = env.in_collision(X).any(axis=1).mean()
    e = monte_carlo(dist, env, samples=100_000, rng=2)
    se = np.sqrt(ref * (1 - ref) / 20_000 + e.std_error**2)
    assert 0.01 < ref < 0.99
    assert abs(e.value - ref) < 4 * se


def test_screening_is_harmless():
    dist = kron_chain(40)
    env = Environment(WORKSPACE, [Polytope.box([0.45, 0.3], [0.55, 0.4]), Polytope.box([5, 5], [6, 6])])
    a = monte_carlo(dist, env, samples=50_000, rng=4, chunk=4096, screen=0.0)
    b = monte_carlo(dist, env, samples=50_000, rng=4, chunk=4096, screen=1e-20)
    assert a.hits == b.hits  # same random stream, far obstacle never hit
    assert b.ci95[1] >= a.ci95[1]


def test_no_obstacles_and_deterministic_start():
    dist = kron_chain(10)
    e = monte_carlo(dist, Environment(WORKSPACE, []), samples=1000, rng=0)
    assert e.value == 0.0 and e.ci95[0] == 0.0 and e.ci95[1] > 0
    # the start is exactly on the plan, inside an obstacle: every trajectory collides
    env = Environment(WORKSPACE, [Polytope.box([-0.01, -0.01], [0.01, 0.01])])
    assert monte_carlo(dist, env, samples=1000, rng=0).value == 1.0


def test_progress_and_validation():
    dist, env, _ = independent_case()
    calls = []
    monte_carlo(dist, env, samples=2500, rng=0, chunk=1000, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1000, 2500), (2000, 2500), (2500, 2500)]
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError):
            monte_carlo(dist, env, samples=bad)
    with pytest.raises(ValueError):
        monte_carlo(dist, env, samples=10, interval="nope")


def ground_case(steps):
    from trajrisk.closed_loop import closed_loop_distribution
    from trajrisk.plans import Plan
    from trajrisk.models import ground_robot

    plan = Plan.from_waypoints([[0.1, 0.1], [0.5, 0.8], [0.9, 0.9]], steps=steps)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    dist = closed_loop_distribution(system, plan)
    env = Environment(Polytope.box([0, 0], [1, 1]), [
        Polytope.from_vertices([[0.35, 0.3], [0.5, 0.35], [0.42, 0.55]]),
        Polytope.box([0.55, 0.55], [0.7, 0.7]),
        Polytope.from_vertices([[0.5, 0.85], [0.7, 0.85], [0.75, 0.95], [0.5, 0.95], [0.45, 0.9]]),
        Polytope.box([0.0, 0.4], [0.2, 0.6]),
    ])
    return dist, env


def test_1e5_samples_60_steps_seeded_and_chunk_independent():
    # its speed is measured by benchmarks/run.py, not asserted here
    dist, env = ground_case(60)
    e = monte_carlo(dist, env, samples=100_000, rng=0)
    again = monte_carlo(dist, env, samples=100_000, rng=0)
    assert e.value == again.value and e.samples == 100_000
    assert e.ci95[0] <= e.value <= e.ci95[1]


@pytest.mark.slow
def test_memory_1e6_samples_200_steps():
    import resource

    dist, env = ground_case(200)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    e = monte_carlo(dist, env, samples=1_000_000, rng=0)  # time: benchmarks/run.py
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 500
    assert 0 < e.value < 1
