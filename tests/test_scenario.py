from pathlib import Path

import numpy as np
import pytest
import yaml

from trajrisk.scenario import ScenarioError, bundled_path, load_scenario, parse_scenario, save_scenario

BAD = sorted((Path(__file__).parent / "data" / "bad").glob("*.yaml"))


def _expected(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: ")
    return first[len("# expect: ") :]


def test_there_are_at_least_thirty_bad_files():
    assert len(BAD) >= 30


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_scenarios_name_the_key(path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert _expected(path) in msg


def test_demo_loads_with_defaults():
    s = load_scenario(bundled_path("demo"))
    assert len(s.environment.obstacles) == 7
    d = s.distribution()
    assert d.mean.shape == (s.plan.T + 1, 2)
    np.testing.assert_allclose(s.system.W[0], np.linalg.norm(s.plan.states[1] - s.plan.states[0]) * 1e-3 * np.eye(2))
    assert s.monte_carlo.samples == 100_000 and s.monte_carlo.seed == 0


def test_all_obstacle_forms_and_general_system(tmp_path):
    data = {
        "workspace": {"low": [0, 0], "high": [1, 1]},
        "obstacles": [
            {"vertices": [[0.3, 0.3], [0.5, 0.3], [0.5, 0.5], [0.3, 0.5]]},
            {"box": {"low": [0.6, 0.1], "high": [0.8, 0.3]}},
            {"halfspaces": {"A": [[1, 0], [-1, 0], [0, 1], [0, -1]], "b": [0.1, -0.2, 0.6, -0.7]}},
        ],
        "plan": {"states": [[0.05, 0.05, 0, 0], [0.06, 0.05, 0.1, 0], [0.07, 0.05, 0.1, 0]]},
        "system": {
            "A": [[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1]],
            "B": [[0, 0], [0, 0], [0.1, 0], [0, 0.1]],
            "C": [[1, 0, 0, 0], [0, 1, 0, 0]],
            "W": 1e-4,
            "V": 1e-3,
            "position": [[1, 0, 0, 0], [0, 1, 0, 0]],
        },
        "controller": {"Q": 1.0, "R": [[1, 0], [0, 2]]},
    }
    s = parse_scenario(data)
    assert s.system.n == 4 and s.system.d == 2
    assert s.distribution().marginal_cov.shape == (3, 2, 2)
    np.testing.assert_allclose(s.environment.obstacles[2].vertices.min(0), [0.1, 0.6])
    with pytest.raises(OSError, match="no such directory"):  # directories are not created behind the user's back
        save_scenario(data, tmp_path / "sub" / "s.yaml")
    out = save_scenario(data, tmp_path / "s.yaml")
    again = load_scenario(out)
    np.testing.assert_array_equal(again.plan.states, s.plan.states)


def test_save_scenario_writes_nothing_when_invalid(tmp_path):
    target = tmp_path / "s.yaml"
    with pytest.raises(ScenarioError):
        save_scenario({"plan": {"waypoints": [[0.1, 0.1]]}}, target)
    assert not target.exists() and list(tmp_path.iterdir()) == []


def test_three_dimensional_scenario(tmp_path):
    p = tmp_path / "s3.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "workspace": {"low": [0, 0, 0], "high": [1, 1, 1]},
                "obstacles": [{"box": {"low": [0.4, 0.4, 0.4], "high": [0.6, 0.6, 0.6]}}],
                "plan": {"waypoints": [[0.1, 0.1, 0.1], [0.9, 0.2, 0.9]], "steps": 10},
            }
        )
    )
    s = load_scenario(p)
    assert s.distribution().mean.shape == (11, 3)


def test_missing_file():
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario("/nonexistent/x.yaml")


# ------------------------------------------------------------ user-facing details
def test_numbers_written_as_yaml_strings_are_numbers():
    # YAML 1.1 reads 1e-3 (no dot) as a string: every float literal counts in a numeric field
    s = parse_scenario(yaml.safe_load("""
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 2e-2}
noise: {Z: 1e-3, V: [[1e-3, 0], [0, 2e-3]]}
controller: {Q: 1e0, R: 2E0}
monte_carlo: {samples: 1e5, seed: 3}
"""))
    assert s.monte_carlo.samples == 100_000 and isinstance(s.monte_carlo.samples, int)
    assert s.plan.T == 57 and s.R == 2.0
    np.testing.assert_allclose(s.system.V[0], [[1e-3, 0], [0, 2e-3]])


def test_the_step_limit_can_be_raised():
    # the default limit (100000) is in tests/data/bad/plan_steps_huge.yaml; here a small one
    data = {"plan": {"waypoints": [[0.1, 0.1], [0.9, 0.9]], "steps": 150, "max_steps": 100}}
    with pytest.raises(ScenarioError, match="limit of 100 "):
        parse_scenario(data)
    data["plan"]["max_steps"] = 200
    assert parse_scenario(data).plan.T == 150
    data["plan"] = {"waypoints": [[0.1, 0.1], [0.9, 0.9]], "step": 0.001, "max_steps": 1000}
    with pytest.raises(ScenarioError, match="gives 1132 steps, more than the limit of 1000"):
        parse_scenario(data)


def test_warnings_for_obstacles_outside_and_a_plan_through_an_obstacle():
    s = parse_scenario(yaml.safe_load("""
obstacles:
  - box: {low: [0.4, 0.45], high: [0.6, 0.55]}
  - box: {low: [1.5, 1.5], high: [1.7, 1.7]}
plan: {waypoints: [[0.1, 0.5], [0.9, 0.5]], step: 0.1}
"""))
    text = " | ".join(s.warnings)
    assert "obstacles[1]: lies outside the workspace" in text
    assert "plan: passes through obstacles[0] (at steps 3-5)" in text
    assert parse_scenario({"plan": {"waypoints": [[0.1, 0.1], [0.9, 0.9]], "step": 0.1}}).warnings == ()


def test_a_plan_segment_clipping_an_obstacle_is_named():
    # no planned position inside, but the segment between two of them crosses the box's corner
    s = parse_scenario(yaml.safe_load("""
obstacles:
  - box: {low: [0.48, 0.48], high: [0.6, 0.6]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], steps: 2}
"""))
    assert any("plan: passes through obstacles[0]" in w for w in s.warnings)


def test_examples_ship_with_the_package():
    from trajrisk.scenario import bundled_scenarios

    names = bundled_scenarios()
    assert {"demo", "rare", "corridor", "double_integrator", "aerial"} <= set(names)
    for name in names:
        assert load_scenario(bundled_path(name)).plan.T >= 1
