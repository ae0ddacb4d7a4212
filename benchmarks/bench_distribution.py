"""Build time and peak memory of a long-horizon closed-loop distribution (a 2000-step double integrator).

    python benchmarks/bench_distribution.py [--steps 2000]

A time-varying 4-state double integrator (position = first two states, C
measures position only) over T steps: LQR and Kalman gains, the augmented
system, marginals by recursion and all consecutive cross-covariances.
Baseline in the same run: the dense N diag(Wbar) N^T of the paper on a horizon
short enough to build (T = 200), per step.
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.linalg import block_diag

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import double_integrator  # noqa: E402

from trajrisk.closed_loop import augmented_system, closed_loop_distribution  # noqa: E402
from trajrisk.lqg import lqg_tracker  # noqa: E402


def build(T):
    system, plan = double_integrator(T)
    dist = closed_loop_distribution(system, plan, Q=1.0, R=0.5)
    dist.consecutive_cov
    return dist


def dense(T):
    system, plan = double_integrator(T)
    tracker = lqg_tracker(system, Q=1.0, R=0.5)
    Abar, Wbar = augmented_system(system, tracker)
    N = Abar.shape[1]
    Nm = np.zeros(((T + 1) * N, T * N))
    for t in range(1, T + 1):
        M = np.eye(N)
        for s in range(t - 1, -1, -1):
            Nm[t * N : (t + 1) * N, s * N : (s + 1) * N] = M
            M = M @ Abar[s]
    return Nm @ block_diag(*Wbar) @ Nm.T


def measure(f, T, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(T)
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    f(T)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return float(np.median(times)), peak / 2**20


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    t_ours, mem_ours = measure(build, args.steps, args.repeat)
    t_dense, mem_dense = measure(dense, 200, 1)
    print(f"{'workload':48s} {'median s':>10s} {'peak MB':>9s} {'s/step':>10s}")
    print(f"{f'recursion, T={args.steps}, consecutive covariances':48s} {t_ours:10.4f} {mem_ours:9.1f} {t_ours / args.steps:10.2e}")
    print(f"{'baseline: dense N diag(Wbar) N^T, T=200':48s} {t_dense:10.4f} {mem_dense:9.1f} {t_dense / 200:10.2e}")
    print(f"per-step ratio dense / recursion: {(t_dense / 200) / (t_ours / args.steps):.0f}x")
    print(f"targets: T=2000 under 1 s and 200 MB -> {'met' if t_ours < 1 and mem_ours < 200 else 'NOT met'}")


if __name__ == "__main__":
    main()
