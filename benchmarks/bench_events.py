"""Timing of event_probabilities: medians, and ratios against a naive baseline
measured in the same run.

    python benchmarks/bench_events.py [--quick]

Workloads: the paper-like example (2D ground robot, LQG tracker, Z = V = 1e-3,
Q = R = 1, 6 polygon obstacles in the unit square, a plan passing near 3 of
them) at step 0.02 (~60 steps), and the same plan at 206 and 1000 steps.
Baseline (the paper's method, Appendix): scipy.stats.multivariate_normal.cdf
of the constraint Gaussian h = A x - b ~ N(A m - b, A X A^T) on the positive
orthant, per step and obstacle, and of the stacked constraints per pair of
steps and pair of obstacles, on a reduced workload (20 steps, 2 obstacles).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy.stats import multivariate_normal

from trajrisk.closed_loop import closed_loop_distribution
from trajrisk.events import event_probabilities
from trajrisk.geometry import Environment, Polytope
from trajrisk.plans import Plan
from trajrisk.models import ground_robot

WAYPOINTS = np.array([[0.08, 0.1], [0.45, 0.42], [0.62, 0.75], [0.92, 0.9]])


def environment() -> Environment:
    """6 obstacles; three pass within 2-3 sigma of the plan, three are far."""
    obs = [
        Polytope.box([0.15, 0.30], [0.27, 0.42]),  # left of the first leg, ~2 sigma
        Polytope.from_vertices([[0.48, 0.32], [0.60, 0.36], [0.53, 0.44]]),  # right of the first leg
        Polytope.box([0.66, 0.60], [0.80, 0.72]),  # right of the second leg
        Polytope.box([0.08, 0.70], [0.22, 0.88]),
        Polytope.from_vertices([[0.75, 0.10], [0.90, 0.12], [0.88, 0.28], [0.74, 0.24]]),
        Polytope.box([0.35, 0.85], [0.50, 0.95]),
    ]
    return Environment(Polytope.box([0, 0], [1, 1]), obs)


def distribution(steps: int | None = None, step: float | None = None):
    plan = Plan.from_waypoints(WAYPOINTS, step=step) if steps is None else Plan.from_waypoints(WAYPOINTS, steps=steps)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    return closed_loop_distribution(system, plan, Q=1.0, R=1.0)


def median_time(fn, repeats: int, setup=None, min_seconds: float = 0.3) -> float:
    """Median wall time of ``fn()`` (or ``fn(setup())``, setup untimed) over
    at least ``repeats`` calls and as many more as fit in ``min_seconds``
    (setups included; up to 1000 calls), so that a millisecond workload gets
    hundreds of samples and one stall of this shared machine does not move
    its median. One untimed warm-up call first (a cold process pays lazy
    imports, allocator growth and a CPU clock still ramping up: measured up
    to 1.5x on the first calls here)."""
    return interleaved_medians({"fn": fn}, repeats, setup, min_seconds)["fn"]


def interleaved_medians(fns: dict, repeats: int, setup=None, min_seconds: float = 0.3) -> dict:
    """:func:`median_time` of each of ``fns`` (name -> fn), the calls taken
    in turns (one of each per round, the order of a round rotating) for at
    least ``repeats`` rounds and as many more as fit in ``min_seconds`` per
    function (setups included), so that a slow spell of this shared machine
    falls on every function alike and a ratio between two of them does not
    depend on when each was measured (a spell of a few seconds moved a 3x
    ratio to 4.4x when they were timed one after the other)."""
    names = list(fns)
    for n in names:
        fns[n]() if setup is None else fns[n](setup())
    ts = {n: [] for n in names}
    rounds = 0
    start = time.perf_counter()
    while rounds < repeats or (time.perf_counter() - start < min_seconds * len(names) and rounds < 1000):
        for n in names[rounds % len(names):] + names[: rounds % len(names)]:
            arg = setup() if setup is not None else None
            t = time.perf_counter()
            fns[n]() if setup is None else fns[n](arg)
            ts[n].append(time.perf_counter() - t)
        rounds += 1
    return {n: float(np.median(v)) for n, v in ts.items()}


def naive(dist, env) -> tuple[np.ndarray, np.ndarray]:
    """The paper's method with scipy's mvn cdf (randomized QMC, default abseps 1e-5)."""
    T1 = dist.steps
    mean, X = dist.mean, dist.marginal_cov
    obs = env.obstacles

    def orthant(hm, H):
        if np.allclose(H, 0):
            return float(np.all(hm >= 0))
        return float(multivariate_normal(mean=-hm, cov=H, allow_singular=True).cdf(np.zeros(hm.size)))

    p = np.zeros(T1)
    for t in range(T1):
        for ob in obs:
            p[t] += orthant(ob.A @ mean[t] - ob.b, ob.A @ X[t] @ ob.A.T)
    P = np.diag(p)
    for s in range(T1):
        for t in range(s + 1, T1):
            Cst = dist.cov(s, t)
            for a in obs:
                for b in obs:
                    A = np.zeros((len(a.b) + len(b.b), 4))
                    A[: len(a.b), :2] = a.A
                    A[len(a.b):, 2:] = b.A
                    C = np.block([[X[s], Cst], [Cst.T, X[t]]])
                    hm = np.concatenate([a.A @ mean[s] - a.b, b.A @ mean[t] - b.b])
                    P[s, t] += orthant(hm, A @ C @ A.T)
            P[t, s] = P[s, t]
    return p, P


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, skip the 1000-step case")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    env = environment()
    rows = []

    d60 = distribution(step=0.02)
    _ = d60.pair_cov  # the distribution's cost is not ours: build it before timing
    for pairs, target in (("all", 0.040), ("consecutive", 0.003), ("none", None)):
        t = median_time(lambda: event_probabilities(d60, env, pairs=pairs), reps)
        rows.append((f"paper-like, {d60.steps} steps, pairs={pairs}", t, target))
    ep60 = event_probabilities(d60, env, pairs="all")

    cases = [(206, 0.3, 0.010)] + ([] if args.quick else [(1000, 2.0, 0.050)])
    for n, t_all, t_cons in cases:
        d = distribution(steps=n - 1)
        _ = d.pair_cov
        rows.append((f"{d.steps} steps, pairs=all", median_time(lambda: event_probabilities(d, env, pairs="all"), max(1, reps // 3)), t_all))
        rows.append((f"{d.steps} steps, pairs=consecutive", median_time(lambda: event_probabilities(d, env, pairs="consecutive"), reps), t_cons))

    # baseline on the reduced workload: 20 steps, the 2 obstacles nearest the plan
    d20 = distribution(steps=19)
    env2 = Environment(env.workspace, env.obstacles[:2])
    _ = d20.pair_cov
    t_ours = median_time(lambda: event_probabilities(d20, env2, pairs="all"), reps)
    t0 = time.perf_counter()
    p_naive, P_naive = naive(d20, env2)
    t_naive = time.perf_counter() - t0
    ep20 = event_probabilities(d20, env2, pairs="all")

    print(f"{'workload':48s} {'median s':>10s} {'target s':>9s}  ok")
    for name, t, target in rows:
        ok = "" if target is None else ("yes" if t <= target else "NO")
        tgt = "" if target is None else f"{target:9.3f}"
        print(f"{name:48s} {t:10.4f} {tgt:>9s}  {ok}")
    print()
    print(f"reduced workload (20 steps, 2 obstacles, all pairs): ours {t_ours:.4f} s, naive mvn.cdf {t_naive:.2f} s, "
          f"ratio {t_naive / t_ours:.0f}x (target >= 1000x)")
    print(f"  max |naive - ours|: p {np.abs(p_naive - ep20.p).max():.2e}, p_st {np.abs(P_naive - ep20.p_pair).max():.2e}; "
          f"our reported max error bound {ep20.max_abs_error:.2e}")
    print(f"paper-like: sum p_t = {ep60.p.sum():.6g}, max p_t = {ep60.p.max():.3g}, max error bound {ep60.max_abs_error:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
