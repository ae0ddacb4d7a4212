"""Timing of the compiled 3D kernels (trajrisk._ck3) against today's numpy 3D
kernels, end to end, old and new in the same run.

    python benchmarks/bench_ck3.py [--quick] [--old-all]

Workloads: the ``aerial`` scenario (45 steps, two boxes, risk about 0.028)
and harder variants (noise x3; a plan clipping the first box's top;
both boxes rotated, as ``vertices:`` obstacles), then the two cases of
benchmarks/bench_3d.py (ground robot; hard AR(1)). Per workload and
kernel set: event_probabilities with pairs='none', 'consecutive', 'all'
(medians; the old code once: its all-pairs runs, tens of seconds to
minutes, only for ``aerial`` unless --old-all), and the three
bound targets from the distribution: Boole, Hunter's chain bound, all
bounds. "old" is today's code path, reached by routing the new entry points
back to it inside this script: p_t by slicing (gaussian.polytope_mass_3d on
bare vertices) and every pair by Plackett's identity in numpy
(gaussian.polytope_pair_mass_3d per obstacle pair, chunks of 8 step pairs).
Also prints the Monte Carlo time (100,000 samples) for scale.
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import yaml

import trajrisk._ck3 as ck3
import trajrisk.events as events
from trajrisk.bounds import compute_bounds
from trajrisk.estimators.monte_carlo import monte_carlo
from trajrisk.events import event_probabilities
from trajrisk.gaussian import polytope_mass_3d, polytope_pair_mass_3d
from trajrisk.scenario import parse_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_3d import distribution as ground_distribution, environment as ground_environment, hard_case  # noqa: E402
from bench_events import median_time  # noqa: E402

AERIAL = """
workspace: {low: [0, 0, 0], high: [1, 1, 1]}
obstacles:
  - box: {low: [0.3, 0.3, 0.0], high: [0.5, 0.5, 0.6]}
  - box: {low: [0.6, 0.55, 0.2], high: [0.8, 0.75, 1.0]}
plan: {waypoints: [[0.1, 0.1, 0.68], [0.86, 0.45, 0.68], [0.9, 0.9, 0.5]], step: 0.03}
noise: {Z: 5.0e-3, V: 5.0e-3}
"""


def _rotated_box(low, high, deg_z, deg_x):
    """The box's corners rotated about its centre (degrees about z, then x)."""
    low, high = np.asarray(low, float), np.asarray(high, float)
    c = 0.5 * (low + high)
    corners = np.array(np.meshgrid(*[[lo, hi] for lo, hi in zip(low, high)], indexing="ij")).reshape(3, -1).T - c
    a, b = np.radians(deg_z), np.radians(deg_x)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    return (corners @ (Rx @ Rz).T + c).round(12).tolist()


def workloads():
    base = yaml.safe_load(AERIAL)
    noise3 = yaml.safe_load(AERIAL)
    noise3["noise"] = {"Z": 1.5e-2, "V": 1.5e-2}
    clip = yaml.safe_load(AERIAL)
    clip["plan"]["waypoints"][0][2] = clip["plan"]["waypoints"][1][2] = 0.58  # 0.02 into the first box's top
    rot = yaml.safe_load(AERIAL)
    rot["obstacles"] = [{"vertices": _rotated_box([0.3, 0.3, 0.0], [0.5, 0.5, 0.6], 30, 10)},
                        {"vertices": _rotated_box([0.6, 0.55, 0.2], [0.8, 0.75, 1.0], -25, 8)}]
    out = []
    for name, spec in (("aerial", base), ("aerial noise x3", noise3), ("aerial clipping a top", clip), ("aerial rotated boxes", rot)):
        sc = parse_scenario(spec)
        out.append((name, sc.distribution(), sc.environment))
    out.append(("bench_3d ground robot", ground_distribution(), ground_environment()))
    out.append(("bench_3d hard AR(1)", *hard_case()))
    return out


def _old_pair_masses(mean, cov, obstacles, s, t, l, m, cross, tol, pl, el, singular, progress=None, chunk=8):
    """Today's 3D pairs: Plackett's identity in numpy per obstacle pair, in chunks of step pairs."""
    p, err = np.zeros(s.size), np.zeros(s.size)
    for a in range(len(obstacles)):
        for b in range(len(obstacles)):
            sel = np.flatnonzero((l == a) & (m == b))
            for k in range(0, sel.size, chunk):
                i = sel[k : k + chunk]
                p[i], err[i] = polytope_pair_mass_3d(mean[s[i]], cov[s[i]], obstacles[a], mean[t[i]], cov[t[i]], obstacles[b],
                                                     cross[i], tol=tol[i])
    return p, err, np.zeros(s.size, dtype=bool)


@contextmanager
def old_kernels():
    """Route p_t to the slicing kernel and pairs to the numpy Plackett kernel (today's code)."""
    pt, pm = events.polytope_mass_3d, ck3.pair_masses
    events.polytope_mass_3d = lambda mean, cov, ob, skip=0.0: polytope_mass_3d(mean, cov, ob.vertices)
    ck3.pair_masses = _old_pair_masses
    try:
        yield
    finally:
        events.polytope_mass_3d, ck3.pair_masses = pt, pm


def _time(fn, repeats):
    if repeats <= 1:
        t = time.perf_counter()
        fn()
        return time.perf_counter() - t
    return median_time(fn, repeats, min_seconds=0.5)


def measure(dist, env, repeats, old_all=True):
    """Seconds per task (pairs and bounds), and the events of pairs='all'."""
    res = {}
    for label, pairs, names in (("p_t", "none", ["boole"]), ("consecutive", "consecutive", ["hunter_chain"]),
                                ("all", "all", None)):
        if label == "all" and not old_all and repeats == 1:
            res[label] = res["bound " + label] = float("nan")
            continue
        res[label] = _time(lambda: event_probabilities(dist, env, pairs=pairs), repeats)
        res["bound " + label] = _time(lambda: compute_bounds(event_probabilities(dist, env, pairs=pairs), names), repeats)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the aerial workload only")
    ap.add_argument("--old-all", action="store_true", help="today's all-pairs runs for every workload (minutes each)")
    args = ap.parse_args(argv)
    cases = workloads()[:1] if args.quick else workloads()
    print(f"{'workload':24s} {'task':26s} {'old s':>9s} {'new s':>9s} {'ratio':>7s}")
    for name, dist, env in cases:
        dist.pair_cov  # the distribution's cost is not the kernels'
        ev = event_probabilities(dist, env, pairs="all")  # warm-up, and the values
        new = measure(dist, env, repeats=9)
        with old_kernels():
            old = measure(dist, env, repeats=1, old_all=args.old_all or name == "aerial")
        for key, task in (("p_t", "p_t (pairs='none')"), ("consecutive", "consecutive pairs"), ("all", "all pairs"),
                          ("bound p_t", "Boole bound"), ("bound consecutive", "Hunter chain bound"),
                          ("bound all", "all bounds")):
            print(f"{name:24s} {task:26s} {old[key]:9.4f} {new[key]:9.4f} {old[key] / new[key]:7.1f}")
        mc = _time(lambda: monte_carlo(dist, env, samples=100_000, rng=0), 1)
        b = compute_bounds(ev)
        print(f"{name:24s} max p_t {ev.p.max():.3g}; bounds {b['hunter']:.4f} (Hunter) .. {b['kuai_alajaji_takahara']:.4f} (KAT); "
              f"max error {ev.max_abs_error:.1e}; Monte Carlo 1e5 samples {mc:.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
