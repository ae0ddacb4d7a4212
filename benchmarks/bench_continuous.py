"""Cost of the continuous-time bounds of the demo, against the discrete-time chain bound in the same run.

    python benchmarks/bench_continuous.py [--repeat 3] [--lattice]

Prints the median wall time of: the discrete-time hunter_chain (baseline),
step_chain alone (the step events S_t and their consecutive pairs by
half-plane integrals, estimated and proven error; and by ``method='hybrid'``),
all the step bounds, the
grid lower bounds, and with ``--lattice`` step_chain by the randomized
lattice rule (the previous method, about 100 times slower); and each one's
ratio to the baseline. The target is every continuous-time bound under 0.2 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from trajrisk.bounds import BOUNDS
from trajrisk.continuous import step_event_probabilities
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
    ap.add_argument("--lattice", action="store_true")
    args = ap.parse_args(argv)
    s = bundled_scenario("demo")
    dist, env = s.distribution(), s.environment
    work = {
        "discrete hunter_chain (baseline)": lambda: evaluate_distribution(dist, env, bounds=["hunter_chain"]),
        "step_chain": lambda: evaluate_distribution(dist, env, bounds=["step_chain"], time="continuous"),
        "step_chain, proven error": lambda: BOUNDS["hunter_chain"].func(step_event_probabilities(dist, env, error="proven")),
        "step_chain, method='hybrid'": lambda: BOUNDS["hunter_chain"].func(
            step_event_probabilities(dist, env, method="hybrid")),
        "step_boole, step_chain, step_frechet": lambda: evaluate_distribution(
            dist, env, bounds=["step_boole", "step_chain", "step_frechet"], time="continuous"),
        "grid lower bounds (K = 2)": lambda: evaluate_distribution(
            dist, env, bounds=["grid_frechet", "grid_dawson_sankoff", "grid_kuai_alajaji_takahara"], time="continuous"),
        "every continuous-time bound (the default set)": lambda: evaluate_distribution(dist, env, time="continuous"),
    }
    if args.lattice:
        work["step_chain by the lattice rule"] = lambda: BOUNDS["hunter_chain"].func(
            step_event_probabilities(dist, env, method="lattice"))
    base = None
    for name, f in work.items():
        t = median_time(f, args.repeat)
        base = t if base is None else base
        print(f"{name:<48} {t:9.3f} s  {t / base:8.1f}x baseline")
    return 0


if __name__ == "__main__":
    sys.exit(main())
