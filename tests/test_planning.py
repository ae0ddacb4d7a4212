"""Tests of trajrisk.planning.rrt_star and trajrisk.planning.scenario_dict."""

import numpy as np
import pytest
import yaml

from trajrisk.geometry import Environment, Polytope
from trajrisk.planning import (
    ClearanceChecker,
    PlanningError,
    plan_safe,
    random_environment,
    rrt_star,
    scenario_dict,
    shortcut,
)
from trajrisk.plans import Plan

from test_safety import demo_environment

START, GOAL = [0.05, 0.05], [0.95, 0.95]
UNIT = Polytope.box([0, 0], [1, 1])


def _dense_clearance(env, path, n=200):
    """Independent clearance of a polyline: dense points vs dense obstacle boundaries."""
    s = np.linspace(0, 1, n)[:, None]
    pts = np.concatenate([a + s * (b - a) for a, b in zip(path[:-1], path[1:])])
    best = np.inf
    for ob in env.obstacles:
        v = ob.vertices
        bnd = np.concatenate([a + s * (b - a) for a, b in zip(v, np.roll(v, -1, axis=0))])
        assert not ob.contains(pts).any()
        best = min(best, np.sqrt(((pts[:, None] - bnd[None]) ** 2).sum(-1)).min())
    return best


@pytest.mark.parametrize("clearance", [0.0, 0.04])
def test_rrt_star_demo_path_is_free(clearance):
    env = demo_environment()
    path = rrt_star(env, START, GOAL, clearance=clearance, seed=0, iterations=1500)
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 3
    np.testing.assert_array_equal(path[0], START)
    np.testing.assert_array_equal(path[-1], GOAL)
    assert not env.in_collision(path).any()
    assert env.segments_free(path[:-1], path[1:]).all()
    assert _dense_clearance(env, path) >= clearance - 1e-9
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert np.sqrt(2) * 0.9 <= length < 1.6


def test_straight_line_when_free():
    env = Environment(UNIT, [Polytope.box([0.6, 0.0], [0.8, 0.2])])
    path = rrt_star(env, [0.1, 0.5], [0.9, 0.5])
    np.testing.assert_array_equal(path, [[0.1, 0.5], [0.9, 0.5]])


def test_segment_check_is_exact_not_sampled():
    # a thin obstacle between two valid points: sampled checks at a coarse resolution would miss it
    env = Environment(UNIT, [Polytope.box([0.499, 0.0], [0.501, 0.9])])
    chk = ClearanceChecker(env)
    assert chk.point_valid([0.2, 0.5]) and chk.point_valid([0.8, 0.5])
    assert not chk.segment_valid([0.2, 0.5], [0.8, 0.5])
    assert chk.segment_valid([0.2, 0.95], [0.8, 0.95])
    chk2 = ClearanceChecker(env, 0.06)
    assert not chk2.segment_valid([0.2, 0.95], [0.8, 0.95])  # 0.05 above the wall
    path = rrt_star(env, [0.2, 0.5], [0.8, 0.5], seed=1, iterations=1500)
    assert env.segments_free(path[:-1], path[1:]).all()
    assert path[:, 1].max() >= 0.9


def test_shortcut_keeps_validity_and_shortens():
    env = Environment(UNIT, [Polytope.box([0.4, 0.0], [0.6, 0.6])])
    chk = ClearanceChecker(env, 0.01)
    zigzag = np.array([[0.1, 0.1], [0.2, 0.8], [0.3, 0.7], [0.5, 0.9], [0.7, 0.7], [0.9, 0.1]])
    assert chk.polyline_valid(zigzag)
    out = shortcut(zigzag, chk)
    assert chk.polyline_valid(out)
    L = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).sum()  # noqa: E731
    assert L(out) < L(zigzag)
    np.testing.assert_array_equal(out[[0, -1]], zigzag[[0, -1]])


def test_same_seed_same_plan_in_fresh_processes():
    env, start, goal = random_environment(3)
    a = rrt_star(env, start, goal, clearance=0.03, seed=11, iterations=800, fresh_process=True)
    b = rrt_star(env, start, goal, clearance=0.03, seed=11, iterations=800, fresh_process=True)
    np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_same_seed_same_safe_plan_in_fresh_processes():
    env = demo_environment()
    a = plan_safe(env, START, GOAL, 0.75, seed=5, fresh_process=True)
    b = plan_safe(env, START, GOAL, 0.75, seed=5, fresh_process=True)
    np.testing.assert_array_equal(a.plan.states, b.plan.states)


# ---------------------------------------------------------------- failures
def test_start_or_goal_in_obstacle():
    env = demo_environment()
    with pytest.raises(PlanningError, match="start .* inside an obstacle"):
        rrt_star(env, [0.3, 0.3], GOAL)
    with pytest.raises(PlanningError, match="goal .* inside an obstacle"):
        rrt_star(env, START, [0.55, 0.5])
    with pytest.raises(PlanningError, match="outside the workspace"):
        rrt_star(env, [-0.1, 0.5], GOAL)
    with pytest.raises(PlanningError, match="clearance"):
        rrt_star(env, [0.5, 0.02], GOAL, clearance=0.05)


def test_no_path():
    wall = Environment(UNIT, [Polytope.box([0.45, -0.1], [0.55, 1.1])])
    with pytest.raises(PlanningError, match="no path found within the iteration budget"):
        rrt_star(wall, [0.2, 0.5], [0.8, 0.5], iterations=500)


def test_budget_exhausted():
    env = demo_environment()
    with pytest.raises(PlanningError, match="iteration budget of 2"):
        rrt_star(env, START, GOAL, iterations=2)
    with pytest.raises(PlanningError, match="time limit"):
        rrt_star(env, START, GOAL, iterations=10**9, time_limit=0.0)


def test_bad_iterations():
    with pytest.raises(ValueError):
        rrt_star(demo_environment(), START, GOAL, iterations=0)


# ---------------------------------------------------------- scenario dict
def test_scenario_dict_round_trip(demo_safe_plans):
    env = demo_environment()
    res = demo_safe_plans[1]  # the 50% plan
    d = scenario_dict(env, res, monte_carlo={"samples": 1000, "seed": 0})
    text = yaml.safe_dump(d)
    back = yaml.safe_load(text)
    assert back["workspace"] == {"low": [0.0, 0.0], "high": [1.0, 1.0]}
    assert len(back["obstacles"]) == len(env.obstacles)
    for ob, o in zip(env.obstacles, back["obstacles"]):
        np.testing.assert_array_equal(Polytope.from_vertices(o["vertices"]).vertices, ob.vertices)
    assert back["model"] == "ground_robot"
    assert back["noise"] == {"Z": 1e-3, "V": 1e-3} and back["controller"] == {"Q": 1.0, "R": 1.0}
    plan = Plan.from_waypoints(back["plan"]["waypoints"], step=back["plan"]["step"])
    np.testing.assert_array_equal(plan.states, res.plan.states)
    d2 = scenario_dict(env, res.plan)
    np.testing.assert_array_equal(d2["plan"]["states"], res.plan.states)
    from trajrisk.closed_loop import Execution
    from trajrisk.models import ModelSpec

    ex = Execution(ModelSpec("ground_robot", {"Z": np.eye(2) * 2e-3}), Q=2.0, R=0.5)
    d3 = scenario_dict(env, [[0.0, 0.0], [1.0, 1.0]], step=0.1, execution=ex)
    assert d3["controller"] == {"Q": 2.0, "R": 0.5} and d3["noise"]["V"] == 1e-3
    assert d3["plan"] == {"waypoints": [[0.0, 0.0], [1.0, 1.0]], "step": 0.1}
    assert d3["noise"]["Z"] == [[2e-3, 0.0], [0.0, 2e-3]]
    with pytest.raises(ValueError, match="step"):
        scenario_dict(env, [[0.0, 0.0], [1.0, 1.0]])


def test_scenario_dict_loads_with_scenario_reader(tmp_path, demo_safe_plans):
    from trajrisk import scenario
    env = demo_environment()
    res = demo_safe_plans[1]
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(scenario_dict(env, res)))
    sc = scenario.load_scenario(path)
    dist = sc.distribution()
    np.testing.assert_allclose(dist.mean, res.distribution.mean)
    np.testing.assert_allclose(dist.marginal_cov, res.distribution.marginal_cov)
