"""Cost of the continuous-time bounds of the demo, against the discrete-time chain bound in the same run.

    python benchmarks/bench_continuous.py [--repeat 3]

Prints the median wall time of: the discrete-time hunter_chain (baseline),
step_chain alone (the step events S_t and their consecutive pairs), all the
step bounds, and the grid lower bounds; and each one's ratio to the baseline.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from trajrisk.report import evaluate_distribution
from trajrisk.scenario import bundled_scenario


def median_time(f, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    s = bundled_scenario("demo")
    dist, env = s.distribution(), s.environment
    work = {
        "discrete hunter_chain (baseline)": lambda: evaluate_distribution(dist, env, bounds=["hunter_chain"]),
        "step_chain": lambda: evaluate_distribution(dist, env, bounds=["step_chain"], time="continuous"),
        "step_boole, step_chain, step_frechet": lambda: evaluate_distribution(
            dist, env, bounds=["step_boole", "step_chain", "step_frechet"], time="continuous"),
        "grid lower bounds (K = 4)": lambda: evaluate_distribution(
            dist, env, bounds=["grid_frechet", "grid_dawson_sankoff", "grid_kuai_alajaji_takahara"], time="continuous"),
    }
    base = None
    for name, f in work.items():
        t = median_time(f, args.repeat)
        base = t if base is None else base
        print(f"{name:<40} {t:9.3f} s  {t / base:8.1f}x baseline")
    return 0


if __name__ == "__main__":
    sys.exit(main())
