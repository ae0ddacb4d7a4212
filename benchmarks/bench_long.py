"""Long plans: all eight bounds of the paper at thousands of steps, with their memory.

    python benchmarks/bench_long.py                 # 2000, 5000 and 10000 steps
    python benchmarks/bench_long.py --steps 5000

The bundled demo's path resampled to T steps (the ground robot, Z = V = 1e-3);
for each T: the time of the event probabilities and all eight bounds, the
peak of numpy's allocations (tracemalloc) and the process's peak resident
memory, against the dense (T+1)^2 matrices the bounds would otherwise keep.
Past 2000 positions the pairs are visited in blocks of rows and only their
summaries are kept (trajrisk.pair_summary).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc

import yaml

from trajrisk.bounds import BOUNDS
from trajrisk.events import event_probabilities
from trajrisk.plans import Plan
from trajrisk.scenario import bundled_path, parse_scenario

PAPER = ("boole", "kwerel", "kounias", "hunter", "hunter_chain", "frechet", "bonferroni", "dawson_sankoff")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, nargs="*", default=[2000, 5000, 10000])
    args = ap.parse_args(argv)
    data = yaml.safe_load(bundled_path("demo").read_text())
    sc = parse_scenario(data)
    rows = []
    for T in args.steps:
        plan = Plan.from_waypoints(data["plan"]["waypoints"], steps=T)
        dist = sc.execution.distribution(plan)
        tracemalloc.start()
        t0 = time.perf_counter()
        ev = event_probabilities(dist, sc.environment, pairs="all")
        values = {n: BOUNDS[n](ev) for n in PAPER}
        secs = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        dense = 3 * 8 * (T + 1) ** 2 / 2**20  # p_pair, p_pair_err and one work matrix of float64
        mode = "summary" if ev.p_pair is None else "dense"
        rows.append((T, secs, peak, rss, dense, mode, values["hunter"], values["dawson_sankoff"]))
        print(f"T = {T}: {secs:.1f} s, numpy peak {peak:.0f} MB, process peak RSS {rss:.0f} MB "
              f"(dense matrices alone would be {dense:.0f} MB), pairs kept as {mode}; "
              f"hunter {values['hunter']:.6f}, dawson_sankoff {values['dawson_sankoff']:.6f}", flush=True)
    ok = all(r[3] < 1024 for r in rows)
    print(f"\nevery run under 1 GB of resident memory: {'met' if ok else 'NOT MET'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
