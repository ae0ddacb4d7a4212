"""The benchmark suite: every workload, with baselines timed in the same run.

    python benchmarks/run.py            # everything (a few minutes)
    python benchmarks/run.py --quick    # fewer repeats, no 1000-step plans, no 1e6 x 200 Monte Carlo

Prints one table: workload, median seconds over repeated runs, peak memory
(numpy allocations, by tracemalloc), the baseline and its median, the ratio,
and the target with "met" or "NOT MET". Every time is what the bounds cost
from a freshly built closed-loop distribution (no cached covariance reused):
the event probabilities the bounds need, then the bounds. A time and the
Boole time it is divided by are measured in turns in the same rounds
(``bench_events.interleaved_medians``), so that a slow spell of the machine
does not fall on one of them only.

Baselines: the project's own Boole bound (the first-order floor every bound
pays), naive Monte Carlo of 1e5 samples (what the bounds are an alternative
to), the paper's per-call ``scipy.stats.multivariate_normal.cdf`` on a
reduced workload (20 steps, 2 obstacles), and a bare interpreter for process
times.

Workloads (the plan resampled to 1000 steps as well, except in 3D):

* ``paper-like``: 61 steps, 6 polygons, the plan passing near 3 of them
  (``bench_events.py``); the ratio targets Hunter <= 20x and the chain
  bound <= 3x Boole, and the fine-step targets;
* ``demo``: the bundled demo, 64 steps, 7 polygons, four narrow gaps;
* ``hard``: the demo with its noise tripled (Z = V = 3e-3; risk 0.41 by Monte Carlo);
* ``hard x4``, ``hard x6``: the demo with 4 and 6 times its noise (risk 0.50, 0.64), against
  the targets of ``hard`` (at the plan's own 64 steps only);
* ``hard coupled``: the ``hard`` noise with correlated axes
  (Z = 3e-3 [[1, 0.6], [0.6, 1]], V = 3e-3 [[1, -0.3], [-0.3, 0.5]]), so that
  no step's covariance is diagonal (the pair kernel's general frames, not its
  diagonal fast path), against the targets of ``hard``;
* ``cluttered``: a random environment with 12 polygons and a plan at the 50%
  instantaneous safety level (``benchmarks/data/cluttered.yaml``);
* ``aerial``: a drone between two boxes (the bundled ``aerial`` scenario, 45 steps).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_events  # noqa: E402  (the paper-like workload and the naive mvncdf baseline)

from trajrisk._ck import kernel_threads  # noqa: E402
from trajrisk.bounds import BOUNDS, pairs_needed  # noqa: E402
from trajrisk.estimators import monte_carlo  # noqa: E402
from trajrisk.events import event_probabilities  # noqa: E402
from trajrisk.plans import Plan  # noqa: E402
from trajrisk.scenario import bundled_path, load_scenario, parse_scenario  # noqa: E402

PAPER = ("boole", "kwerel", "kounias", "hunter", "hunter_chain", "frechet", "bonferroni", "dawson_sankoff")
median = bench_events.median_time  # median(fn, repeat, setup=None): see there
interleaved = bench_events.interleaved_medians  # the same for several functions, in turns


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


def process_time(args, repeat):
    return median(lambda: subprocess.run(args, check=True, capture_output=True), repeat)


class Workload:
    """A scenario whose plan can be resampled, each distribution built afresh."""

    def __init__(self, name, scenario, waypoints, fine=True):
        self.name, self.scenario, self.waypoints = name, scenario, np.asarray(waypoints, float)
        self.env = scenario.environment
        self.fine = fine  # also at 50 to 1000 steps

    def make(self, steps=None):
        plan = self.scenario.plan if steps is None else Plan.from_waypoints(self.waypoints, steps=steps)
        return self.scenario.execution.distribution(plan)


def workloads():
    demo_data = yaml.safe_load(bundled_path("demo").read_text())
    hard_data = dict(demo_data, noise={"Z": 3.0e-3, "V": 3.0e-3}, name="hard")
    paper_like = parse_scenario({
        "workspace": {"low": [0, 0], "high": [1, 1]},
        "obstacles": [{"vertices": ob.vertices.tolist()} for ob in bench_events.environment().obstacles],
        "plan": {"waypoints": bench_events.WAYPOINTS.tolist(), "step": 0.02},
    })
    out = [Workload("paper-like", paper_like, bench_events.WAYPOINTS)]
    for name, data in (("demo", demo_data), ("hard", hard_data)):
        out.append(Workload(name, parse_scenario(data), data["plan"]["waypoints"]))
    # harder than the workloads, against the same targets (at the plan's own steps)
    for k in (4, 6):
        data = dict(demo_data, noise={"Z": k * 1e-3, "V": k * 1e-3}, name=f"hard x{k}")
        out.append(Workload(f"hard x{k}", parse_scenario(data), data["plan"]["waypoints"], fine=False))
    coupled = dict(demo_data, noise={"Z": [[3e-3, 1.8e-3], [1.8e-3, 3e-3]], "V": [[3e-3, -0.9e-3], [-0.9e-3, 1.5e-3]]},
                   name="hard coupled")
    out.append(Workload("hard coupled", parse_scenario(coupled), coupled["plan"]["waypoints"], fine=False))
    for name, path in (("cluttered", HERE / "data" / "cluttered.yaml"), ("aerial", bundled_path("aerial"))):
        sc = load_scenario(path)
        out.append(Workload(name, sc, sc.data["plan"]["waypoints"]))
    return out


# targets: per workload, {bound or "all": seconds} and ratios to Boole's time
TARGETS = {
    "paper-like": {"ratio": {"hunter": 20, "hunter_chain": 3}, "fine": {206: (0.3, 0.010), 1000: (2.0, 0.050)}},
    "demo": {"all": 0.05},
    "hard": {"all": 0.05, "ratio": {"hunter": 20, "hunter_chain": 3}, "fine": {1000: (1.0, None)}},
    "hard x4": {"all": 0.05, "ratio": {"hunter": 20, "hunter_chain": 3}},
    "hard x6": {"all": 0.05, "ratio": {"hunter": 20, "hunter_chain": 3}},
    "hard coupled": {"all": 0.05, "ratio": {"hunter": 20, "hunter_chain": 3}},
    "cluttered": {"all": 0.05, "ratio": {"hunter": 20, "hunter_chain": 3}, "fine": {1000: (1.0, None)}},
    "aerial": {"all": 0.3, "alone": {"hunter_chain": 0.05, "boole": 0.02}},
}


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
        missed = [r[0] for r in self.rows if r[-1] == "NOT MET"]
        print(f"\n{len(self.rows)} rows; targets missed: {len(missed)}" + (": " + "; ".join(missed) if missed else ""))


def bench_workload(tab, wl, rep, quick, n_mc):
    tg = TARGETS.get(wl.name, {})
    dist = wl.make()
    label = f"{wl.name} ({dist.T} steps, {len(wl.env.obstacles)} obstacles, {dist.dim}D)"
    # interleaved, so that the ratios to Boole's time compare like with like
    alone = interleaved({name: (lambda d, name=name: bounds_from_distribution(d, wl.env, [name])) for name in PAPER},
                        rep, wl.make)
    boole = max(alone["boole"], 1e-9)
    for name in PAPER:
        target, ok = "", None
        if name in tg.get("ratio", {}):
            k = tg["ratio"][name]
            target, ok = f"<= {k}x Boole", alone[name] <= k * boole
        elif name in tg.get("alone", {}):
            lim = tg["alone"][name]
            target, ok = f"<= {lim * 1e3:g} ms", alone[name] <= lim
        tab.add(f"{label}: {name} alone", alone[name], None, "boole", boole, target, ok)
    t_all = median(lambda d: bounds_from_distribution(d, wl.env, PAPER), rep, wl.make)
    d_mem = wl.make()
    m_all = peak_mb(lambda: bounds_from_distribution(d_mem, wl.env, PAPER))
    t_mc = median(lambda: monte_carlo(dist, wl.env, samples=n_mc, rng=0), max(1, rep // 3))
    lim = tg.get("all")
    tab.add(f"{label}: all eight bounds", t_all, m_all, f"Monte Carlo {n_mc:.0e}", t_mc,
            f"<= {lim * 1e3:g} ms" if lim else "", (t_all <= lim) if lim else None)
    tab.add(f"{label}: closed-loop distribution", median(wl.make, rep), peak_mb(wl.make))
    if dist.dim != 2 or not wl.fine:
        return None
    sizes = [50, 100, 200, 206, 500, 1000]
    if quick:
        sizes = [50, 100, 206]
    t_fine, t_chain = [], []
    for T in sizes:
        mk = lambda T=T: wl.make(T)  # noqa: E731
        r = max(1, rep // 3) if T >= 500 else max(1, rep // 2)
        tt = interleaved({n: (lambda d, n=n: bounds_from_distribution(d, wl.env, PAPER if n == "all" else [n]))
                          for n in ("all", "hunter_chain", "boole")}, r, mk)
        ta, tc, tb = tt["all"], tt["hunter_chain"], tt["boole"]
        d_mem = mk()
        mem = peak_mb(lambda: bounds_from_distribution(d_mem, wl.env, PAPER))
        t_fine.append(ta)
        t_chain.append(tc)
        lim_all, lim_chain = tg.get("fine", {}).get(T, (None, None))
        tab.add(f"{wl.name} plan at {T} steps: all eight bounds", ta, mem, "boole", tb,
                f"<= {lim_all:g} s, < 1 GB" if lim_all else "", (ta <= lim_all and mem < 1024) if lim_all else None)
        tab.add(f"{wl.name} plan at {T} steps: hunter_chain", tc, None, "boole", tb,
                f"<= {1000 * lim_chain:g} ms" if lim_chain else "", tc <= lim_chain if lim_chain else None)
    return (wl.name, sizes, t_fine, np.polyfit(np.log(sizes), np.log(t_fine), 1)[0],
            np.polyfit(np.log(sizes), np.log(t_chain), 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no 1000-step plans and no 1e6 x 200 Monte Carlo")
    ap.add_argument("--only", metavar="NAMES", help="comma-separated workloads (default: all)")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 7
    print(f"pair kernel threads: {kernel_threads()} (OMP_NUM_THREADS sets it)\n")
    tab = Table()
    py = sys.executable

    # -- processes
    t_bare = process_time([py, "-c", "pass"], rep)
    t_import = process_time([py, "-c", "import trajrisk"], rep)
    tab.add("python -c 'import trajrisk'", t_import, None, "python -c pass", t_bare, "< 0.3 s", t_import < 0.3)
    demo = str(bundled_path("demo"))
    t_eval = process_time([py, "-m", "trajrisk.cli", "evaluate", demo, "--samples", "0"], rep)
    tab.add("trajrisk evaluate demo --samples 0 (process)", t_eval, None, "python -c pass", t_bare, "< 1 s", t_eval < 1.0)

    only = None if args.only is None else set(args.only.split(","))
    n_mc = 20_000 if args.quick else 100_000
    growth = []
    for wl in workloads():
        if only is None or wl.name in only:
            g = bench_workload(tab, wl, rep, args.quick, n_mc)
            if g is not None:
                growth.append(g)

    if only is None:
        # -- against the paper's per-call mvncdf, reduced workload (20 steps, 2 obstacles)
        env = bench_events.environment()
        red_env = bench_events.Environment(env.workspace, env.obstacles[:2])
        red = bench_events.distribution(steps=20)
        t0 = time.perf_counter()
        naive_p, naive_pair = bench_events.naive(red, red_env)
        t_naive = time.perf_counter() - t0
        t_ours = median(lambda: event_probabilities(red, red_env, pairs="all"), rep)
        ours = event_probabilities(red, red_env, pairs="all")
        err = float(np.abs(naive_pair - ours.p_pair).max())
        tab.add(f"reduced (20 steps, 2 obstacles): all p, p_st (mvncdf differs by {err:.1e})", t_ours, None,
                "mvncdf per call", t_naive, ">= 1000x faster", t_naive / t_ours >= 1000, speedup=True)

        # -- Monte Carlo
        d60 = bench_events.distribution(steps=60)
        t60 = median(lambda: monte_carlo(d60, env, samples=100_000, rng=1), max(1, rep // 2))
        naive_loop = median(lambda: d60.sample(100_000, rng=1), 1)
        tab.add("Monte Carlo 1e5 x 60 steps", t60, peak_mb(lambda: monte_carlo(d60, env, samples=100_000, rng=1)),
                "dist.sample 1e5 (no check)", naive_loop, "< 0.5 s", t60 < 0.5)
        if not args.quick:
            d200 = bench_events.distribution(steps=200)
            t0 = time.perf_counter()
            mem = peak_mb(lambda: monte_carlo(d200, env, samples=1_000_000, rng=2))
            t200 = time.perf_counter() - t0
            tab.add("Monte Carlo 1e6 x 200 steps", t200, mem, "", None, "< 30 s, < 500 MB", t200 < 30 and mem < 500)

    tab.print()
    for name, sizes, t_fine, grow, grow_c in growth:
        print(f"\n{name}: all eight bounds grow like T^{grow:.2f}, the chain bound like T^{grow_c:.2f} "
              f"(fit over T = {', '.join(map(str, sizes))})")
        print("  times of all eight:", ", ".join(f"T={T}: {t * 1e3:.1f} ms" for T, t in zip(sizes, t_fine)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
