"""End-to-end timing of event_probabilities with the numpy pair kernel
(trajrisk._plackett) and the compiled one (trajrisk._ck), measured in the
same run (medians, ratios), swapped in at the seam trajrisk.gaussian._pair_kernel.

    python benchmarks/bench_ck_pair2d.py [--quick] [--profile NAME]

Workloads: ``hard`` (the bundled demo with noise Z = V = 3e-3: 64 steps, 7
polygons), ``cluttered-<seed>`` (random_environment(seed, 12 obstacles),
plan_safe at alpha 0.5: about 47 steps), the same plans resampled to 1000
steps, and the easy ones: the plain demo and bench_events' paper-like
example. Also checks that the two kernels agree within their error bounds,
and reports the share of pair values whose error is certified.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

import trajrisk.gaussian as G  # noqa: E402
from bench_events import distribution as paper_distribution  # noqa: E402
from bench_events import environment as paper_environment  # noqa: E402
from bench_events import median_time  # noqa: E402
from trajrisk import _ck  # noqa: E402
from trajrisk._plackett import std_pair_mass_plackett  # noqa: E402
from trajrisk.closed_loop import closed_loop  # noqa: E402
from trajrisk.events import event_probabilities  # noqa: E402
from trajrisk.lqg import lqg_tracker  # noqa: E402
from trajrisk.planning import plan_safe, random_environment  # noqa: E402
from trajrisk.planning.safety import ground_robot_distribution  # noqa: E402
from trajrisk.plans import Plan  # noqa: E402
from trajrisk.scenario import bundled_path, parse_scenario  # noqa: E402

OLD = std_pair_mass_plackett
STATS = {"n": 0, "certified": 0}


def new_kernel(zs, wt, K, tol, marginals=None):
    val, err, cert = _ck.std_pair_mass(zs, wt, K, tol, marginals)
    STATS["n"] += cert.size
    STATS["certified"] += int(cert.sum())
    return val, err


def demo(noise=None, steps=None):
    data = yaml.safe_load(bundled_path("demo").read_text())
    if noise is not None:
        data["noise"] = {"Z": noise, "V": noise}
    if steps is not None:
        data["plan"] = {"waypoints": data["plan"]["waypoints"], "steps": steps}
    sc = parse_scenario(data)
    return closed_loop(sc.system, lqg_tracker(sc.system, Q=sc.Q, R=sc.R), sc.plan), sc.environment


def cluttered(seed, steps=None):
    env, s, g = random_environment(seed, n_obstacles=(12, 12))
    res = plan_safe(env, s, g, 0.5, seed=seed, fresh_process=True)
    if steps is None:
        return res.distribution, env
    return ground_robot_distribution(Plan.from_waypoints(res.waypoints, steps=steps)), env


def workloads(quick):
    yield "hard", lambda: demo(3.0e-3)
    for seed in (4,) if quick else (4, 0, 1, 3, 5):
        yield f"cluttered-{seed}", lambda seed=seed: cluttered(seed)
    yield "plain demo", lambda: demo()
    yield "paper-like", lambda: (paper_distribution(step=0.02), paper_environment())
    if not quick:
        yield "hard, 1000 steps", lambda: demo(3.0e-3, steps=1000)
        yield "cluttered-4, 1000 steps", lambda: cluttered(4, steps=1000)


def run(kernel, dist, env, pairs):
    G._pair_kernel = kernel
    return event_probabilities(dist, env, pairs=pairs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer workloads, no 1000-step plans")
    ap.add_argument("--profile", metavar="NAME", help="cProfile the new kernel's all-pairs run of this workload")
    args = ap.parse_args(argv)
    print(f"{'workload':26s} {'pairs':12s} {'steps':>5s} {'old s':>9s} {'new s':>9s} {'old/new':>8s}  "
          f"{'max |d|/(e_old+e_new)':>22s} {'certified':>9s}")
    for name, make in workloads(args.quick):
        dist, env = make()
        _ = dist.pair_cov  # the distribution's own cost is not the kernel's
        big = dist.steps > 500
        for pairs in ("all", "consecutive", "none"):
            reps = 1 if big and pairs == "all" else 5
            t_old = median_time(lambda: run(OLD, dist, env, pairs), reps, min_seconds=0.0 if big else 0.3)
            STATS.update(n=0, certified=0)
            t_new = median_time(lambda: run(new_kernel, dist, env, pairs), reps if not big else 3, min_seconds=0.0 if big else 0.3)
            cert = STATS["certified"] / max(STATS["n"], 1)
            a = run(OLD, dist, env, pairs)
            b = run(new_kernel, dist, env, pairs)
            if pairs == "all":
                d = np.abs(a.p_pair - b.p_pair) / np.maximum(a.p_pair_err + b.p_pair_err, 1e-300)
            elif pairs == "consecutive":
                d = np.abs(a.p_consecutive - b.p_consecutive) / np.maximum(a.p_consecutive_err + b.p_consecutive_err, 1e-300)
            else:
                d = np.zeros(1)
            print(f"{name:26s} {pairs:12s} {dist.steps:5d} {t_old:9.4f} {t_new:9.4f} {t_old / t_new:8.1f}  "
                  f"{d.max():22.3f} {cert if pairs != 'none' else float('nan'):9.3f}", flush=True)
        if args.profile == name:
            import cProfile
            import pstats

            G._pair_kernel = new_kernel
            cProfile.runctx("for _ in range(5): event_probabilities(dist, env, pairs='all')", globals(), locals(), "/tmp/bench_ck.prof")
            pstats.Stats("/tmp/bench_ck.prof").sort_stats("tottime").print_stats(12)
    G._pair_kernel = OLD
    return 0


if __name__ == "__main__":
    sys.exit(main())
