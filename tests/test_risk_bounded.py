"""trajrisk.planning.plan_risk_bounded (and its shortcutting and baselines): the budget is respected,
certified by evaluate, reproducible from the seed; the errors; the CLI; the experiment."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

from trajrisk.bounds import default_bounds
from trajrisk.cli import main
from trajrisk.closed_loop import Execution
from trajrisk.estimators import monte_carlo
from trajrisk.geometry import Environment, Polytope
from trajrisk.models import ModelSpec
from trajrisk.planning import PlanningError, plan_risk_bounded
from trajrisk.planning.belief import causal_loop
from trajrisk.planning.risk_baselines import _bisect
from trajrisk.planning.roadmap import path_length, path_plan
from trajrisk.planning.smoothing import PathEvaluator, smooth
from trajrisk.report import evaluate_distribution

UNIT = Polytope.box([0, 0], [1, 1])
# three obstacles across the straight line, with gaps between them
ENV = Environment(UNIT, [
    Polytope.from_vertices([[0.28, 0.15], [0.42, 0.22], [0.38, 0.50], [0.25, 0.42]]),
    Polytope.box([0.50, 0.40], [0.62, 0.72]),
    Polytope.from_vertices([[0.68, 0.18], [0.86, 0.26], [0.74, 0.40]]),
])
START, GOAL = [0.08, 0.30], [0.92, 0.62]
# a single gap to pass: its risk cannot go below what the gap's width allows
GAP = Environment(UNIT, [Polytope.box([0.45, 0.0], [0.55, 0.47]), Polytope.box([0.45, 0.53], [0.55, 1.0])])
FAST = dict(samples=150, step=0.05)


@pytest.fixture(scope="module")
def plans():
    return {0.05: plan_risk_bounded(ENV, START, GOAL, 0.05, seed=3, **FAST)}


@pytest.fixture(scope="module")
def more_plans(plans):
    return {**plans, **{r: plan_risk_bounded(ENV, START, GOAL, r, seed=3, **FAST) for r in (0.01, 0.3)}}


def _check_plan(res, risk, step):
    """The plan meets its budget by evaluate's own certificate, recomputed from its states."""
    ex = Execution()
    assert res.certified <= risk and res.risk == risk and res.bound == "hunter_chain"
    # the certificate is evaluate's, recomputed independently from the plan's states
    rep = evaluate_distribution(ex.distribution(res.plan), ENV, bounds=["hunter_chain"])
    assert rep.bounds["hunter_chain"].value == pytest.approx(res.certified, rel=1e-12)
    assert set(res.report.bounds) == set(default_bounds())  # every other bound of evaluate's default set too
    assert res.report.bounds["hunter"].value <= res.certified + 1e-12
    st = res.plan.states
    np.testing.assert_array_equal(st[0], START)
    np.testing.assert_array_equal(st[-1], GOAL)
    assert np.linalg.norm(np.diff(st, axis=0), axis=1).max() <= step * (1 + 1e-12)
    assert ENV.segments_free(st[:-1], st[1:]).all()
    np.testing.assert_array_equal(path_plan(res.waypoints, step).states, st)
    assert res.length == pytest.approx(path_length(res.waypoints))
    assert res.seconds > 0 and res.rounds >= 1


def test_the_budget_is_certified_by_evaluate(plans):
    _check_plan(plans[0.05], 0.05, 0.05)


@pytest.mark.slow
def test_budgets_from_tight_to_loose(more_plans):
    for risk, res in more_plans.items():
        _check_plan(res, risk, 0.05)
    # a larger budget buys a shorter path here, and the budget is used, not wasted
    assert more_plans[0.3].length < more_plans[0.05].length < more_plans[0.01].length
    assert more_plans[0.01].certified > 0.5 * 0.01


@pytest.mark.slow
def test_other_bounds_certify_their_plans():
    for bound in ("boole", "hunter"):
        res = plan_risk_bounded(ENV, START, GOAL, 0.05, bound=bound, seed=3, **FAST)
        assert res.bound == bound and res.certified <= 0.05
        assert res.report.bounds[bound].value == res.certified
    assert res.report.bounds["hunter"].value <= res.report.bounds["hunter_chain"].value + 1e-12


@pytest.mark.slow
def test_the_execution_is_the_scenario_s():
    ex = Execution(ModelSpec("ground_robot", {"Z": 4e-4, "V": 2e-3}), Q=2.0, R=0.5)
    res = plan_risk_bounded(ENV, START, GOAL, 0.05, execution=ex, seed=3, **FAST)
    rep = evaluate_distribution(ex.distribution(res.plan), ENV, bounds=["hunter_chain"])
    assert rep.bounds["hunter_chain"].value == pytest.approx(res.certified, rel=1e-12) and res.certified <= 0.05
    np.testing.assert_allclose(res.distribution.state_cov, ex.distribution(res.plan).state_cov)


@pytest.mark.parametrize("risk", [0.0, 1.0, -0.1, 1.5, float("nan")])
def test_a_budget_outside_0_1_is_an_error(risk):
    with pytest.raises(ValueError, match=r"risk: must lie in \(0, 1\)"):
        plan_risk_bounded(ENV, START, GOAL, risk)


def test_bad_arguments():
    with pytest.raises(ValueError, match="bound: expected one of hunter_chain, hunter, boole, got 'kwerel'"):
        plan_risk_bounded(ENV, START, GOAL, 0.1, bound="kwerel")
    with pytest.raises(ValueError, match="samples: must be a positive integer"):
        plan_risk_bounded(ENV, START, GOAL, 0.1, samples=0)
    with pytest.raises(PlanningError, match=r"start \[0.3, 0.3\] is inside an obstacle"):
        plan_risk_bounded(ENV, [0.3, 0.3], GOAL, 0.1)
    with pytest.raises(PlanningError, match="start and goal coincide"):
        plan_risk_bounded(ENV, START, START, 0.1)


@pytest.mark.slow
def test_an_unmeetable_budget_names_the_safest_certified_risk():
    env = GAP
    with pytest.raises(PlanningError) as info:
        plan_risk_bounded(env, [0.2, 0.5], [0.8, 0.5], 1e-4, samples=150, step=0.04)
    msg = str(info.value)
    assert msg.startswith("no plan with risk <= 0.0001 within 150 samples; the safest found is certified at ")
    safest = float(msg.rsplit(" ", 1)[1])
    assert 1e-4 < safest < 1
    # and that risk is attainable: a budget just above it is met
    res = plan_risk_bounded(env, [0.2, 0.5], [0.8, 0.5], min(0.99, 1.5 * safest), samples=150, step=0.04)
    assert res.certified <= 1.5 * safest


def test_the_same_seed_gives_the_same_plan_in_fresh_processes(plans):
    code = (
        "import hashlib, sys; sys.path.insert(0, {tests!r}); from test_risk_bounded import ENV, START, GOAL, FAST; "
        "from trajrisk.planning import plan_risk_bounded; "
        "r = plan_risk_bounded(ENV, START, GOAL, 0.05, seed=3, **FAST); "
        "print(hashlib.sha256(r.plan.states.tobytes()).hexdigest(), repr(r.certified))"
    ).format(tests=str(__import__("pathlib").Path(__file__).parent))
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate()[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    here = plans[0.05]  # planned in this process, after others
    assert outs[0] == outs[1] == f"{hashlib.sha256(here.plan.states.tobytes()).hexdigest()} {here.certified!r}"


@pytest.mark.slow
def test_monte_carlo_agrees_with_the_certificate():
    from trajrisk.experiments.common import paper_environment

    env, start, goal = paper_environment()
    for risk in (0.01, 0.05, 0.1):
        res = plan_risk_bounded(env, start, goal, risk, seed=0)
        est = monte_carlo(res.distribution, env, samples=100_000, rng=0)
        se = np.sqrt(max(est.value, 1e-5) * (1 - est.value) / 1e5)
        assert res.certified <= risk and est.value <= risk + 4 * se
        assert est.value <= res.certified + 4 * se  # the bound is an upper bound


def test_smoothing_keeps_the_budget_and_shortens():
    loop = causal_loop(Execution())
    ev = PathEvaluator(loop, ENV, 0.05, floor=1e-10, pair_floor=1e-6, tol=1e-10)
    zigzag = np.array([START, [0.2, 0.08], [0.45, 0.1], [0.5, 0.3], [0.66, 0.42], [0.7, 0.7], GOAL])
    assert ENV.segments_free(zigzag[:-1], zigzag[1:]).all()
    start_bound = ev.record(zigzag).bound
    budget = max(2 * start_bound, 0.05)
    w, history = smooth(zigzag, ev, budget, rng=0, rounds=6)
    np.testing.assert_array_equal(history[0], zigzag)
    assert path_length(w) < path_length(zigzag)
    assert all(path_length(b) < path_length(a) for a, b in zip(history, history[1:]))
    assert ENV.segments_free(w[:-1], w[1:]).all()
    assert ev.record(w).bound <= budget
    np.testing.assert_array_equal(w[0], START)
    np.testing.assert_array_equal(w[-1], GOAL)


def test_bisection_of_the_baselines():
    # value(x) decreasing in x, no plan above 0.8: the feasible settings are [0.45, 0.8]
    def evaluate(x):
        if x > 0.8:
            return np.inf, None, 0.0
        return 1.0 - x, type("R", (), {"plan": type("P", (), {"states": np.array([[0.0, 0.0], [1 + x, 0.0]])})()})(), 0.0

    best, tries = _bisect(evaluate, 0.0, 1.0, 0.55, 8, "test")
    assert 0.45 <= best[0] <= 0.8 and best[1] <= 0.55
    assert best[0] == pytest.approx(0.45, abs=0.01)  # the least safe feasible setting, the shortest plan
    assert [t["parameter"] for t in tries[:2]] == [1.0, 0.0]
    with pytest.raises(PlanningError, match="test: no plan within the budget 0.01; the safest plan tried is at 0.2"):
        _bisect(evaluate, 0.0, 1.0, 0.01, 8, "test")


# ------------------------------------------------------------------ the CLI
def test_plan_risk_writes_a_scenario_that_evaluate_certifies(tmp_path, capsys):
    out = tmp_path / "plan.yaml"
    assert main(["plan", "--risk", "0.1", "--seed", "4", "--iterations", "150", "--step", "0.05", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}" in text and "hunter_chain" in text and "<= 0.1 (certified)" in text
    assert "length " in text and "planned in " in text
    assert main(["evaluate", str(out), "--samples", "0", "--json", "--bounds", "hunter_chain"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["bounds"]["hunter_chain"]["value"] <= 0.1
    assert f"{d['bounds']['hunter_chain']['value']:.4g}" in text


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--risk", "1.5"], "argument --risk: expected a level in (0, 1), got '1.5'"),
        (["--risk", "0"], "argument --risk: expected a level in (0, 1), got '0'"),
        (["--risk", "0.1", "--safety", "0.9"], "argument --risk: not allowed with argument --safety"),
        (["--risk", "0.1", "--nominal"], "argument --risk: not allowed with argument --nominal"),
        (["--risk", "0.1", "--bound", "kwerel"], "argument --bound: invalid choice: 'kwerel'"),
        (["--time", "continuous"], "argument --time: only with --risk"),
        (["--risk", "0.1", "--time", "continuous", "--bound", "hunter"], "bound: 'hunter' has no continuous-time version"),
    ],
)
def test_plan_risk_usage_errors_exit_2(tmp_path, capsys, extra, message):
    out = tmp_path / "never.yaml"
    with pytest.raises(SystemExit) as info:  # argparse's own errors
        code = main(["plan", *extra, "--out", str(out)])
        raise SystemExit(code)
    assert info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_continuous_time_plans_are_certified_at_any_time(tmp_path, capsys):
    # the certificate is the step events' chain bound (collision at any time), recomputed
    # here from the written file, and above the continuous-time Monte Carlo
    from trajrisk.estimators import continuous_monte_carlo
    from trajrisk.scenario import load_scenario

    out = tmp_path / "ct.yaml"
    assert main(["plan", "--risk", "0.1", "--seed", "3", "--iterations", "150", "--step", "0.05", "--time", "continuous",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "step_chain" in text and "(certified, collision at any time)" in text
    sc = load_scenario(out)
    assert sc.data["time"] == "continuous"
    assert main(["evaluate", str(out), "--samples", "0", "--json", "--bounds", "step_chain"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["time"] == "continuous" and d["bounds"]["step_chain"]["value"] <= 0.1
    res = plan_risk_bounded(ENV, START, GOAL, 0.1, seed=3, time="continuous", **FAST)
    assert res.bound == "step_chain" and res.time == "continuous" and res.certified <= 0.1
    assert res.report.time == "continuous" and res.report.bounds["step_chain"].value == res.certified
    mc = continuous_monte_carlo(res.distribution, ENV, samples=4000, depth=5, rng=0)
    assert res.certified >= mc.value() - 4 * mc.std_error()
    with pytest.raises(ValueError, match="time: expected 'discrete' or 'continuous'"):
        plan_risk_bounded(ENV, START, GOAL, 0.1, time="always", **FAST)


def test_plan_risk_that_cannot_be_met_exits_2_and_writes_nothing(tmp_path, capsys):
    from trajrisk.planning import scenario_dict
    from trajrisk.scenario import save_scenario

    base = tmp_path / "gap.yaml"
    save_scenario(scenario_dict(GAP, np.array([[0.2, 0.5], [0.8, 0.5]]), step=0.05), base)
    out = tmp_path / "never.yaml"
    code = main(["plan", "--scenario", str(base), "--risk", "1e-9", "--iterations", "25", "--step", "0.08",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "planning failed: no plan with risk <= 1e-09 within 25 samples; the safest found is certified at" in err
    assert not out.exists()


def test_plan_risk_keeps_the_scenario_s_execution(tmp_path, capsys):
    from trajrisk.scenario import load_scenario, save_scenario
    from trajrisk.planning import scenario_dict

    ex = Execution(ModelSpec("ground_robot", {"Z": 5e-4, "V": 2e-3}), Q=2.0, R=1.0)
    base = tmp_path / "base.yaml"
    save_scenario(scenario_dict(ENV, np.array([START, [0.5, 0.9], GOAL]), step=0.05, execution=ex), base)
    out = tmp_path / "plan.yaml"
    assert main(["plan", "--scenario", str(base), "--risk", "0.05", "--iterations", "150", "--step", "0.05",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    sc = load_scenario(out)
    assert sc.execution.model.parameters["Z"] == 5e-4 and sc.execution.Q == 2.0
    rep = evaluate_distribution(sc.distribution(), sc.environment, bounds=["hunter_chain"])
    assert rep.bounds["hunter_chain"].value <= 0.05
