"""The freed heap kept for the next call (trajrisk._ck._heap): page faults
and time per call of all pairs on hard x6, with the pad (the default)
against without it (TRAJRISK_HEAP_PAD=0), each in its own process, in
turns.

    python benchmarks/bench_heap.py

Prints per setting the median wall, user and system time and the minor
page faults of one call of ``event_probabilities(pairs="all")``, and the
ratio of the medians (without / with).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
import run
from trajrisk.events import event_probabilities
wl = [w for w in run.workloads() if w.name == "hard x6"][0]
out = []
for _ in range(12):
    d = wl.make(); d.pair_cov
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t = time.perf_counter(); event_probabilities(d, wl.env, pairs="all"); dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    out.append((dt, r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime, r1.ru_minflt - r0.ru_minflt))
print(json.dumps(out[3:]))
"""


def main() -> int:
    here = os.path.dirname(os.path.abspath(__file__))
    runs: dict[str, list] = {"with the pad": [], "TRAJRISK_HEAP_PAD=0": []}
    for _ in range(3):
        for name in runs:
            env = dict(os.environ)
            env.pop("MALLOC_TOP_PAD_", None)
            if name != "with the pad":
                env["TRAJRISK_HEAP_PAD"] = "0"
            else:
                env.pop("TRAJRISK_HEAP_PAD", None)
            res = subprocess.run([sys.executable, "-c", _CHILD, here], env=env, capture_output=True, text=True, check=True)
            runs[name] += json.loads(res.stdout.strip().splitlines()[-1])
    med = {}
    for name, rows in runs.items():
        a = np.array(rows)
        med[name] = np.median(a, axis=0)
        wall, user, sys_, flt = med[name]
        print(f"{name:22s} wall {wall * 1e3:6.1f} ms  user {user * 1e3:6.1f} ms  system {sys_ * 1e3:5.1f} ms  "
              f"faults {flt:7.0f} per call")
    a, b = med["TRAJRISK_HEAP_PAD=0"], med["with the pad"]
    print(f"without / with: wall {a[0] / b[0]:.2f}x, faults {a[3]:.0f} vs {b[3]:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
