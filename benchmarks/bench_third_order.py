"""Timing of the third-order bounds (triple probabilities included) against
Hunter's bound, measured in the same run.

    python benchmarks/bench_third_order.py [--repeat N] [--quick]

(``--quick``: the demo only.)

Workloads: the bundled demo (65 positions, 7 polygons), and the demo with its
noise tripled (Z = V = 3e-3, risk about 0.41). For each: the median wall time
of Hunter's bound from the distribution (the pairs), of every bound of the
demo with triples (pairs, the union of the triples the third-order bounds
ask for, all bounds), and of each third-order bound alone; the ratio of each
to Hunter's. Target: every bound with triples under 0.15 s on the demo.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import trajrisk
from trajrisk.bounds import BOUNDS
from trajrisk.report import evaluate_distribution
from trajrisk.scenario import bundled_path


def median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def workloads():
    s = trajrisk.load_scenario("demo")
    yield "demo", s.distribution, s.environment
    text = bundled_path("demo").read_text().replace("noise: {Z: 1.0e-3, V: 1.0e-3}", "noise: {Z: 3.0e-3, V: 3.0e-3}")
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write(text)
    s3 = trajrisk.load_scenario(f.name)
    yield "demo, noise x3", s3.distribution, s3.environment


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="the demo only")
    args = ap.parse_args(argv)
    third = [n for n, b in BOUNDS.items() if b.triples is not None]
    for name, dist_fn, env in workloads():
        if args.quick and name != "demo":
            break
        # a fresh distribution each time: its pair covariances are cached on it
        run = lambda names: evaluate_distribution(dist_fn(), env, bounds=names)  # noqa: E731
        base = median_time(lambda: run(["hunter"]), args.repeat)
        every = median_time(lambda: run(list(BOUNDS)), args.repeat)
        print(f"{name}: hunter {base:.4f} s; all {len(BOUNDS)} bounds with triples {every:.4f} s ({every / base:.1f}x hunter)")
        for n in third:
            t = median_time(lambda: run([n]), args.repeat)
            print(f"    {n:16s} {t:.4f} s ({t / base:.1f}x hunter)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
