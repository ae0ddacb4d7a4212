"""The pair kernel with shared moment tables against the per-pair kernel, on
the same batches, in one process:

    python benchmarks/bench_pair_tables.py            # the demo at 1, 3 and 6 times its noise, and coupled axes
    python benchmarks/bench_pair_tables.py --noise 6  # one noise scale

For each plan it records the batches that ``event_probabilities`` hands to
the pair kernel (all pairs of steps), then times, interleaved and in one
thread, ``std_pair_mass`` on each batch with its ``frames`` (Mehler's series
on the tables of ``moment_tables``, docs/design.md 4.2) and without (the
per-pair paths, the baseline), and the tables themselves; per bin of the
pairs' canonical correlation r1 and a-priori order, and in all. It checks
that the two agree within the sum of their error bounds.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before the kernels read it: per-pair cost, one thread

import numpy as np
import yaml

from trajrisk import _ck
from trajrisk import events as EV
from trajrisk.scenario import bundled_path, parse_scenario


def scenario(noise, coupled=False):
    data = yaml.safe_load(bundled_path("demo").read_text())
    k = 1e-3 * noise
    data["noise"] = ({"Z": [[k, 0.6 * k], [0.6 * k, k]], "V": [[k, -0.3 * k], [-0.3 * k, 0.5 * k]]} if coupled
                     else {"Z": k, "V": k})
    return parse_scenario(data)


def batches(sc):
    """The (args, frames) of every std_pair_mass call of all pairs' event probabilities."""
    calls = []
    inner = EV.std_pair_mass

    def record(*args, frames=None, **kw):
        calls.append((args, frames))
        return inner(*args, frames=frames, **kw)

    EV.std_pair_mass = record
    try:
        EV.event_probabilities(sc.distribution(), sc.environment, pairs="all")
    finally:
        EV.std_pair_mass = inner
    return [c for c in calls if c[1] is not None]


def best(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def pq_upper(p, e):
    """The largest q (1 - q) over q in [p - e, p + e] (the kernels' pq_upper)."""
    lo, hi = np.clip(p - e, 0, 1), np.clip(p + e, 0, 1)
    return np.where((lo <= 0.5) & (hi >= 0.5), 0.25, np.where(hi < 0.5, hi * (1 - hi), lo * (1 - lo)))


def bins(K, tol, marg):
    """The pairs by canonical correlation r1 and a-priori order (the kernels' series_need)."""
    kn = np.linalg.norm(K, 2, axis=(1, 2))
    r1 = kn / np.sqrt(1 + kn**2)
    pu = np.sqrt(pq_upper(marg[0], marg[1]) * pq_upper(marg[2], marg[3]))
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(r1 * pu > 0.5 * tol, np.ceil(np.log2(0.5 * tol / pu) / np.log2(r1)), 0)
    return [("r1 <= 0.72, 0-12 orders", (r1 <= 0.72) & (need <= 12)),
            ("r1 <= 0.72, 13-24 orders", (r1 <= 0.72) & (need > 12) & (need <= 24)),
            ("r1 <= 0.72, 25-62 orders", (r1 <= 0.72) & (need > 24) & (need <= 62)),
            ("r1 <= 0.72, more orders", (r1 <= 0.72) & (need > 62)),
            ("r1 > 0.72 (Plackett)", r1 > 0.72)]


def run(label, sc, repeat):
    calls = batches(sc)
    rows = {}
    t_new = t_old = 0.0
    worst = 0.0
    for (zs, wt, K, tol, marg), (tables, ia, ib, C) in calls:
        marg = tuple(np.asarray(m) for m in marg)
        t_new += best(lambda: _ck.std_pair_mass(zs, wt, K, tol, marg, frames=(tables, ia, ib, C)), repeat)
        t_old += best(lambda: _ck.std_pair_mass(zs, wt, K, tol, marg), repeat)
        v1, e1, _ = _ck.std_pair_mass(zs, wt, K, tol, marg, frames=(tables, ia, ib, C))
        v0, e0, _ = _ck.std_pair_mass(zs, wt, K, tol, marg)
        worst = max(worst, float(np.max(np.abs(v1 - v0) / np.maximum(e1 + e0, 1e-300), initial=0.0)))
        for name, m in bins(K, tol, marg):
            k = np.flatnonzero(m)
            if k.size == 0:
                continue
            sub = (zs[k], wt[k], K[k], tol[k], tuple(x[k] for x in marg))
            a = best(lambda: _ck.std_pair_mass(*sub, frames=(tables, ia[k], ib[k], C[k])), repeat)
            b = best(lambda: _ck.std_pair_mass(*sub), repeat)
            r = rows.setdefault(name, [0, 0.0, 0.0])
            r[0] += k.size
            r[1] += a
            r[2] += b
    # the tables as the driver makes them: once per batch of pairs
    dist, env = sc.distribution(), sc.environment
    inner = _ck.moment_tables
    made = []

    def timed(*a):
        t = time.perf_counter()
        out = inner(*a)
        made.append(time.perf_counter() - t)
        return out

    EV.moment_tables = timed
    per_run = []
    try:
        for _ in range(repeat):
            made.clear()
            EV.event_probabilities(dist, env, pairs="all")
            per_run.append(sum(made))  # (all its batches: the consecutive pairs, then the others)
    finally:
        EV.moment_tables = inner
    t_tab = min(per_run)
    n = sum(len(c[0][0]) for c in calls)
    print(f"\n{label}: {n} obstacle pairs to the kernel; one thread")
    print(f"  {'pairs':28s} {'n':>6s}  {'us each, tables':>15s}  {'us each, per pair':>17s}  ratio")
    for name, (cnt, a, b) in rows.items():
        print(f"  {name:28s} {cnt:6d}  {a / cnt * 1e6:15.2f}  {b / cnt * 1e6:17.2f}  {a / b:5.2f}")
    print(f"  all: {t_new * 1e3:.1f} ms with the tables (+ {t_tab * 1e3:.1f} ms to make them) against "
          f"{t_old * 1e3:.1f} ms per pair: {(t_new + t_tab) / t_old:.2f}x; "
          f"largest |difference| / (sum of the error bounds) {worst:.2f}")
    return worst <= 1.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--noise", type=float, help="one noise scale of the demo (default: 1, 3, 6, and 3 with coupled axes)")
    ap.add_argument("--repeat", type=int, default=5, help="best of this many (default 5)")
    a = ap.parse_args(argv)
    cases = ([(f"demo x{a.noise:g}", scenario(a.noise))] if a.noise else
             [(f"demo x{k}", scenario(k)) for k in (1, 3, 6)] + [("demo x3, coupled axes", scenario(3, coupled=True))])
    ok = all([run(label, sc, a.repeat) for label, sc in cases])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
