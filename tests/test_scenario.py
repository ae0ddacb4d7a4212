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
