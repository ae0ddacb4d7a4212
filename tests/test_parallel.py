"""Batches and experiments beyond one core (trajrisk.parallel and the CLI's
--jobs / --scheduler): the serial path imports no Dask; a real Dask
scheduler with worker processes on the loopback address gives exactly the
serial results; a parallel experiment killed midway resumes to the serial
table; a bad file among good ones is its own error record and exit 2."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from trajrisk.cli import CheckpointStore, main
from trajrisk.parallel import SerialExecutor, TaskFailed, _in_order, executor
from trajrisk.scenario import bundled_path

BAD = Path(__file__).parent / "data" / "bad"
FAST = ["--samples", "300", "--bounds", "boole,hunter_chain,frechet", "--tol", "1e-7"]


def _timeless(x):
    """A record without its timings (the only values that differ run to run)."""
    if isinstance(x, dict):
        return {k: _timeless(v) for k, v in x.items() if k != "seconds"}
    if isinstance(x, list):
        return [_timeless(v) for v in x]
    return x


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _batch(tmp_path: Path) -> Path:
    """Three good scenarios and a bad one in a folder."""
    d = tmp_path / "batch"
    d.mkdir()
    for name in ("demo", "rare", "corridor"):
        (d / f"{name}.yaml").write_text(bundled_path(name).read_text())
    (d / "broken.yaml").write_text((BAD / "obstacle_not_convex.yaml").read_text())
    return d


# ------------------------------------------------------------- the executors
def test_serial_executor_in_order_and_failures():
    ex = SerialExecutor()
    assert list(ex.imap(lambda x: x * x, [3, 1, 2])) == [(0, 9), (1, 1), (2, 4)]
    out = list(ex.imap(lambda x: 1 / x, [1, 0], failures="return"))
    assert out[0] == (0, 1.0) and isinstance(out[1][1], TaskFailed) and "ZeroDivisionError" in out[1][1].message
    with pytest.raises(ZeroDivisionError):
        list(ex.imap(lambda x: 1 / x, [0]))
    with pytest.raises(ValueError, match="failures"):
        list(ex.imap(abs, [1], failures="ignore"))
    with pytest.raises(ValueError, match="jobs"):
        with executor(0):
            pass


def test_in_order_releases_each_result_once_its_predecessors_are_done():
    arrivals = [(2, "c"), (0, "a"), (3, "d"), (1, "b")]
    assert list(_in_order(arrivals)) == [(0, "a"), (1, "b"), (2, "c"), (3, "d")]


def test_the_serial_path_imports_no_dask(tmp_path):
    d = _batch(tmp_path)
    code = (
        "import sys; from trajrisk.cli import main; "
        f"code = main(['evaluate', {str(d)!r}, '--out', {str(tmp_path / 'r.jsonl')!r}, '--jobs', '1', "
        "'--samples', '0', '--bounds', 'boole']); "
        "from trajrisk.experiments import discretization, random_environments, safety_levels; "
        "from trajrisk.parallel import executor; ex = executor(1).__enter__(); "
        "print(code, [m for m in ('dask', 'distributed') if m in sys.modules])"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "2 []"  # (the bad file)
    assert len(_lines(tmp_path / "r.jsonl")) == 4


@pytest.mark.parametrize("command", [["evaluate", "demo", "--samples", "0"], ["reproduce", "random-environments", "--quick"]])
@pytest.mark.parametrize("option", [["--jobs", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]])
def test_without_dask_a_parallel_run_is_a_one_line_error(monkeypatch, capsys, tmp_path, command, option):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert main([*command, *option] + (["--out", str(tmp_path)] if command[0] == "reproduce" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"trajrisk: error: {' '.join(option)}: ")
    assert "pip install 'trajrisk[dask]'" in err[0]


# ------------------------------------------------------------------- batches
def test_the_progress_bar_counts_failures():
    from trajrisk.cli import Progress

    class Tty:
        text = ""

        def isatty(self):
            return True

        def write(self, s):
            self.text += s

        def flush(self):
            pass

    tty = Tty()
    bar = Progress("evaluate", stream=tty, delay=0.0)
    bar(1, 3)
    bar(2, 3, failed=1)
    bar(3, 3, failed=1)
    bar.close()
    assert "3/3" in tty.text and "1 failed" in tty.text


def test_a_bad_file_among_good_ones(tmp_path, capsys):
    d = _batch(tmp_path)
    out = tmp_path / "results.jsonl"
    missing = str(tmp_path / "missing.yaml")
    assert main(["evaluate", str(d), missing, *FAST, "--out", str(out), "--ordered"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"trajrisk: error: 2 of 5 scenarios failed (the error is in each one's record in {out})"]
    recs = _lines(out)
    assert [Path(r["file"]).name for r in recs] == ["broken.yaml", "corridor.yaml", "demo.yaml", "rare.yaml", "missing.yaml"]
    bad, good = [r for r in recs if "error" in r], [r for r in recs if "error" not in r]
    assert [set(r) for r in bad] == [{"file", "error"}] * 2
    assert all("\n" not in r["error"] for r in bad)
    assert bad[0]["error"].startswith("obstacles[1].vertices: not convex") and bad[1]["error"] == f"{missing}: no such file"
    # each good record is the single-file --json object, plus its file name
    for r in good:
        assert main(["evaluate", r["file"], *FAST, "--json"]) == 0
        single = json.loads(capsys.readouterr().out)
        assert _timeless({k: v for k, v in r.items() if k not in ("file", "warnings")}) == _timeless(
            {k: v for k, v in single.items() if k != "warnings"})
        assert set(single["warnings"]) <= set(r["warnings"])


def test_a_single_scenario_is_unchanged_and_a_batch_refuses_csv(tmp_path, capsys):
    assert main(["evaluate", "demo", "--samples", "0", "--bounds", "boole", "--json"]) == 0
    assert "file" not in json.loads(capsys.readouterr().out)
    assert main(["evaluate", "demo", "rare", "--csv", str(tmp_path / "x.csv")]) == 2
    assert "--csv: only with a single scenario" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["evaluate", str(tmp_path / "empty")]) == 2
    assert "no .yaml or .yml files" in capsys.readouterr().err


def test_a_batch_to_standard_output_streams_lines(capsys):
    assert main(["evaluate", "demo", "rare", "--samples", "0", "--bounds", "boole"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [json.loads(x)["file"] for x in lines] == ["demo", "rare"]


# ------------------------------------------------------ a real Dask cluster
@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A ``dask scheduler`` and a ``dask worker`` (two single-threaded worker
    processes) on 127.0.0.1, as separate processes: what the README tells a
    user to start on other machines. Yields the scheduler's address."""
    distributed = pytest.importorskip("distributed")
    d = tmp_path_factory.mktemp("dask")
    info = d / "scheduler.json"
    log = open(d / "log.txt", "w")
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], stdout=log, stderr=log, start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline and procs[0].poll() is None, (d / "log.txt").read_text()
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([*dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                                       "--local-directory", str(d)], stdout=log, stderr=log, start_new_session=True))
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):  # only the processes this fixture started, by their own process group
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        log.close()


@pytest.fixture(scope="module")
def serial_experiment(tmp_path_factory):
    """The uninterrupted serial ``reproduce random-environments --quick``."""
    out = tmp_path_factory.mktemp("serial")
    assert main(["reproduce", "random-environments", "--quick", "--out", str(out)]) == 0
    return json.loads((out / "random-environments.json").read_text())


@pytest.mark.slow
def test_a_batch_and_an_experiment_through_a_scheduler_give_the_serial_results(scheduler, serial_experiment, tmp_path, capsys):
    d = _batch(tmp_path)
    serial, dist = tmp_path / "serial.jsonl", tmp_path / "dask.jsonl"
    assert main(["evaluate", str(d), *FAST, "--out", str(serial)]) == 2
    assert main(["evaluate", str(d), *FAST, "--out", str(dist), "--scheduler", scheduler]) == 2
    by_file = lambda recs: {r["file"]: _timeless(r) for r in recs}  # noqa: E731  (unordered: as they finished)
    assert by_file(_lines(dist)) == by_file(_lines(serial))
    assert sum("error" in r for r in _lines(dist)) == 1
    # the same, in the order given
    assert main(["evaluate", str(d), *FAST, "--out", str(dist), "--scheduler", scheduler, "--ordered"]) == 2
    assert [_timeless(r) for r in _lines(dist)] == [_timeless(r) for r in _lines(serial)]

    out = tmp_path / "experiment"
    assert main(["reproduce", "random-environments", "--quick", "--out", str(out), "--scheduler", scheduler]) == 0
    data = json.loads((out / "random-environments.json").read_text())
    assert _timeless(data["records"]) == _timeless(serial_experiment["records"])
    assert _timeless(data["table"]) == _timeless(serial_experiment["table"])


@pytest.mark.slow
def test_a_parallel_experiment_killed_midway_resumes_to_the_serial_table(serial_experiment, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    out = tmp_path / "part"
    original = CheckpointStore.append
    written = []

    def append_then_die(self, record):  # killed right after the second record: deterministic
        original(self, record)
        written.append(record["index"])
        if len(written) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(CheckpointStore, "append", append_then_die)
    assert main(["reproduce", "random-environments", "--quick", "--out", str(out), "--jobs", "2"]) == 130
    monkeypatch.setattr(CheckpointStore, "append", original)
    assert not (out / "random-environments.csv").exists()
    (ck,) = out.glob(".random-environments-*.checkpoint.jsonl")
    assert [r["index"] for r in _lines(ck)] == written
    assert main(["reproduce", "random-environments", "--quick", "--out", str(out), "--jobs", "2"]) == 0
    # every record written once, by this process, after its environment was done
    assert sorted(r["index"] for r in _lines(ck)) == [0, 1, 2]
    data = json.loads((out / "random-environments.json").read_text())
    assert _timeless(data["records"]) == _timeless(serial_experiment["records"])
    assert _timeless(data["table"]) == _timeless(serial_experiment["table"])


@pytest.mark.slow
def test_the_levels_and_step_counts_through_a_scheduler_give_the_serial_results(scheduler, demo_safe_plans):
    from dataclasses import replace

    from trajrisk.experiments import discretization, safety_levels

    config = safety_levels.Config.quick(0)
    disc = replace(discretization.Config.quick(0), refined_levels=())
    serial = safety_levels.run(config, plans=demo_safe_plans), discretization.run(disc, plans=demo_safe_plans)
    with executor(scheduler=scheduler) as ex:
        # the plans shipped to the workers, and planned there
        assert [p.waypoints.tolist() for p in safety_levels.safe_plans(config, executor=ex)] == [
            p.waypoints.tolist() for p in demo_safe_plans]
        dist = safety_levels.run(config, plans=demo_safe_plans, executor=ex), discretization.run(disc, plans=demo_safe_plans,
                                                                                                  executor=ex)
    assert _timeless(dist[0]) == _timeless(serial[0])
    assert _timeless(dist[1]) == _timeless(serial[1])
