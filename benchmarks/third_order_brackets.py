"""The bracket the third-order bounds leave, against Monte Carlo.

    python benchmarks/third_order_brackets.py [--samples N] [--quick]

Cases: the bundled demo, the demo with its noise tripled, and the four
safety-level plans of ``docs/discretization.json`` resampled to 206 steps
(the discretization study's finest). For each: every bound (triples
included), Monte Carlo with N samples (default 1e5), and the best upper and
best lower bound's gaps to Monte Carlo in percent, against the targets: 3%
above and 5% below (10% each with the noise tripled). ``--quick``: the demo
and the tripled demo only (the 206-step plans take about half a minute
each).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import yaml

from trajrisk.bounds import BOUNDS
from trajrisk.estimators import monte_carlo
from trajrisk.experiments.common import paper_environment
from trajrisk.experiments.discretization import Config, refined_distribution
from trajrisk.report import evaluate_distribution
from trajrisk.scenario import bundled_path, parse_scenario

DOCS = Path(__file__).resolve().parent.parent / "docs"


def cases(quick: bool):
    demo = yaml.safe_load(bundled_path("demo").read_text())
    for name, scale, target in (("demo", 1.0, (3.0, 5.0)), ("demo, noise x3", 3.0, (10.0, 10.0))):
        sc = parse_scenario(dict(demo, noise={"Z": scale * 1e-3, "V": scale * 1e-3}))
        yield name, sc.execution.distribution(sc.plan), sc.environment, target
    if quick:
        return
    env, _, _ = paper_environment()
    step = Config.full().plans.step
    for level in json.loads((DOCS / "discretization.json").read_text())["levels"]:
        dist = refined_distribution(np.asarray(level["waypoints"]), 206, step)
        yield f"206 steps, alpha {level['alpha']}", dist, env, (3.0, 5.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--quick", action="store_true", help="the demo and the tripled demo only")
    args = ap.parse_args(argv)
    print(f"{'case':26s} {'Monte Carlo':>18s} {'best upper':>26s} {'best lower':>30s} {'bounds s':>9s}")
    for i, (name, dist, env, (up_t, low_t)) in enumerate(cases(args.quick)):
        t0 = time.perf_counter()
        rep = evaluate_distribution(dist, env, bounds=list(BOUNDS))
        secs = time.perf_counter() - t0
        mc = monte_carlo(dist, env, args.samples, rng=1000 + i)
        (up, up_name), (low, low_name) = rep.best_upper, rep.best_lower
        gu, gl = 100 * (up / mc.value - 1), 100 * (1 - low / mc.value)
        ok = "met" if gu <= up_t and gl <= low_t else "NOT MET"
        print(f"{name:26s} {mc.value:9.5f} +- {mc.std_error:.5f} {up:9.5f} {gu:+6.1f}% {up_name:>9s} "
              f"{low:9.5f} -{gl:5.1f}% {low_name:>13s} {secs:9.1f}  targets +{up_t:g}% / -{low_t:g}%: {ok}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
