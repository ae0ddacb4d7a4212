"""The benchmark suite: every workload of issue 7, with baselines timed in the same run.

    python benchmarks/run.py            # everything (about a minute)
    python benchmarks/run.py --quick    # fewer repeats, no 1e6 x 200 Monte Carlo

Prints one table: workload, median seconds over repeated runs, peak memory
(numpy allocations, by tracemalloc), the baseline and its median, the ratio,
and the target. Baselines: the project's own Boole bound (the first-order
floor every bound pays), naive Monte Carlo of 1e5 samples, the per-call
``scipy.stats.multivariate_normal.cdf`` method of the paper on a reduced
workload (20 steps, 2 obstacles), and a bare interpreter for process times.
Two 2D workloads, each with its fine discretizations (the same plan
resampled to 50 ... 1000 steps): the paper-like one of bench_events.py
(61 steps, 6 polygons, the plan passing near 3 of them; issue 7's) and
the bundled demo (64 steps, 7 polygons, the plan threading four gaps;
issue 4's "all bounds in under 50 ms"; issue 7's ratio and fine-step targets
are judged on the paper-like workload only, the demo shows its ratios).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_events  # noqa: E402  (the naive mvncdf baseline)

from trajrisk.bounds import BOUNDS, pairs_needed  # noqa: E402
from trajrisk.closed_loop import closed_loop_distribution  # noqa: E402
from trajrisk.estimators import monte_carlo  # noqa: E402
from trajrisk.events import event_probabilities  # noqa: E402
from trajrisk.plans import Plan  # noqa: E402
from trajrisk.scenario import bundled_path, load_scenario  # noqa: E402
from trajrisk.models import ground_robot  # noqa: E402

PAPER = ("boole", "kwerel", "kounias", "hunter", "hunter_chain", "frechet", "bonferroni", "dawson_sankoff")


median = bench_events.median_time  # median(fn, repeat, setup=None): see there


def peak_mb(fn):
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def bounds_from_distribution(dist, env, names):
    """What `trajrisk evaluate --bounds names` computes after the distribution:
    the event probabilities the names need (once), then each bound."""
    ev = event_probabilities(dist, env, pairs=pairs_needed(names))
    return {n: BOUNDS[n](ev) for n in names}


def fresh_distribution(waypoints, steps=None, step=None):
    """The closed-loop distribution of the ground robot (Z = V = 1e-3,
    Q = R = 1) along ``waypoints``, built afresh so that no cached covariance
    is reused: at ``steps`` steps, or at the largest ``step``, or (neither)
    at the demo's step 0.02."""
    if steps is None:
        plan = Plan.from_waypoints(waypoints, step=0.02 if step is None else step)
    else:
        plan = Plan.from_waypoints(waypoints, steps=steps)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    return closed_loop_distribution(system, plan, Q=1.0, R=1.0)


def process_time(args, repeat):
    return median(lambda: subprocess.run(args, check=True, capture_output=True), repeat)


class Table:
    def __init__(self):
        self.rows = []

    def add(self, workload, secs, mem=None, base_name="", base_secs=None, target="", ok=None, speedup=False):
        """``ratio`` is time / baseline, or baseline / time (shown as 'N x faster') with ``speedup``."""
        if base_secs is None:
            ratio = ""
        elif speedup:
            ratio = f"{base_secs / secs:.3g}x faster"
        else:
            ratio = f"{secs / base_secs:.3g}x"
        self.rows.append((workload, f"{secs:.4g}", "" if mem is None else f"{mem:.1f}", base_name,
                          "" if base_secs is None else f"{base_secs:.4g}", ratio, target,
                          "" if ok is None else ("met" if ok else "NOT MET")))

    def print(self):
        head = ("workload", "median s", "peak MB", "baseline", "baseline s", "ratio", "target", "")
        widths = [max(len(str(r[i])) for r in [head, *self.rows]) for i in range(len(head))]
        for r in [head, tuple("-" * w for w in widths), *self.rows]:
            print("  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and no 1e6 x 200 Monte Carlo")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 7
    tab = Table()
    py = sys.executable

    # -- processes
    t_bare = process_time([py, "-c", "pass"], rep)
    t_import = process_time([py, "-c", "import trajrisk"], rep)
    tab.add("python -c 'import trajrisk'", t_import, None, "python -c pass", t_bare, "< 0.3 s", t_import < 0.3)
    demo = str(bundled_path("demo"))
    t_eval = process_time([py, "-m", "trajrisk.cli", "evaluate", demo, "--samples", "0"], rep)
    tab.add("trajrisk evaluate demo --samples 0 (process)", t_eval, None, "python -c pass", t_bare, "< 1 s", t_eval < 1.0)

    # -- the two 2D workloads: the paper-like one of bench_events (61 steps,
    # 6 polygons, the plan passing near 3 of them) and the bundled demo (64
    # steps, 7 polygons, the plan threading four gaps: harder)
    scenario = load_scenario(bundled_path("demo"))
    demo_wp = np.array(scenario.data["plan"]["waypoints"], dtype=float)
    workloads = [
        ("paper-like", bench_events.environment(), bench_events.WAYPOINTS, 0.02),
        ("demo", scenario.environment, demo_wp, 0.025),
    ]
    n_mc = 20_000 if args.quick else 100_000
    growth = []
    for label, env, wp, step in workloads:
        make = lambda T=None, wp=wp, step=step: fresh_distribution(wp, steps=T, step=step if T is None else None)  # noqa: E731
        dist = make()
        alone = {name: median(lambda d: bounds_from_distribution(d, env, [name]), rep, make) for name in PAPER}
        boole = max(alone["boole"], 1e-9)
        # issue 7's ratio and fine-step targets are the paper-like workload's;
        # the demo's rows show the same ratios for comparison
        judged = label == "paper-like"
        for name in PAPER:
            target, ok = "", None
            if judged and name == "hunter":
                target, ok = "<= 20x Boole", alone[name] <= 20 * boole
            elif judged and name == "hunter_chain":
                target, ok = "<= 3x Boole", alone[name] <= 3 * boole
            tab.add(f"{label} ({dist.T} steps, {len(env.obstacles)} polygons): {name} alone", alone[name], None,
                    "boole", boole, target, ok)
        t_all = median(lambda d: bounds_from_distribution(d, env, PAPER), rep, make)
        d_mem = make()
        m_all = peak_mb(lambda: bounds_from_distribution(d_mem, env, PAPER))
        t_mc = median(lambda: monte_carlo(dist, env, samples=n_mc, rng=0), max(1, rep // 2))
        tab.add(f"{label}: all eight bounds", t_all, m_all, f"Monte Carlo {n_mc:.0e}", t_mc, "< 50 ms", t_all < 0.05)
        tab.add(f"{label}: closed-loop distribution", median(make, rep), peak_mb(make))

        # fine discretizations of the same plan
        sizes = [50, 100, 200, 206, 500, 1000]
        t_fine, t_chain = [], []
        for T in sizes:
            mk = lambda T=T: make(T)  # noqa: E731
            r = max(1, rep // 2)
            ta = median(lambda d: bounds_from_distribution(d, env, PAPER), r, mk)
            tc = median(lambda d: bounds_from_distribution(d, env, ["hunter_chain"]), rep, mk)
            tb = median(lambda d: bounds_from_distribution(d, env, ["boole"]), rep, mk)
            d_mem = mk()
            mem = peak_mb(lambda: bounds_from_distribution(d_mem, env, PAPER))
            t_fine.append(ta)
            t_chain.append(tc)
            lim_all = {206: 0.3, 1000: 2.0}.get(T) if judged else None
            lim_chain = {206: 0.01, 1000: 0.05}.get(T) if judged else None
            tab.add(f"{label} plan at {T} steps: all eight bounds", ta, mem, "boole", tb,
                    f"< {lim_all:g} s, < 1 GB" if lim_all else "", (ta < lim_all and mem < 1024) if lim_all else None)
            tab.add(f"{label} plan at {T} steps: hunter_chain", tc, None, "boole", tb,
                    f"< {1000 * lim_chain:g} ms" if lim_chain else "", tc < lim_chain if lim_chain else None)
        growth.append((label, sizes, t_fine, np.polyfit(np.log(sizes), np.log(t_fine), 1)[0],
                       np.polyfit(np.log(sizes), np.log(t_chain), 1)[0]))

    # -- against the paper's per-call mvncdf, reduced workload (20 steps, 2 obstacles)
    env = workloads[0][1]
    red_env = bench_events.Environment(env.workspace, env.obstacles[:2])
    red = fresh_distribution(bench_events.WAYPOINTS, steps=20)
    t0 = time.perf_counter()
    naive_p, naive_pair = bench_events.naive(red, red_env)
    t_naive = time.perf_counter() - t0
    t_ours = median(lambda: event_probabilities(red, red_env, pairs="all"), rep)
    ours = event_probabilities(red, red_env, pairs="all")
    err = float(np.abs(naive_pair - ours.p_pair).max())
    tab.add(f"reduced (20 steps, 2 obstacles): all p, p_st (mvncdf differs by {err:.1e})", t_ours, None,
            "mvncdf per call", t_naive, ">= 1000x faster", t_naive / t_ours >= 1000, speedup=True)

    # -- Monte Carlo
    d60 = fresh_distribution(bench_events.WAYPOINTS, steps=60)
    t60 = median(lambda: monte_carlo(d60, env, samples=100_000, rng=1), max(1, rep // 2))
    naive_loop = median(lambda: d60.sample(100_000, rng=1), 1)
    tab.add("Monte Carlo 1e5 x 60 steps", t60, peak_mb(lambda: monte_carlo(d60, env, samples=100_000, rng=1)),
            "dist.sample 1e5 (no check)", naive_loop, "< 0.5 s", t60 < 0.5)
    if not args.quick:
        d200 = fresh_distribution(bench_events.WAYPOINTS, steps=200)
        t0 = time.perf_counter()
        mem = peak_mb(lambda: monte_carlo(d200, env, samples=1_000_000, rng=2))
        t200 = time.perf_counter() - t0
        tab.add("Monte Carlo 1e6 x 200 steps", t200, mem, "", None, "< 30 s, < 500 MB", t200 < 30 and mem < 500)

    tab.print()
    for label, sizes, t_fine, grow, grow_c in growth:
        print(f"\n{label}: all eight bounds grow like T^{grow:.2f}, the chain bound like T^{grow_c:.2f} "
              f"(fit over T = {', '.join(map(str, sizes))})")
        print("  times of all eight:", ", ".join(f"T={T}: {t * 1e3:.1f} ms" for T, t in zip(sizes, t_fine)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
