"""The command line: exit codes, one-line errors, JSON contract, demo figure."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from trajrisk.cli import Progress, main

BAD = sorted((Path(__file__).parent / "data" / "bad").glob("*.yaml"))
BOUND_NAMES = ["boole", "kwerel", "kounias", "hunter", "hunter_chain", "frechet", "bonferroni", "dawson_sankoff"]


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_scenarios_exit_2_with_one_line(path, capsys):
    code = main(["evaluate", str(path), "--samples", "0"])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajrisk: error: ")
    expected = path.read_text().splitlines()[0][len("# expect: ") :]
    assert expected in lines[0]
    assert "Traceback" not in err


def test_evaluate_json_contract(capsys):
    from trajrisk.scenario import bundled_path

    assert main(["evaluate", str(bundled_path("demo")), "--json", "--samples", "2000", "--seed", "1"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"steps", "time", "seconds", "event_probabilities", "bounds", "estimates"}
    assert d["time"] == "discrete"
    assert set(BOUND_NAMES) <= set(d["bounds"])
    for name, b in d["bounds"].items():
        assert set(b) == {"kind", "value", "seconds", "certified"}
        assert b["kind"] in ("upper", "lower") and 0 <= b["value"] <= 1 and b["seconds"] >= 0
    assert len(d["event_probabilities"]["p"]) == d["steps"]
    # Boole's inputs are closed forms; the pair bounds' include quadrature estimates
    assert d["bounds"]["boole"]["certified"] and not d["bounds"]["hunter"]["certified"]
    assert d["event_probabilities"]["certified"] is False
    mc = d["estimates"]["monte_carlo"]
    assert mc["samples"] == 2000 and mc["ci95"][0] <= mc["value"] <= mc["ci95"][1]


def test_evaluate_selected_bounds(capsys):
    from trajrisk.scenario import bundled_path

    assert main(["evaluate", str(bundled_path("demo")), "--json", "--bounds", "hunter_chain,boole", "--samples", "0"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert list(d["bounds"]) == ["hunter_chain", "boole"]
    assert d["estimates"] == {}


def test_unknown_bound_is_a_usage_error(capsys):
    from trajrisk.scenario import bundled_path

    assert main(["evaluate", str(bundled_path("demo")), "--bounds", "nope", "--samples", "0"]) == 2
    assert "bounds: unknown bound 'nope'" in capsys.readouterr().err


def test_demo_prints_table_and_writes_figure(tmp_path, capsys):
    out = tmp_path / "demo.png"
    assert main(["demo", "--out", str(out), "--samples", "1000"]) == 0
    text = capsys.readouterr().out
    for name in BOUND_NAMES:
        assert name in text
    assert "monte_carlo" in text and f"figure: {out}" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_help_as_a_process():
    r = subprocess.run([sys.executable, "-m", "trajrisk.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "evaluate" in r.stdout and "demo" in r.stdout


def test_progress_bar_draws_only_on_terminals():
    class Tty:
        def __init__(self):
            self.text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    tty = Tty()
    bar = Progress("work", stream=tty, delay=0.0)
    bar(5, 10)
    bar(10, 10)
    bar.close()
    assert "10/10" in tty.text and tty.text.endswith("\n")

    class Pipe(Tty):
        def isatty(self):
            return False

    pipe = Pipe()
    bar = Progress("work", stream=pipe, delay=0.0)
    bar(10, 10)
    bar.close()
    assert pipe.text == ""


def test_plan_writes_a_scenario_that_evaluate_reads(tmp_path, capsys):
    out = tmp_path / "plan.yaml"
    assert main(["plan", "--seed", "4", "--safety", "0.9", "--iterations", "300", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert main(["evaluate", str(out), "--samples", "500", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["bounds"]["hunter"]["value"] <= d["bounds"]["boole"]["value"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--start", "0.3,0.3"], "start [0.3, 0.3] is inside an obstacle"),
        (["--goal", "0.55,0.5"], "goal [0.55, 0.5] is inside an obstacle"),
        (["--start", "1.5,0.5"], "outside the workspace"),
    ],
)
def test_plan_failures_exit_2_and_write_nothing(tmp_path, capsys, extra, message):
    from trajrisk.scenario import bundled_path

    out = tmp_path / "never.yaml"
    code = main(["plan", "--scenario", str(bundled_path("demo")), *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_import_is_light():
    code = (
        "import sys, trajrisk; s = trajrisk.load_scenario; r = trajrisk.evaluate; "
        "import trajrisk.report; "
        "bad = [m for m in ('matplotlib', 'ompl') if m in sys.modules]; print(bad)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"
