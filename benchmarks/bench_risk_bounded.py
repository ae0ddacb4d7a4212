"""Timing of risk-bounded planning: planning time per plan, and the per-edge cost of the risk bookkeeping.

    python benchmarks/bench_risk_bounded.py [--quick]

Workloads: the demo environment at budgets 0.01, 0.05 and 0.1, and random
environments 0..9 (``random_environment(i)``, as the experiment) at 0.05
(``--quick``: the demo at 0.05 and environments 0..2), each planned with
the defaults of ``plan_risk_bounded`` (1000 roadmap samples). Printed: the
median planning time over the plans (wall and CPU), and each plan's phases.

Baseline, in the same run: one plan of the instantaneous criterion at the
default of ``trajrisk plan`` (``plan_safe``, level 0.99, RRT* with 2000
iterations, in a fresh process as the experiments run it) on the same
environments; the ratio is of the medians.

Per-edge cost of the bookkeeping (``trajrisk.planning.belief.extend`` on a
batch of 48 roadmap edges out of a steady-state belief, as the search
evaluates them): the belief propagation alone (no obstacles), with the
per-step masses (Boole's sum), and with the pair masses (the chain bound);
and, from the searches themselves, search time per edge evaluated.

This machine is shared: times are medians, wall and CPU (this process and
its children; on a loaded machine the wall time counts the other
processes' turns too), and every ratio is against a baseline measured in
the same run.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_events import median_time  # noqa: E402

from trajrisk.closed_loop import Execution  # noqa: E402
from trajrisk.experiments.common import paper_environment  # noqa: E402
from trajrisk.planning import plan_risk_bounded, plan_safe, random_environment  # noqa: E402
from trajrisk.planning.belief import Obstacles, StepMasses, causal_loop, extend, initial_masses  # noqa: E402
from trajrisk.planning.risk_bounded import CORNER_SIGMAS, _screening, steady_sigma  # noqa: E402
from trajrisk.planning.roadmap import build_roadmap, segment_states  # noqa: E402


def _cpu() -> float:
    self_, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return self_.ru_utime + self_.ru_stime + kids.ru_utime + kids.ru_stime


def median_cpu(fn, repeats: int) -> float:
    """Median CPU time of ``fn()`` over ``repeats`` calls after one warm-up: on
    a loaded machine the wall time measures the other processes too."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.process_time()
        fn()
        ts.append(time.process_time() - t)
    return float(np.median(ts))


def workloads(quick: bool):
    env, s, g = paper_environment()
    out = [("demo", env, s, g, b, 0) for b in ((0.05,) if quick else (0.01, 0.05, 0.1))]
    for i in range(3 if quick else 10):
        e, a, b = random_environment(i)
        out.append((f"random {i}", e, a, b, 0.05, i))
    return out


def plans(quick: bool) -> None:
    rows = []
    print(f"{'workload':<12}{'budget':>8}{'length':>9}{'certified':>11}{'wall s':>8}{'cpu s':>7}"
          f"{'roadmap':>9}{'search':>8}{'smooth':>8}{'edges':>7}{'pairs':>7}   baseline plan_safe 0.99 [s]")
    for name, env, s, g, risk, seed in workloads(quick):
        c0, t0 = _cpu(), time.perf_counter()
        r = plan_risk_bounded(env, s, g, risk, seed=seed)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        c0, t0 = _cpu(), time.perf_counter()
        plan_safe(env, s, g, 0.99, seed=seed, fresh_process=True)
        base_wall, base_cpu = time.perf_counter() - t0, _cpu() - c0
        st = r.stats
        rows.append((wall, cpu, base_wall, base_cpu, st["search_seconds"] / max(st["search"]["evaluated"], 1)))
        print(f"{name:<12}{risk:>8g}{r.length:>9.4f}{r.certified:>11.4g}{wall:>8.2f}{cpu:>7.2f}"
              f"{st['roadmap_seconds']:>9.2f}{st['search_seconds']:>8.2f}{st['smoothing_seconds']:>8.2f}"
              f"{st['search']['evaluated']:>7}{st['search']['kernel_pairs']:>7}   {base_wall:.2f} (cpu {base_cpu:.2f})",
              flush=True)
    wall, cpu, bwall, bcpu, per_edge = (np.array(c) for c in zip(*rows))
    print(f"\nmedian planning time over {len(rows)} plans: {np.median(wall):.2f} s wall, {np.median(cpu):.2f} s cpu "
          f"(target <= 10 s: wall {'met' if np.median(wall) <= 10 else 'NOT MET'}, cpu "
          f"{'met' if np.median(cpu) <= 10 else 'NOT MET'}; on a loaded machine the wall time is the other processes' too); "
          f"baseline plan_safe: {np.median(bwall):.2f} s wall, {np.median(bcpu):.2f} s cpu; "
          f"ratio {np.median(wall) / np.median(bwall):.2f}x (wall)")
    print(f"search time per edge evaluated (everything the search does, its certificates included): "
          f"median {1e6 * np.median(per_edge):.0f} us")


def per_edge(quick: bool) -> None:
    env, s, g = paper_environment()
    loop = causal_loop(Execution())
    step, risk = 0.02, 0.05
    sigma = steady_sigma(loop, step)
    rm = build_roadmap(env, s, g, 1000, step, rng=0, corners=sigma * CORNER_SIGMAS, visibility=0.35)
    obs = Obstacles.of(env)
    n = loop.n
    # a steady-state belief: the end of a long straight run
    T = 200
    st0 = (np.arange(T + 1)[:, None] * step * np.array([1.0, 0.0]))[None]
    none = StepMasses(np.zeros((1, 0)), np.zeros((1, 0)), np.zeros((1, 0)))
    ss = extend(loop, Obstacles(np.zeros((0, 3, 2))), np.zeros((1, 2 * n, 2 * n)), np.zeros((1, n, n)), none, st0,
                np.array([T]), np.zeros((1, 0)), pairs=False)
    rng = np.random.default_rng(0)
    # 48 edges out of vertices near the obstacles (where the kernels work), as in a search batch
    near = np.flatnonzero(rm.clearance.min(axis=1) < 3 * sigma)
    edges = rng.choice(near, 48, replace=False)
    u = np.repeat(np.arange(rm.n), np.diff(rm.indptr))[edges]
    v = rm.target[edges]
    cnt = rm.steps[edges]
    states = segment_states(rm.points[u], rm.points[v], cnt)
    S = np.repeat(ss.sigma, 48, axis=0)
    P = np.repeat(ss.prior, 48, axis=0)
    X = S[:, :2, :2]
    kw = _screening(risk, 1.5 * np.linalg.norm(g - s) / step, obs.L)
    m_obs = initial_masses(obs, rm.points[u], X)
    empty = Obstacles(np.zeros((0, 3, 2)))
    m_none = StepMasses(np.zeros((48, 0)), np.zeros((48, 0)), np.zeros((48, 0)))
    reps = 5 if quick else 20
    runs = {
        "belief propagation alone  ": lambda: extend(loop, empty, S, P, m_none, states, cnt, np.zeros((48, 0)), pairs=False),
        "+ per-step masses (Boole) ": lambda: extend(loop, obs, S, P, m_obs, states, cnt, rm.clearance[edges], pairs=False,
                                                     **kw),
        "+ pair masses (chain)     ": lambda: extend(loop, obs, S, P, m_obs, states, cnt, rm.clearance[edges], **kw),
    }
    times = {k: (median_time(f, reps), median_cpu(f, reps)) for k, f in runs.items()}
    ext = extend(loop, obs, S, P, m_obs, states, cnt, rm.clearance[edges], **kw)
    print(f"\nper-edge cost of the bookkeeping (48 demo edges within 3 sigma of an obstacle, {cnt.mean():.1f} steps each; "
          f"{ext.kernel_masses} masses and {ext.kernel_pairs} pair masses integrated per batch):")
    (w0, c0), = [v for k, v in times.items() if k.startswith("belief")]
    for k, (w, c) in times.items():
        print(f"  {k} {1e6 * w / 48:8.0f} us/edge wall, {1e6 * c / 48:8.0f} us/edge cpu  ({c / c0:.1f}x cpu)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer workloads and repeats")
    args = ap.parse_args(argv)
    per_edge(args.quick)
    print()
    plans(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
