"""Timing of the 3D p_t with the mean near a polytope's facet plane, edge
or vertex, against the same mass with the mean 0.1 away, in the same run.

    python benchmarks/bench_3d_boundary.py

Within 1e-13 to 1e-8 of a facet's plane (beside the box, above a face, on
an edge's line, at a vertex), the first factor of an edge integrand
(_ck3._mass3) is a difference of two numbers near 1/2 that keeps only its
last digits; its panels were bisected to depth 30 while the estimate sat
at that rounding, and one mass took up to 28 s. Prints each case's median
time and its ratio to the baseline.
"""

from __future__ import annotations

import time

import numpy as np

from trajrisk.gaussian import polytope_mass_3d
from trajrisk.geometry import Polytope

BOX = Polytope.box([0.3, 0.3, 0.0], [0.5, 0.5, 0.6])
S = np.diag([0.05, 0.05, 0.05]) ** 2
CASES = {"beside, on the top plane": [0.2, 0.4, 0.6], "above the top face": [0.4, 0.4, 0.6],
         "on an edge's line": [0.2, 0.3, 0.6], "at a vertex": [0.3, 0.3, 0.6]}


def median_time(m, repeat=5):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        polytope_mass_3d(np.asarray(m, float)[None], S[None], BOX)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def main():
    print(f"{'case':28s} {'offset':>8s} {'median s':>10s} {'ratio':>8s}")
    for name, m in CASES.items():
        base = median_time(np.add(m, [0, 0, 0.1]))
        for dz in (1e-13, 1e-10, 1e-8):
            t = median_time(np.add(m, [0, 0, dz]))
            print(f"{name:28s} {dz:8.0e} {t:10.4f} {t / base:7.1f}x")
        print(f"{name:28s} {'0.1':>8s} {base:10.4f} {'(base)':>8s}")


if __name__ == "__main__":
    main()
