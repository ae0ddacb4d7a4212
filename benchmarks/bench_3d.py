"""Timing of 3D event probabilities, against the 3D p_t measured in the same run.

    python benchmarks/bench_3d.py [--quick]

Workloads: the ground robot in 3D (x_{t+1} = x_t + u_t + w_t, Z = V = 1e-3,
LQG with Q = R = 1) along a 3D plan of 21 steps that passes within about
2 standard deviations of a box and a tetrahedron; and a hard case, a dense
AR(1) trajectory of 6 steps (sd 0.08, correlation 0.95 between steps: wide
and strongly correlated) through the same kind of obstacles. p_t is the
sliced formula; each p_st is Plackett's identity over facet pairs with a 2D
pair mass per node (a nested quadrature). Prints the time of p_t, of the
consecutive pairs at tol 1e-6 and 1e-10 (--quick: the ground robot at 1e-6
only), the time per nonzero value, and the ratio to p_t; then the time and
peak memory of all pairs of the hard case at 11 steps (about a minute).
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc

import numpy as np

from trajrisk.closed_loop import closed_loop_distribution
from trajrisk.distribution import TrajectoryDistribution
from trajrisk.events import event_probabilities
from trajrisk.geometry import Environment, Polytope
from trajrisk.plans import Plan
from trajrisk.models import ground_robot

WAYPOINTS = np.array([[0.1, 0.1, 0.1], [0.5, 0.45, 0.5], [0.9, 0.9, 0.6]])


def environment() -> Environment:
    obs = [
        Polytope.box([0.25, 0.32, 0.20], [0.40, 0.42, 0.36]),  # beside the first leg
        Polytope.from_vertices([[0.62, 0.48, 0.50], [0.80, 0.56, 0.50], [0.70, 0.70, 0.52], [0.70, 0.58, 0.68]]),
    ]
    return Environment(Polytope.box([0, 0, 0], [1, 1, 1]), obs)


def distribution():
    plan = Plan.from_waypoints(WAYPOINTS, steps=20)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    return closed_loop_distribution(system, plan, Q=1.0, R=1.0)


def hard_case(T=5):
    """The AR(1) trajectory of tests/test_events.py (d = 3, rho = 0.95) of T
    steps, and a box and a tetrahedron in its way."""
    d, rho, sigma = 3, 0.95, 0.08
    rng = np.random.default_rng(0)
    t = np.arange(T + 1)
    mean = np.stack([np.linspace(0.1, 0.9, T + 1), 0.5 + 0.1 * np.sin(t), 0.5 + 0 * t], axis=1)
    s = sigma * np.sqrt(np.minimum(t, 4) / 4)
    A = rng.normal(size=(d, d)) * 0.3 + np.eye(d)
    shape = A @ A.T
    shape /= np.trace(shape) / d
    cov = np.kron(rho ** np.abs(t[:, None] - t[None, :]) * np.outer(s, s), shape)
    obs = [
        Polytope.box([0.3, 0.4, 0.4], [0.5, 0.6, 0.6]),
        Polytope.from_vertices([[0.6, 0.3, 0.3], [0.8, 0.35, 0.4], [0.7, 0.5, 0.35], [0.7, 0.4, 0.6]]),
    ]
    return TrajectoryDistribution.from_dense(mean, cov), Environment(Polytope.box([0, 0, 0], [1, 1, 1]), obs)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tol 1e-6 only")
    args = ap.parse_args(argv)
    cases = [("ground robot", distribution(), environment(), (1e-6,) if args.quick else (1e-6, 1e-10))]
    if not args.quick:
        cases.append(("hard case (AR(1))", *hard_case(), (1e-6, 1e-10)))
    for label, dist, env, tols in cases:
        dist.consecutive_cov  # the distribution's cost is not ours
        event_probabilities(dist, env, pairs="none")  # warm-up
        runs = [timed(lambda: event_probabilities(dist, env, pairs="none")) for _ in range(5)]
        ev0, t_p = runs[0][0], float(np.median([r[1] for r in runs]))
        print(f"{label}: 3D, {dist.steps} steps, {len(env.obstacles)} obstacles: p_t {t_p * 1e3:.1f} ms, max p_t {ev0.p.max():.3g}")
        for tol in tols:
            ev, t = timed(lambda: event_probabilities(dist, env, pairs="consecutive", tol=tol))
            nz = int(np.count_nonzero(ev.p_consecutive > 0))
            print(f"  consecutive pairs, tol {tol:g}: {t:.2f} s ({t / t_p:.0f}x p_t), {nz} nonzero values, "
                  f"{t / max(nz, 1):.2f} s per value, max error bound {ev.p_consecutive_err.max():.1e}")
    if not args.quick:
        # all pairs of the hard case, 11 steps: the memory the chunked kernel
        # needs (numpy allocations, by tracemalloc; before chunking, 7.5 GB RSS)
        dist, env = hard_case(T=10)
        tracemalloc.start()
        ev, t = timed(lambda: event_probabilities(dist, env, pairs="all"))
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        print(f"hard case, {dist.steps} steps, all pairs: {t:.1f} s, peak {peak:.0f} MB, "
              f"max error bound {ev.p_pair_err.max():.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
