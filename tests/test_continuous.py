"""Continuous-time risk: bridge formulas, the refined chain, step events, Rice, the estimator, the plumbing.

References are independent of the code under test: numerical integration
(scipy.integrate), the half-plane formula as the wedge series' special case,
closed-form covariances of the Brownian bridge, and (slow) simulation with
stated tolerances.
"""

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import integrate

from trajrisk.continuous import LatticeRule, refine, rice_bound, step_event_probabilities
from trajrisk.continuous.bridge import Polygons, crossing, expected_crossing, touch_bounds, wedge_avoidance
from trajrisk.estimators import continuous_monte_carlo, step_event_monte_carlo
from trajrisk.geometry import Environment, Polytope
from trajrisk.intra_step import van_loan
from trajrisk.models import double_integrator
from trajrisk.plans import Plan
from trajrisk.report import evaluate_distribution
from trajrisk.closed_loop import closed_loop_distribution
from trajrisk.models import ground_robot


def test_expected_crossing_against_quadrature():
    for d0, mu, s, s2 in [(0.5, 0.2, 0.3, 0.4), (0.1, -0.3, 0.2, 0.05), (2.0, 3.0, 0.5, 1.0), (0.3, 0.0, 1e-3, 0.2)]:
        f = lambda x: crossing(d0, x, s2) * np.exp(-0.5 * ((x - mu) / s) ** 2) / (np.sqrt(2 * np.pi) * s)  # noqa: E731
        ref = integrate.quad(f, -np.inf, 0)[0]
        ref += integrate.quad(f, 0, max(mu, 0.0) + 20 * s, points=[mu] if mu > 0 else None, limit=200)[0]
        assert expected_crossing(d0, mu, s, s2) == pytest.approx(ref, abs=1e-9)
    assert expected_crossing(-0.1, 1.0, 1.0, 1.0) == 1.0


@given(st.floats(0.05, 3.0), st.floats(0.1, 3.0), st.floats(0.1, 3.0), st.floats(0.1, 3.0))
def test_wedge_series_at_a_straight_angle_is_the_half_plane_formula(r, rho, th, ph):
    th, ph = th % np.pi, ph % np.pi
    v, ok = wedge_avoidance(np.array([r]), np.array([th]), np.array([rho]), np.array([ph]), np.array([np.pi]))
    if r * rho * (1 - np.cos(th - ph)) < 6:  # the exponential factor small: the series is always usable
        assert ok[0]
    if ok[0]:  # else its rounding bound exceeds ROUNDING and it is not used
        assert 1 - v[0] == pytest.approx(np.exp(-2 * r * np.sin(th) * rho * np.sin(ph)), abs=1e-8)


def test_touch_bounds_where_the_wedge_series_rounds_badly():
    # a bridge passing a vertex with exponential factor e^21.6: the series was
    # 1e-5 off and put the lower bound above the upper one; now not used there
    W = np.array([[1e-3, 3e-4], [3e-4, 7e-4]])
    lo, up = touch_bounds(np.array([[0.453125, -0.0625]]), np.array([[-0.0234375, -0.0234375]]), Polygons([_square()], W))
    assert 0 <= lo[0] <= up[0]
    assert up[0] == pytest.approx(0.0152178, abs=1e-5)  # the exact cone probability (mpmath) is 0.01521785


def _square():
    return Polytope.box([0.0, 0.0], [1.0, 1.0])


@given(st.lists(st.floats(-0.3, 1.3), min_size=4, max_size=4), st.floats(1e-3, 0.05))
def test_touch_bounds_are_ordered_and_one_inside(xy, var):
    a, b = np.array([xy[:2]]), np.array([xy[2:]])
    W = np.array([[var, 0.3 * var], [0.3 * var, 0.7 * var]])
    lo, up = touch_bounds(a, b, Polygons([_square()], W))
    assert 0 <= lo[0] <= up[0] + 1e-12 <= 1 + 1e-12
    if _square().contains(a[0]) or _square().contains(b[0]):
        assert lo[0] == up[0] == 1.0


def test_touch_bounds_are_exact_along_a_long_facet():
    # far from the vertices a polygon is a half-plane: both bounds equal the formula
    big = Polytope.box([-10.0, 0.0], [10.0, 20.0])
    a, b = np.array([[0.0, -0.1]]), np.array([[0.05, -0.05]])
    W = 0.01 * np.eye(2)
    lo, up = touch_bounds(a, b, Polygons([big], W))
    exact = np.exp(-2 * 0.1 * 0.05 / 0.01)
    assert lo[0] == pytest.approx(exact, rel=1e-9) and up[0] == pytest.approx(exact, rel=1e-9)


def test_van_loan_matches_the_double_integrator_closed_form():
    h, q = 0.3, 0.7
    A = np.array([[[0.0, 1.0], [0.0, 0.0]]])
    B = np.array([[[0.0], [1.0]]])
    Q = np.array([[[0.0, 0.0], [0.0, q]]])
    Phi, Gam, W = van_loan(A, B, Q, np.array([h]))
    assert np.allclose(Phi[0], [[1, h], [0, 1]])
    assert np.allclose(Gam[0], [[h * h / 2], [h]])
    assert np.allclose(W[0], q * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]]))


@pytest.fixture(scope="module")
def small():
    plan = Plan.from_waypoints([[0.3, 0.3], [0.45, 0.35], [0.6, 0.4]], step=0.03)
    env = Environment(Polytope.box([0, 0], [1, 1]), (Polytope.from_vertices([[0.40, 0.39], [0.55, 0.37], [0.5, 0.5]]),))
    return closed_loop_distribution(ground_robot(plan, Z=2e-3, V=1e-3), plan), env


def test_refined_chain_is_the_chain_at_the_instants_plus_bridges(small):
    dist, _ = small
    r = refine(dist, 2).distribution
    assert np.allclose(r.marginal_cov[::2], dist.marginal_cov, atol=1e-18)
    W = dist.intra_step.law.bridge_cov
    for t in (0, 3, 7):
        C = dist.cov(t, t + 1)
        mid = 0.25 * (dist.marginal_cov[t] + dist.marginal_cov[t + 1] + C + C.T) + 0.25 * W[t]
        assert np.allclose(r.marginal_cov[2 * t + 1], mid, atol=1e-18)
        assert np.allclose(r.mean[2 * t + 1], 0.5 * (dist.mean[t] + dist.mean[t + 1]))


def test_refined_double_integrator_velocity_at_the_instants():
    T = 12
    x = np.zeros((T + 1, 4))
    x[:, 0] = np.linspace(0.1, 0.5, T + 1)
    x[:, 2] = 0.4 / (T * 0.1)
    plan = Plan.from_states(x)
    dist = closed_loop_distribution(double_integrator(plan, q=1e-2, V=1e-4, dt=0.1), plan, Q=1.0, R=0.01)
    ref = refine(dist, 4)
    z = ref.distribution.state_cov[::4]
    vel = np.einsum("gij,gjk,glk->gil", ref.velocity_map[::4], z, ref.velocity_map[::4])
    # the chain's own velocity covariance: rows 2, 3 of its true state
    S = dist.state_cov[:, 2:4, 2:4]
    assert np.allclose(vel, S, atol=1e-15)
    assert np.allclose(ref.velocity_mean[::4], x[:, 2:])


@pytest.mark.parametrize("kw", [{}, {"error": "proven"}, {"method": "lattice", "rule": LatticeRule(shifts=4)},
                                {"method": "hybrid", "rule": LatticeRule(shifts=4)}])
def test_step_events_bracket_their_monte_carlo(small, kw):
    dist, env = small
    ev = step_event_probabilities(dist, env, **kw)
    lo, up = ev.p - ev.p_err, ev.p + ev.p_err
    assert np.all(lo <= up) and ev.steps == dist.T
    # the continuous-time risk from simulated paths (Brownian bridge, refined 5 levels)
    tab = continuous_monte_carlo(dist, env, samples=2000, depth=5, rng=3)
    risk, se = tab.value(), tab.std_error()
    from trajrisk.bounds import BOUNDS

    assert BOUNDS["hunter_chain"].func(ev) >= risk - 4 * se
    assert BOUNDS["frechet"].func(ev) <= risk + 4 * se
    assert np.all(tab.hits_low <= tab.hits_up)


def test_step_event_monte_carlo_agrees_with_the_bounds_and_the_risk(small):
    dist, env = small
    tab = step_event_monte_carlo(dist, env, samples=4000, depth=5, rng=5)
    n = tab.samples
    # per path: runs of hits <= hits, and at least one run when there is a hit
    assert tab.boole[0] >= tab.chain[0] >= tab.union[0]
    assert tab.ratios() == pytest.approx({"boole": tab.boole[0] / tab.union[0], "chain": tab.chain[0] / tab.union[0]})
    assert tab.chain[0] == pytest.approx(tab.p_step.sum() - tab.p_consecutive.sum(), abs=1e-12)
    # each P(S_t) inside the deterministic bracket of step_event_probabilities (4 binomial SE)
    ev = step_event_probabilities(dist, env, error="proven")
    se = np.sqrt(np.maximum(tab.p_step * (1 - tab.p_step), 1.0 / n) / n)
    assert np.all(tab.p_step <= ev.p + ev.p_err + 4 * se)
    assert np.all(tab.p_step >= ev.p - ev.p_err - 4 * se)
    # the union is the continuous-time risk: the same estimate as continuous_monte_carlo
    ref = continuous_monte_carlo(dist, env, samples=4000, depth=5, rng=6)
    assert abs(tab.union[0] - ref.value()) <= 4 * np.hypot(tab.union[1], ref.std_error())
    with pytest.raises(ValueError, match="samples"):
        step_event_monte_carlo(dist, env, samples=1)


def test_evaluate_continuous_report_and_json(small):
    dist, env = small
    rep = evaluate_distribution(dist, env, time="continuous", samples=300, rng=0, bounds=["step_chain", "grid_frechet"])
    d = rep.to_dict()
    assert d["time"] == "continuous"
    assert set(d["bounds"]) == {"step_chain", "grid_frechet"} and "continuous_monte_carlo" in d["estimates"]
    assert "time: continuous" in rep.table()
    json.dumps(d)
    with pytest.raises(ValueError, match="^bounds: unknown continuous-time bound 'boole'"):
        evaluate_distribution(dist, env, time="continuous", bounds=["boole"])
    with pytest.raises(ValueError, match="^time: expected"):
        evaluate_distribution(dist, env, time="sometimes")
    assert d["step_method"] == "halfplane" and "step events by halfplane" in rep.table()


def test_step_method_chooses_how_the_step_events_are_bounded(small, capsys):
    dist, env = small
    rep = evaluate_distribution(dist, env, time="continuous", bounds=["step_chain"], step_method="lattice")
    direct = step_event_probabilities(dist, env, method="lattice")
    from trajrisk.bounds import BOUNDS

    assert rep.step_method == "lattice" and rep.to_dict()["step_method"] == "lattice"
    assert rep.bounds["step_chain"].value == pytest.approx(BOUNDS["hunter_chain"].func(direct), rel=1e-12)
    with pytest.raises(ValueError, match="^step_method: only with time 'continuous'"):
        evaluate_distribution(dist, env, step_method="lattice")
    with pytest.raises(ValueError, match="^step_method: expected"):
        evaluate_distribution(dist, env, time="continuous", step_method="exact")
    from trajrisk.cli import main

    assert main(["evaluate", "demo", "--samples", "0", "--step-method", "hybrid"]) == 2
    assert "step_method: only with time 'continuous'" in capsys.readouterr().err


def test_rice_is_stable_in_the_time_grid():
    T = 20
    x = np.zeros((T + 1, 4))
    x[:, 0] = np.linspace(0.1, 0.9, T + 1)
    x[:, 1] = 0.5
    x[:, 2] = 0.8 / (T * 0.1)
    plan = Plan.from_states(x)
    dist = closed_loop_distribution(double_integrator(plan, q=2e-2, V=1e-4, dt=0.1), plan, Q=1.0, R=0.01)
    env = Environment(Polytope.box([0, 0], [1, 1]), (Polytope.box([0.45, 0.52], [0.6, 0.7]),))
    r4, e4 = rice_bound(dist, env, points_per_step=4)
    r16, _ = rice_bound(dist, env, points_per_step=16)
    assert 0 < r16 < 1 and abs(r4 - r16) <= 0.01 * r16 + e4


def test_scenario_time_key_and_clean_errors(tmp_path, capsys):
    from trajrisk.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]]}\ntime: sometimes\n")
    assert main(["evaluate", str(bad)]) == 2
    assert capsys.readouterr().err.strip() == "trajrisk: error: time: expected one of discrete, continuous, got 'sometimes'"
    lin = tmp_path / "lin.yaml"
    lin.write_text("plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], steps: 5}\n"
                   "system: {A: [[1, 0], [0, 1]], B: [[1, 0], [0, 1]], W: 1.0e-4, V: 1.0e-4, position: [[1, 0], [0, 1]]}\n")
    assert main(["evaluate", str(lin), "--time", "continuous", "--samples", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trajrisk: error: time: continuous needs a model with an intra-step law") and err.count("\n") == 1


@pytest.mark.slow
def test_tangent_cone_formula_against_simulation():
    # a square corner: the exact cone probability within the fine-step simulation's bias and 4 SE
    rng = np.random.default_rng(0)
    big = Polytope.box([0.0, 0.0], [10.0, 10.0])
    a, b = np.array([[-0.08, 0.02]]), np.array([[0.03, -0.07]])
    lo, up = touch_bounds(a, b, Polygons([big], 0.01 * np.eye(2)))
    n, K = 40_000, 4000
    tau = np.linspace(0, 1, K + 1)
    hits = 0
    for _ in range(n // 2000):
        z = rng.standard_normal((2000, K, 2)) * np.sqrt(0.01 / K)
        B = np.concatenate([np.zeros((2000, 1, 2)), np.cumsum(z, 1)], 1)
        B -= tau[None, :, None] * B[:, -1:]
        path = (1 - tau)[None, :, None] * a[0] + tau[None, :, None] * b[0] + B
        hits += int((path.min(-1) >= 0).any(1).sum())
    p = hits / n
    # a grid of K points misses about 0.58 sqrt(1/K) sigma of overshoot: allow 0.03
    assert lo[0] == pytest.approx(up[0], abs=1e-6)
    assert p - 4 * np.sqrt(p * (1 - p) / n) <= up[0] <= p + 0.03
