"""The paper's experiments, in their --quick versions, through the CLI."""

import csv
import signal
import subprocess
import sys
import time

import pytest

from trajrisk.cli import main
from trajrisk.experiments import EXPERIMENTS, experiment


def _csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("experiments")


def test_safety_levels_quick(out, capsys):
    assert main(["reproduce", "safety-levels", "--quick", "--out", str(out)]) == 0
    for name in ("safety-levels-plans.png", "safety-levels-bounds.png", "safety-levels.csv", "safety-levels.json"):
        assert (out / name).stat().st_size > 0
    rows = _csv(out / "safety-levels.csv")
    mc = {float(r["alpha"]): float(r["value"]) for r in rows if r["bound"] == "monte_carlo"}
    assert sorted(mc) == [0.25, 0.5, 0.75, 0.99]
    for r in rows:
        if r["kind"] == "upper":
            se = (mc[float(r["alpha"])] * (1 - mc[float(r["alpha"])]) / 4000) ** 0.5
            assert float(r["value"]) >= mc[float(r["alpha"])] - 4 * se - 1e-12
        elif r["kind"] == "lower":
            se = (mc[float(r["alpha"])] * (1 - mc[float(r["alpha"])]) / 4000) ** 0.5
            assert float(r["value"]) <= mc[float(r["alpha"])] + 4 * se + 1e-12


def test_discretization_quick(out):
    assert main(["reproduce", "discretization", "--quick", "--out", str(out)]) == 0
    rows = _csv(out / "discretization.csv")
    boole = {(float(r["alpha"]), int(r["steps"])): float(r["value"]) for r in rows if r["bound"] == "boole"}
    # Boole grows as the step shrinks (more events, each about as likely)
    for alpha in (0.25, 0.5, 0.75):
        assert boole[(alpha, 26)] >= boole[(alpha, 13)]
    for name in ("boole", "hunter-chain", "dawson-sankoff"):
        assert (out / f"discretization-{name}.png").stat().st_size > 0


def test_random_environments_quick_and_resume(tmp_path):
    full = tmp_path / "full"
    assert main(["reproduce", "random-environments", "--quick", "--out", str(full)]) == 0
    table = _csv(full / "random-environments.csv")
    assert list(table[0]) == ["bound", "kind", "mae_pp", "seconds"]
    names = [r["bound"] for r in table]
    assert names[-1] == "monte_carlo" and len(names) == 9
    # kill a run part-way (SIGKILL once the first environment is checkpointed), then resume
    part = tmp_path / "part"
    cmd = [sys.executable, "-m", "trajrisk.cli", "reproduce", "random-environments", "--quick", "--out", str(part)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        ck = list(part.glob(".random-environments-*.checkpoint.jsonl")) if part.exists() else []
        if ck and ck[0].read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (part / "random-environments.csv").exists()
    done = ck[0].read_text().count("\n")
    assert 1 <= done < 3
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "resuming" in r.stderr
    resumed = _csv(part / "random-environments.csv")
    assert [(x["bound"], x["kind"], x["mae_pp"]) for x in resumed] == [(x["bound"], x["kind"], x["mae_pp"]) for x in table]


def test_unknown_experiment(capsys):
    assert main(["reproduce", "nope", "--quick"]) == 2
    assert "unknown name 'nope'" in capsys.readouterr().err
    assert set(EXPERIMENTS) == {"safety-levels", "random-environments", "discretization"}
    with pytest.raises(ValueError):
        experiment("x")
