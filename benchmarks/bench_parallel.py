"""Batches beyond one core: ``--jobs N`` against ``--jobs 1``, as commands.

    python benchmarks/bench_parallel.py              # reproduce random-environments (100), 1000 scenarios
    python benchmarks/bench_parallel.py --quick      # reproduce --quick (3 environments), 100 scenarios
    python benchmarks/bench_parallel.py --jobs 4 --scenarios 5000 --only evaluate

Two workloads, each run as the command a user types (a fresh ``trajrisk``
process, wall-clock time, so Dask's start-up and the workers' imports count
against the parallel run):

* ``trajrisk reproduce random-environments [--quick] --jobs J`` (the paper's
  Table I: 100 environments, each an RRT* plan, every bound and 1e5 Monte
  Carlo samples); target on a 2-core machine: ``--jobs 2`` at least 1.7x
  faster than ``--jobs 1``;
* ``trajrisk evaluate DIR --jobs J --out results.jsonl`` over a folder of
  scenarios: the bundled demo (64 steps, 7 polygons) with its noise scaled
  by a factor in [0.5, 2] and its own Monte Carlo seed (1000 samples), every
  bound: many small units, where the per-unit overhead shows.

Each workload is timed serially (the baseline, in the same run) and with
``--jobs J``; the ratio is serial / parallel. The results of the two runs
are compared (timings aside): they must be identical. Timings are never
asserted in the tests; this prints them.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from trajrisk.scenario import bundled_path


def _timeless(x):
    if isinstance(x, dict):
        return {k: _timeless(v) for k, v in x.items() if k != "seconds"}
    if isinstance(x, list):
        return [_timeless(v) for v in x]
    return x


def _run(args: list[str]) -> float:
    """Wall-clock seconds of one ``trajrisk`` command (exit status 0 required)."""
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "trajrisk.cli", *args], capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"trajrisk {' '.join(args)}: exit {r.returncode}\n{r.stderr[-2000:]}")
    return seconds


def write_scenarios(folder: Path, n: int) -> None:
    """``n`` variants of the demo: noise scaled by 0.5..2, Monte Carlo seed i."""
    base = yaml.safe_load(bundled_path("demo").read_text())
    z, v = base.get("noise", {}).get("Z", 1e-3), base.get("noise", {}).get("V", 1e-3)
    for i in range(n):
        f = 0.5 * 4 ** (i / max(n - 1, 1))
        data = {**base, "noise": {"Z": float(z) * f, "V": float(v) * f}, "monte_carlo": {"samples": 1000, "seed": i},
                "name": f"demo-{i:05d}"}
        (folder / f"s{i:05d}.yaml").write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def bench_reproduce(tmp: Path, jobs: int, quick: bool) -> dict:
    base = ["reproduce", "random-environments", *(["--quick"] if quick else [])]
    t1 = _run([*base, "--out", str(tmp / "re1")])
    tj = _run([*base, "--out", str(tmp / f"re{jobs}"), "--jobs", str(jobs)])
    a, b = (json.loads((tmp / d / "random-environments.json").read_text()) for d in ("re1", f"re{jobs}"))
    same = _timeless(a["records"]) == _timeless(b["records"]) and _timeless(a["table"]) == _timeless(b["table"])
    return {"workload": f"reproduce random-environments ({len(a['records'])} environments)", "serial": t1, "parallel": tj,
            "identical": same, "target": 1.7}


def bench_evaluate(tmp: Path, jobs: int, n: int) -> dict:
    folder = tmp / "scenarios"
    folder.mkdir()
    write_scenarios(folder, n)
    t1 = _run(["evaluate", str(folder), "--out", str(tmp / "r1.jsonl")])
    tj = _run(["evaluate", str(folder), "--out", str(tmp / "rj.jsonl"), "--jobs", str(jobs)])
    recs = [{(r := json.loads(line))["file"]: _timeless(r) for line in (tmp / f).read_text().splitlines()}
            for f in ("r1.jsonl", "rj.jsonl")]
    return {"workload": f"evaluate a batch of {n} scenarios", "serial": t1, "parallel": tj,
            "identical": recs[0] == recs[1] and len(recs[0]) == n, "target": None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reproduce --quick and 100 scenarios: checks that it runs")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes of the parallel runs (default 2)")
    ap.add_argument("--scenarios", type=int, default=None, help="scenarios in the evaluate batch (default 1000; 100 quick)")
    ap.add_argument("--only", choices=("reproduce", "evaluate"), help="one of the two workloads")
    args = ap.parse_args(argv)
    n = args.scenarios or (100 if args.quick else 1000)
    print(f"{os.cpu_count()} CPUs; --jobs {args.jobs} against --jobs 1 (wall clock of the whole command)", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="trajrisk-bench-parallel-") as d:
        tmp = Path(d)
        if args.only in (None, "reproduce"):
            rows.append(bench_reproduce(tmp, args.jobs, args.quick))
        if args.only in (None, "evaluate"):
            rows.append(bench_evaluate(tmp, args.jobs, n))
    print(f"{'workload':<52}{'--jobs 1 [s]':>14}{f'--jobs {args.jobs} [s]':>14}{'speedup':>9}  {'identical':<10}target")
    ok = True
    for r in rows:
        ratio = r["serial"] / r["parallel"]
        verdict = "" if r["target"] is None else f">= {r['target']}x: " + ("met" if ratio >= r["target"] else "NOT MET")
        if args.quick and r["target"] is not None:
            verdict += " (quick: too small to judge)"
        ok &= r["identical"]
        print(f"{r['workload']:<52}{r['serial']:>14.2f}{r['parallel']:>14.2f}{ratio:>8.2f}x  {str(r['identical']):<10}{verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
