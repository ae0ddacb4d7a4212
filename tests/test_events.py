"""Tests of event_probabilities: against direct kernel calls, Monte Carlo,
the screening rules, and the EventProbabilities contract."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trajrisk import gaussian as G
from trajrisk.distribution import TrajectoryDistribution
from trajrisk.events import EventProbabilities, event_probabilities, obstacle_masses
from trajrisk.geometry import Environment, Polytope



def ar1_distribution(T=10, d=2, rho=0.9, sigma=0.08, seed=0):
    """A dense AR(1)-like joint Gaussian of T+1 positions; x_0 exact."""
    rng = np.random.default_rng(seed)
    t = np.arange(T + 1)
    mean = np.stack([np.linspace(0.1, 0.9, T + 1), 0.5 + 0.1 * np.sin(t)] + ([0.5 + 0 * t] if d == 3 else []), axis=1)
    s = sigma * np.sqrt(np.minimum(t, 4) / 4)  # grows, then saturates
    corr = rho ** np.abs(t[:, None] - t[None, :])
    A = rng.normal(size=(d, d)) * 0.3 + np.eye(d)
    shape = A @ A.T
    shape /= np.trace(shape) / d
    cov = np.kron(corr * np.outer(s, s), shape)
    return TrajectoryDistribution.from_dense(mean, cov)


def env2d():
    return Environment(
        Polytope.box([0, 0], [1, 1]),
        [
            Polytope.box([0.3, 0.45], [0.4, 0.6]),
            Polytope.from_vertices([[0.6, 0.3], [0.75, 0.35], [0.65, 0.48]]),
            Polytope.box([0.05, 0.8], [0.2, 0.95]),
        ],
    )


def test_p_matches_kernels_and_monte_carlo():
    dist = ar1_distribution()
    env = env2d()
    ep = event_probabilities(dist, env, pairs="none")
    assert isinstance(ep, EventProbabilities)
    pl, el = obstacle_masses(dist, env)
    assert pl.shape == (dist.steps, 3)
    for t in range(dist.steps):
        want = sum(
            G.polygon_mass(dist.mean[t][None], dist.marginal_cov[t][None], ob.vertices[None])[0][0] for ob in env.obstacles
        )
        assert abs(ep.p[t] - want) <= 1e-15 + ep.p_err[t]
    assert ep.p_err.max() < 1e-12
    assert np.all(np.isnan(ep.p_consecutive)) and ep.p_pair is None and ep.pairs == "none"
    # Monte Carlo, 5 standard errors
    x = dist.sample(200_000, np.random.default_rng(1))
    hit = env.in_collision(x)  # (n, T+1)
    f = hit.mean(axis=0)
    n = x.shape[0]
    se = np.sqrt(ep.p * (1 - ep.p) / n) + 2.0 / n
    assert np.all(np.abs(f - ep.p) <= 5 * se)


def test_pairs_against_direct_kernels_and_monte_carlo():
    dist = ar1_distribution(T=8, rho=0.95)
    env = env2d()
    ep = event_probabilities(dist, env, pairs="all", tol=1e-10)
    assert ep.pairs == "all" and ep.p_pair.shape == (9, 9)
    assert np.allclose(ep.p_pair, ep.p_pair.T) and np.allclose(np.diag(ep.p_pair), ep.p)
    assert ep.max_abs_error <= 1e-10
    L = len(env.obstacles)
    for s in range(dist.steps):
        for t in range(s + 1, dist.steps):
            tot = tot_err = 0.0
            for a in range(L):
                for b in range(L):
                    v, e = G.polygon_pair_mass(
                        dist.mean[s][None], dist.marginal_cov[s][None], env.obstacles[a].vertices[None],
                        dist.mean[t][None], dist.marginal_cov[t][None], env.obstacles[b].vertices[None],
                        dist.cov(s, t)[None],
                    )
                    tot += v[0]
                    tot_err += e[0]
            assert abs(ep.p_pair[s, t] - tot) <= ep.p_pair_err[s, t] + tot_err
    # Monte Carlo of the joint events
    x = dist.sample(200_000, np.random.default_rng(2))
    hit = env.in_collision(x).astype(float)
    f = hit.T @ hit / x.shape[0]
    n = x.shape[0]
    se = np.sqrt(ep.p_pair * (1 - ep.p_pair) / n) + 2.0 / n  # model standard error
    assert np.all(np.abs(f - ep.p_pair) <= 5 * se)


def test_consecutive_matches_all_and_avoids_pair_cov():
    dist = ar1_distribution(T=12, rho=0.99)
    env = env2d()
    full = event_probabilities(dist, env, pairs="all")
    # a stand-in without pair_cov: 'consecutive' must not need it
    class NoPairs:
        mean = dist.mean
        marginal_cov = dist.marginal_cov
        consecutive_cov = dist.consecutive_cov
        steps = dist.steps

        @property
        def pair_cov(self):
            raise AssertionError("pairs='consecutive' touched pair_cov")

    cons = event_probabilities(NoPairs(), env, pairs="consecutive")
    assert cons.pairs == "consecutive" and cons.p_pair is None
    assert np.all(np.abs(cons.p_consecutive - full.p_consecutive) <= cons.p_consecutive_err + full.p_consecutive_err + 1e-15)
    assert cons.seconds > 0


def test_screening_error_covers_skipped_mass():
    dist = ar1_distribution(T=10)
    env = env2d()
    loose = event_probabilities(dist, env, pairs="all", tol=1e-3)
    tight = event_probabilities(dist, env, pairs="all", tol=1e-12)
    diff = np.abs(loose.p_pair - tight.p_pair)
    assert np.all(diff <= loose.p_pair_err + tight.p_pair_err + 1e-15)
    assert loose.max_abs_error <= 1e-3
    # skipped pairs are 0 with their upper bound as error
    skipped = (loose.p_pair == 0) & (tight.p_pair > 0)
    assert np.all(loose.p_pair_err[skipped] >= tight.p_pair[skipped])
    # free bounds hold
    P, p = tight.p_pair, tight.p
    assert np.all(P <= np.minimum(p[:, None], p[None, :]) + 1e-12)


def test_start_on_plan_and_no_obstacles():
    dist = ar1_distribution(T=5)
    ep = event_probabilities(dist, Environment(Polytope.box([0, 0], [1, 1]), []), pairs="all")
    assert np.all(ep.p == 0) and np.all(ep.p_pair == 0)
    # step 0 has zero covariance: p_0 is an indicator (closed obstacle)
    env = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.box([0.05, 0.4], [0.2, 0.6])])
    ep = event_probabilities(dist, env, pairs="consecutive")
    assert ep.p[0] == 1.0 and ep.p_err[0] == 0.0
    assert abs(ep.p_consecutive[0] - ep.p[1]) <= ep.p_consecutive_err[0] + 1e-15


def test_3d_environment():
    dist = ar1_distribution(T=4, d=3)
    env = Environment(Polytope.box([0, 0, 0], [1, 1, 1]), [Polytope.box([0.3, 0.4, 0.4], [0.5, 0.6, 0.6])])
    ep = event_probabilities(dist, env, pairs="all")
    want, _ = G.polytope_mass_3d(dist.mean, dist.marginal_cov, env.obstacles[0])
    assert np.allclose(ep.p, want, atol=1e-14)
    # pairs: each value is within its error plus 5 standard errors of Monte Carlo
    n = 200_000
    x = dist.sample(n, rng=4)
    hit = env.in_collision(x).astype(float)
    emp = hit.T @ hit / n
    se = np.sqrt(np.maximum(emp * (1 - emp), 1 / n) / n)
    assert np.all(np.abs(emp - ep.p_pair) <= ep.p_pair_err + 5 * se)


def test_3d_pairs_report_progress():
    dist = ar1_distribution(T=4, d=3)
    env = Environment(Polytope.box([0, 0, 0], [1, 1, 1]), [Polytope.box([0.3, 0.4, 0.4], [0.5, 0.6, 0.6])])
    calls = []
    ep = event_probabilities(dist, env, pairs="consecutive", progress=lambda done, total: calls.append((done, total)))
    assert calls and calls[-1][0] == calls[-1][1] and [d for d, _ in calls] == list(range(1, len(calls) + 1))
    # the same values as without it
    ref = event_probabilities(dist, env, pairs="consecutive")
    assert np.array_equal(ep.p_consecutive, ref.p_consecutive)


def test_bad_arguments():
    dist = ar1_distribution(T=3)
    with pytest.raises(ValueError, match="pairs"):
        event_probabilities(dist, env2d(), pairs="some")
    with pytest.raises(ValueError, match="tol"):
        event_probabilities(dist, env2d(), tol=0)
    env3 = Environment(Polytope.box([0, 0, 0], [1, 1, 1]), [])
    with pytest.raises(ValueError, match="environment"):
        obstacle_masses(dist, env3)


def test_values_unchanged_by_the_core_rework():
    # Every bound of the demo, the bundled examples and two harder plans
    # (the demo with its noise tripled, and a drone between two boxes) equals
    # the value the code had before the numerical core was reorganized
    # (commit fb88e28), within twice the sum of the two versions' numerical
    # error widths w = |bound at the safe inputs - bound at the nominal
    # inputs|: each version's nominal value is within w of the bound at the
    # exact inputs (the screens answer some pairs by half their bound, with
    # the other half as error), and its safe value a further w away.
    import dataclasses
    import json

    import yaml

    from trajrisk.bounds import compute_bounds
    from trajrisk.scenario import parse_scenario

    here = Path(__file__).parent
    ref = json.loads((here / "data" / "reference_bounds.json").read_text())
    for name, rec in ref["scenarios"].items():
        sc = parse_scenario(yaml.safe_load((here.parent / rec["file"]).read_text()) if "file" in rec else rec["scenario"])
        ev = event_probabilities(sc.distribution(), sc.environment, pairs="all")
        zero = lambda a: np.zeros_like(a)  # noqa: E731
        nominal = compute_bounds(dataclasses.replace(ev, p_err=zero(ev.p_err), p_consecutive_err=zero(ev.p_consecutive_err),
                                                     p_pair_err=zero(ev.p_pair_err)))
        got = compute_bounds(ev)
        for bound, old in rec["bounds"].items():
            width = abs(got[bound] - nominal[bound])
            assert abs(got[bound] - old["value"]) <= 2 * (old["width"] + width) + 1e-15, (name, bound, got[bound], old)

def test_long_plans_report_progress_in_2d():
    import yaml

    from trajrisk.scenario import bundled_path, parse_scenario

    data = yaml.safe_load(bundled_path("demo").read_text())
    data["plan"]["steps"] = 90
    data["plan"].pop("step")
    data["noise"] = {"Z": 3e-3, "V": 3e-3}
    sc = parse_scenario(data)
    calls = []
    ev = event_probabilities(sc.distribution(), sc.environment, pairs="all", tol=1e-6, progress=lambda d, n: calls.append((d, n)))
    assert len(calls) >= 2 and calls[-1][0] == calls[-1][1] and [d for d, _ in calls] == list(range(1, len(calls) + 1))
    # without a callback the pairs go to the kernel in one call: the same values
    quiet = event_probabilities(sc.distribution(), sc.environment, pairs="all", tol=1e-6)
    assert np.array_equal(ev.p_pair, quiet.p_pair) and np.array_equal(ev.p_pair_err, quiet.p_pair_err)


def test_long_plans_keep_summaries_that_give_the_same_bounds(monkeypatch):
    # the all-pairs bounds of a plan past the dense limit come from the pairs
    # visited in blocks of rows (memory like T): the same values as from the matrices
    import yaml

    from trajrisk import events as E
    from trajrisk.bounds import compute_bounds
    from trajrisk.scenario import bundled_path, parse_scenario

    data = yaml.safe_load(bundled_path("demo").read_text())
    data["plan"] = {"waypoints": data["plan"]["waypoints"], "steps": 300}
    dist = parse_scenario(data).distribution()
    env = parse_scenario(data).environment
    dense = E.event_probabilities(dist, env, pairs="all", tol=1e-8)
    monkeypatch.setattr(E, "DENSE_STEPS", 100)
    monkeypatch.setattr(E, "_ROW_BLOCK", 37)  # blocks that do not divide the rows
    streamed = E.event_probabilities(dist, env, pairs="all", tol=1e-8)
    assert streamed.p_pair is None and streamed.pair_summary is not None and streamed.pairs == "all"
    np.testing.assert_array_equal(streamed.p_consecutive, dense.p_consecutive)
    a, b = compute_bounds(dense), compute_bounds(streamed)
    assert a.keys() == b.keys()
    from trajrisk.bounds import BOUNDS

    for name in (n for n in a if BOUNDS[n].triples is None):  # the third-order ones need triples, not in summaries
        assert abs(a[name] - b[name]) <= 1e-12 * max(a[name], 1e-300), (name, a[name], b[name])
    assert abs(streamed.max_abs_error - dense.max_abs_error) <= 1e-15
