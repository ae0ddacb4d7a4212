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
    assert set(d) == {"steps", "time", "seconds", "event_probabilities", "bounds", "best_upper", "best_lower", "estimates",
                      "warnings"}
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


# ------------------------------------------------------------ user-facing details
def _demo():
    from trajrisk.scenario import bundled_path

    return str(bundled_path("demo"))


def test_samples_as_a_float_literal(capsys):
    assert main(["evaluate", _demo(), "--samples", "2e3", "--seed", "1", "--json", "--bounds", "boole"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["estimates"]["monte_carlo"]["samples"] == 2000
    assert d["estimates"]["monte_carlo"]["std_error"] > 0


def test_evaluate_reads_standard_input(monkeypatch, capsys):
    import io

    from trajrisk.scenario import bundled_path

    monkeypatch.setattr(sys, "stdin", io.StringIO(bundled_path("rare").read_text()))
    assert main(["evaluate", "-", "--samples", "0", "--bounds", "boole", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 46


def test_help_lists_the_bounds_and_says_tol_is_absolute(capsys):
    from trajrisk.bounds import BOUNDS

    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    out = capsys.readouterr().out
    for name in BOUNDS:
        assert name in out
    assert "absolute" in out


def test_evaluate_writes_a_figure_and_a_csv(tmp_path, capsys):
    fig, table = tmp_path / "plan.png", tmp_path / "bounds.csv"
    assert main(["evaluate", _demo(), "--samples", "500", "--out", str(fig), "--csv", str(table)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = table.read_text().splitlines()
    assert rows[0] == "name,kind,value,seconds,certified,ci_low,ci_high,samples"
    assert any(r.startswith("hunter,upper,") for r in rows) and any(r.startswith("monte_carlo,estimate,") for r in rows)


def test_outputs_honour_the_umask(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        assert main(["plan", "--seed", "0", "--nominal", "--iterations", "200", "--out", str(tmp_path / "p.yaml")]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "p.yaml").stat().st_mode & 0o777 == 0o644


def test_ctrl_c_exits_130(monkeypatch, capsys):
    import trajrisk.report

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(trajrisk.report, "evaluate", interrupted)
    assert main(["evaluate", _demo()]) == 130
    assert capsys.readouterr().err.strip() == "trajrisk: interrupted"


def test_output_paths_are_checked_not_created(tmp_path, capsys):
    missing = tmp_path / "no" / "such" / "x.png"
    assert main(["demo", "--samples", "0", "--out", str(missing)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "no such directory" in err and ".tmp" not in err
    assert not (tmp_path / "no").exists()
    assert main(["demo", "--samples", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "is a directory" in err and ".tmp" not in err


def test_plan_keeps_the_scenarios_model_and_keys(tmp_path, capsys):
    from trajrisk.scenario import bundled_path, load_scenario

    out = tmp_path / "c.yaml"
    assert main(["plan", "--scenario", str(bundled_path("corridor")), "--nominal", "--iterations", "300", "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert sc.data["noise"] == {"Z": 1.0e-3, "V": 2.0e-3} and sc.data["controller"] == {"Q": 1.0, "R": 2.0}
    assert sc.execution.model.parameters["V"] == 2.0e-3 and sc.R == 2.0


def test_plan_messages_name_the_real_cause(tmp_path, capsys):
    from trajrisk.scenario import bundled_path

    out = str(tmp_path / "x.yaml")
    assert main(["plan", "--scenario", str(bundled_path("double_integrator")), "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--scenario" in err and "state is the position" in err and "array(" not in err
    assert main(["plan", "--step", "5", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--step" in err and "clearance" not in err


def test_table_says_one_step(capsys):
    import yaml

    from trajrisk.report import evaluate
    from trajrisk.scenario import parse_scenario

    sc = parse_scenario(yaml.safe_load("plan: {waypoints: [[0.1, 0.1], [0.2, 0.2]], steps: 1}"))
    assert "2 positions (1 step)" in evaluate(sc, samples=0).table()


def test_list_bundled_scenarios(capsys):
    assert main(["demo", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("demo", "rare", "corridor", "double_integrator", "aerial"):
        assert name in out


def test_progress_bar_uses_a_maintained_library():
    from trajrisk.cli import Progress

    import tqdm  # noqa: F401  (a dependency for the progress bars)

    bar = Progress("x")
    bar(1, 10)
    bar.close()


def test_demo_legend_covers_no_obstacle():
    import matplotlib

    matplotlib.use("Agg")
    from trajrisk.plotting import plan_figure
    from trajrisk.scenario import bundled_scenario

    sc = bundled_scenario("demo")
    d = sc.distribution()
    fig = plan_figure(sc.environment, d.mean, d.marginal_cov, "demo", legend="planned positions")
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    # the legend lies outside the axes (below them), so it covers neither the plan nor an obstacle
    assert legend.y1 <= ax.get_window_extent().y0 + 1


def test_plan_panels_legend_names_ellipses_only_when_drawn():
    import matplotlib

    matplotlib.use("Agg")
    from trajrisk.plotting import plan_panels
    from trajrisk.scenario import bundled_scenario

    sc = bundled_scenario("demo")
    d = sc.distribution()
    for covs, label in ((None, "planned positions"), (d.marginal_cov, "planned positions and confidence ellipses")):
        fig = plan_panels(sc.environment, [{"mean": d.mean, "covs": covs, "radius": 2.0, "title": "p"}], "s", ncols=1)
        assert [t.get_text() for t in fig.legends[0].get_texts()] == [label, "obstacles"]
