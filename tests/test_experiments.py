"""The paper's experiments, in their --quick versions (one end to end through
the CLI, the others from the session's plans)."""

import csv
import json

import numpy as np
import pytest

from trajrisk.cli import CheckpointStore, main
from trajrisk.experiments import EXPERIMENTS, discretization, experiment, risk_bounded, safety_levels


def _csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    return tmp_path_factory.mktemp("experiments")


def test_safety_levels_quick(out, demo_safe_plans):
    data = safety_levels.run(safety_levels.Config.quick(0), plans=demo_safe_plans)
    # the reference of rare levels is importance sampling (4000 Monte Carlo
    # samples see a handful of collisions at 99%): every bound on its side
    for rec in data["levels"]:
        ref = rec[rec["reference"]]
        assert (rec["reference"] == "importance_sampling") == (min(b["value"] for b in rec["bounds"].values() if b["kind"] == "upper") < 1e-2)
        for b in rec["bounds"].values():
            if b["kind"] == "upper":
                assert b["value"] >= ref["value"] - 4 * ref["std_error"], (rec["alpha"], b, ref)
            else:
                assert b["value"] <= ref["value"] + 4 * ref["std_error"], (rec["alpha"], b, ref)
    assert data["levels"][-1]["reference"] == "importance_sampling"  # the 99% plan
    for path in safety_levels.render(data, out):
        assert path.stat().st_size > 0
    for name in ("safety-levels-plans.png", "safety-levels-bounds.png", "safety-levels.csv"):
        assert (out / name).stat().st_size > 0
    rows = _csv(out / "safety-levels.csv")
    assert any(r["bound"] == "importance_sampling" for r in rows)
    mc = {float(r["alpha"]): float(r["value"]) for r in rows if r["bound"] == "monte_carlo"}
    assert sorted(mc) == [0.25, 0.5, 0.75, 0.99]
    for r in rows:
        if r["kind"] == "upper":
            se = (mc[float(r["alpha"])] * (1 - mc[float(r["alpha"])]) / 4000) ** 0.5
            assert float(r["value"]) >= mc[float(r["alpha"])] - 4 * se - 1e-12
        elif r["kind"] == "lower":
            se = (mc[float(r["alpha"])] * (1 - mc[float(r["alpha"])]) / 4000) ** 0.5
            assert float(r["value"]) <= mc[float(r["alpha"])] + 4 * se + 1e-12


def test_discretization_quick(out, demo_safe_plans):
    from dataclasses import replace

    # the refined check (controller fixed) is the slow test below; here its rendering, on given values
    data = discretization.run(replace(discretization.Config.quick(0), refined_levels=()), plans=demo_safe_plans)
    data["levels"][3]["refined"] = {
        "grid": {"1": {"boole": 0.01, "hunter_chain": 0.008}, "2": {"boole": 0.02, "hunter_chain": 0.01}},
        "continuous": {"step_boole": 0.03, "step_chain": 0.02, "grid_frechet": 0.001},
        "continuous_monte_carlo": {"value": 0.015, "std_error": 0.001, "samples": 1000, "depths": [0.015]},
    }
    discretization.render(data, out)
    assert (out / "discretization-refined-99.png").stat().st_size > 0
    assert len(_csv(out / "discretization-refined.csv")) == 4 + 3 + 1
    rows = _csv(out / "discretization.csv")
    boole = {(float(r["alpha"]), int(r["steps"])): float(r["value"]) for r in rows if r["bound"] == "boole"}
    # Boole grows as the step shrinks (more events, each about as likely)
    for alpha in (0.25, 0.5, 0.75):
        assert boole[(alpha, 26)] >= boole[(alpha, 13)]
    for name in ("boole", "hunter-chain", "dawson-sankoff"):
        assert (out / f"discretization-{name}.png").stat().st_size > 0


@pytest.mark.slow
def test_discretization_refined_check(demo_safe_plans, tmp_path):
    data = discretization.run(discretization.Config.quick(0), plans=demo_safe_plans)
    ref = data["levels"][3]["refined"]
    mc = ref["continuous_monte_carlo"]
    # the grid's chain bound grows with the grid; the continuous-time chain bound is above the continuous-time risk
    assert ref["grid"]["2"]["hunter_chain"] >= ref["grid"]["1"]["hunter_chain"] - 1e-12
    assert ref["continuous"]["step_chain"] >= mc["value"] - 4 * mc["std_error"]
    discretization.render(data, tmp_path)
    assert (tmp_path / "discretization-refined-99.png").stat().st_size > 0


def test_random_environments_quick_and_resume(tmp_path, monkeypatch):
    full = tmp_path / "full"
    assert main(["reproduce", "random-environments", "--quick", "--out", str(full)]) == 0
    for name in ("random-environments.csv", "random-environments.md", "random-environments.json"):
        assert (full / name).stat().st_size > 0
    table = _csv(full / "random-environments.csv")
    assert list(table[0]) == ["bound", "kind", "mae_pp", "seconds"]
    names = [r["bound"] for r in table]
    from trajrisk.experiments.random_environments import TABLE_BOUNDS

    assert names[-1] == "monte_carlo" and names[-3:-1] == ["best_upper", "best_lower"]
    assert names[:-3] == list(TABLE_BOUNDS)
    data = json.loads((full / "random-environments.json").read_text())
    best = {r["bound"]: r for r in data["table"]}
    assert sum(best["best_upper"]["attained_by"].values()) == best["best_upper"]["environments"]
    # A run killed after its first environment was checkpointed (interrupted
    # right after the write: deterministic, no race with a real kill)...
    part = tmp_path / "part"
    original = CheckpointStore.append

    def append_then_die(self, record):
        original(self, record)
        raise KeyboardInterrupt

    monkeypatch.setattr(CheckpointStore, "append", append_then_die)
    assert main(["reproduce", "random-environments", "--quick", "--out", str(part)]) == 130
    monkeypatch.setattr(CheckpointStore, "append", original)
    assert not (part / "random-environments.csv").exists()
    (ck,) = part.glob(".random-environments-*.checkpoint.jsonl")
    assert ck.read_text().count("\n") == 1
    # ... and killed in the middle of writing its second record
    with open(ck, "a") as f:
        f.write('{"index": 1, "env_seed": 1, "bou')
    # resumes from the one complete record, and gives the uninterrupted table
    assert main(["reproduce", "random-environments", "--quick", "--out", str(part)]) == 0
    resumed = _csv(part / "random-environments.csv")
    key = lambda rows: [(x["bound"], x["kind"], x["mae_pp"]) for x in rows]  # noqa: E731
    assert key(resumed) == key(table)
    rec_full = json.loads((full / "random-environments.json").read_text())["records"]
    rec_part = json.loads((part / "random-environments.json").read_text())["records"]
    values = lambda recs: [{n: b["value"] for n, b in r["bounds"].items()} for r in recs]  # noqa: E731
    assert values(rec_part) == values(rec_full)


def test_noise_scale(capsys):
    from trajrisk.experiments import random_environments as RE

    cfg = RE.configure(True, 0, 10.0)
    assert cfg.noise_scale == 10.0
    assert dict(RE._execution(cfg).model.parameters) == {"Z": 1e-2, "V": 1e-2}
    with pytest.raises(ValueError, match="noise_scale"):
        RE.configure(True, 0, -1.0)
    assert main(["reproduce", "discretization", "--quick", "--noise-scale", "2"]) == 2
    assert "--noise-scale: only for random-environments" in capsys.readouterr().err


def test_risk_bounded_quick_interrupted_and_resumed(tmp_path, monkeypatch):
    out = tmp_path / "rb"
    original = CheckpointStore.append

    def append_then_die(self, record):
        original(self, record)
        raise KeyboardInterrupt

    monkeypatch.setattr(CheckpointStore, "append", append_then_die)
    assert main(["reproduce", "risk-bounded", "--quick", "--out", str(out)]) == 130
    monkeypatch.setattr(CheckpointStore, "append", original)
    (ck,) = out.glob(".risk-bounded-*.checkpoint.jsonl")
    first = json.loads(ck.read_text().splitlines()[0])
    assert main(["reproduce", "risk-bounded", "--quick", "--out", str(out)]) == 0
    for name in ("risk-bounded.csv", "risk-bounded.md", "risk-bounded-records.csv", "risk-bounded.json"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "risk-bounded.json").read_text())
    assert [r["index"] for r in data["records"]] == [0, 1] and data["records"][0] == first
    rows = _csv(out / "risk-bounded.csv")
    assert [r["method"] for r in rows] == list(risk_bounded.METHODS)
    for r in rows:
        assert int(r["environments"]) == 2
        if r["method"] != "mcmp":  # the certified methods: every plan they return is within its budget
            assert r["certified_ok"] == r["success"]
    ours = rows[0]
    assert int(ours["success"]) == 2 and int(ours["mc_ok"]) == 2
    assert "risk-bounded" in (out / "risk-bounded.md").read_text()


def test_unknown_experiment(capsys):
    assert main(["reproduce", "nope", "--quick"]) == 2
    assert "unknown name 'nope'" in capsys.readouterr().err
    assert set(EXPERIMENTS) == {"safety-levels", "random-environments", "discretization", "risk-bounded"}
    with pytest.raises(ValueError):
        experiment("x")


def test_random_environments_progress_with_two_arguments():
    # a plain (done, total) callback, as the package's other progress callbacks take
    from dataclasses import replace

    from trajrisk.experiments import random_environments as R

    seen = []
    R.run(replace(R.Config.quick(), environments=1), progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (1, 1)


def test_checkpoints_are_keyed_by_configuration_and_version(tmp_path, monkeypatch):
    import trajrisk

    a = CheckpointStore(tmp_path, "random-environments", {"seed": 0}).path
    assert CheckpointStore(tmp_path, "random-environments", {"seed": 0}).path == a
    assert CheckpointStore(tmp_path, "random-environments", {"seed": 1}).path != a
    monkeypatch.setattr(trajrisk, "__version__", "99.0")  # another release: no resuming from this one's records
    assert CheckpointStore(tmp_path, "random-environments", {"seed": 0}).path != a


def test_checkpoints_are_keyed_by_the_source(tmp_path, monkeypatch):
    """Changed code within one release does not resume from the old code's records."""
    from trajrisk.cli import _reproduce

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "k.pyx").write_text("cdef int y = 2\n")
    d0 = _reproduce.source_digest(pkg)
    assert _reproduce.source_digest(pkg) == d0
    (pkg / "sub" / "k.pyx").write_text("cdef int y = 3\n")
    d1 = _reproduce.source_digest(pkg)
    (pkg / "notes.txt").write_text("not source")
    assert d1 != d0 and _reproduce.source_digest(pkg) == d1
    a = CheckpointStore(tmp_path, "risk-bounded", {"seed": 0}).path
    monkeypatch.setattr(_reproduce, "source_digest", lambda root=None: "edited")
    assert CheckpointStore(tmp_path, "risk-bounded", {"seed": 0}).path != a


def test_plan_one_is_the_plan_that_run_one_evaluates():
    from dataclasses import replace

    from trajrisk.experiments import random_environments as R

    cfg = replace(R.Config.quick(), environments=1, bounds=("boole",), samples=200)
    env, res, seed = R.plan_one(cfg, 1)
    rec = R.run_one(cfg, 1)
    assert rec["env_seed"] == seed and rec["steps"] == res.distribution.T and rec["obstacles"] == len(env.obstacles)
    assert np.array_equal(R.plan_one(cfg, 1)[1].distribution.mean, res.distribution.mean)  # seeded: the same plan
