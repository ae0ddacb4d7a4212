"""All cross-covariances of a long plan: TrajectoryDistribution.pair_cov and
cov_rows against the lag-by-lag recursion they replaced, in the same run.

    python benchmarks/bench_pair_cov.py [--steps 1000] [--repeat 3]

The ``cluttered`` workload of benchmarks/run.py resampled to T steps. The
baseline is the former construction (per lag k, a batched product of T - k
small matrices and a fancy-indexed scatter); both results must be equal.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402


def lag_recursion(d):
    T1, dim = d.steps, d.dim
    P, idx = d.position_map, np.arange(T1)
    out = np.empty((T1, T1, dim, dim))
    out[idx, idx] = d.marginal_cov
    R = d.state_cov @ P.T
    for k in range(1, T1):
        R = d.transition[k - 1 :] @ R[:-1]
        lagged = P @ R
        s = idx[: T1 - k]
        out[s + k, s] = lagged
        out[s, s + k] = np.swapaxes(lagged, 1, 2)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    wl = {w.name: w for w in run.workloads()}["cluttered"]
    t_new, t_old, t_rows = [], [], []
    for _ in range(a.repeat):
        d = wl.make(a.steps)
        t0 = time.perf_counter()
        new = d.pair_cov
        t_new.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        old = lag_recursion(d)
        t_old.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for s0 in range(0, d.steps, 128):
            d.cov_rows(s0, min(s0 + 128, d.steps))
        t_rows.append(time.perf_counter() - t0)
        assert np.array_equal(new, old)
    m = statistics.median
    print(f"{a.steps} steps: pair_cov {m(t_new):.3f} s, lag recursion (baseline) {m(t_old):.3f} s, "
          f"ratio {m(t_old) / m(t_new):.1f}x; cov_rows over all 128-row blocks {m(t_rows):.3f} s; results equal")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
