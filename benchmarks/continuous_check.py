"""Continuous-time bounds against the continuous-time Monte Carlo (the 'done when' checks).

Cases: the demo, the bundled examples (corridor, rare, the continuous-time
double integrator), the four safety-level plans and five random
environments. For each: every continuous-time bound, the continuous-time
Monte Carlo (1e5 paths) at every refinement depth, and the instants-only
Monte Carlo; for Brownian paths also step_boole and step_chain with the step
events by ``method='hybrid'`` and ``'lattice'`` (``*_hybrid``, ``*_lattice``), and, with ``--step-events``,
a Monte Carlo of the step events themselves (:func:`step_event_monte_carlo`):
Boole's and the chain bound with *exact* P(S_t) and P(S_{t-1} and S_t), the
best that any bracketing of the step probabilities can give. Writes
docs/continuous-validation.json and .md.

    python benchmarks/continuous_check.py [--samples N] [--quick] [--out docs] [--reuse-mc docs/continuous-validation.json] [--step-events]

``--reuse-mc`` recomputes the bounds only and takes the Monte Carlo of each
case from a stored run, after checking that the case is the same
distribution (its ``step_boole`` and ``step_chain``, or ``rice``, agree to
1e-9): for a change of the bounds' method, the estimates do not change.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


from trajrisk.bounds import BOUNDS
from trajrisk.continuous import step_event_probabilities
from trajrisk.estimators import continuous_monte_carlo, monte_carlo, step_event_monte_carlo
from trajrisk.report import evaluate_distribution
from trajrisk.scenario import bundled_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def cases(quick: bool):
    yield "demo", bundled_scenario("demo").distribution(), bundled_scenario("demo").environment
    for name in ("corridor", "rare", "double_integrator_ct"):
        s = load_scenario(name)
        yield name, s.distribution(), s.environment
    from trajrisk.experiments import random_environments, safety_levels
    from trajrisk.experiments.common import paper_environment
    from trajrisk.planning import PlanningError, plan_nominal, random_environment

    cfg = safety_levels.Config.quick(0) if quick else safety_levels.Config.full(0)
    env, _, _ = paper_environment()
    for alpha, res in zip(cfg.levels, safety_levels.safe_plans(cfg)):
        yield f"safety {100 * alpha:g}%", res.distribution, env
    rcfg = random_environments.Config.full(0)
    for i in range(5):
        seed = rcfg.seed * 100_003 + i
        renv, start, goal = random_environment(seed)
        try:
            res = plan_nominal(renv, start, goal, step=rcfg.step, seed=seed, iterations=rcfg.iterations, fresh_process=True)
        except PlanningError as e:
            print(f"random {i}: no plan ({e})", file=sys.stderr)
            continue
        yield f"random {i}", res.distribution, renv


def step_events(dist, env, samples, seed):
    """The exact step events' Boole and chain values (Monte Carlo), or None for smooth paths."""
    if dist.intra_step.law.path != "brownian":
        return None
    tab = step_event_monte_carlo(dist, env, samples=samples, rng=seed)
    return {"union": tab.union, "boole": tab.boole, "chain": tab.chain, "samples": samples, "seconds": tab.seconds}


def check(name, dist, env, samples, seed, stored=None, with_steps=False):
    t0 = time.perf_counter()
    rep = evaluate_distribution(dist, env, time="continuous")
    bounds = {b.name: {"kind": b.kind, "value": b.value, "seconds": b.seconds, "certified": b.certified}
              for b in rep.bounds.values()}
    if dist.intra_step.law.path == "brownian":  # the step events by method='hybrid' and 'lattice' too
        for method in ("hybrid", "lattice"):
            t1 = time.perf_counter()
            ev = step_event_probabilities(dist, env, method=method)
            sec = time.perf_counter() - t1
            for n, base in ((f"step_boole_{method}", "boole"), (f"step_chain_{method}", "hunter_chain")):
                bounds[n] = {"kind": "upper", "value": float(BOUNDS[base].func(ev)), "seconds": sec, "certified": False}
    if stored is not None:
        # the same distribution: its upper bounds, which depend on neither the grid nor the step method, agree
        keys = [k for k in ("step_boole", "step_chain", "rice") if k in bounds and k in stored["bounds"]]
        same = bool(keys) and all(abs(stored["bounds"][k]["value"] - bounds[k]["value"]) <= 1e-9 for k in keys)
        if same:
            out = dict(stored, bounds=bounds, mc_reused=True, seconds=time.perf_counter() - t0)
            if with_steps:
                out["step_events"] = step_events(dist, env, samples, seed + 2)
            return rejudge([out])[0]
        print(f"{name}: not the stored distribution; running the Monte Carlo", file=sys.stderr)
    tab = continuous_monte_carlo(dist, env, samples=samples, rng=seed)
    inst = monte_carlo(dist, env, samples=samples, rng=seed + 1)
    mc, se = tab.value(), tab.std_error()
    se_check = max(se, 1.0 / samples)  # no hit: the binomial SE estimate is 0; one hit's worth instead
    out = {
        "case": name,
        "steps": int(dist.T),
        "path": dist.intra_step.law.path,
        "bounds": bounds,
        "mc": {"value": mc, "std_error": se, "samples": samples, "skipped": tab.skipped, "seconds": tab.seconds,
               "depths": [{"depth": int(d), "low": int(tab.hits_low[d]) / samples, "up": int(tab.hits_up[d]) / samples}
                          for d in tab.depths]},
        "instants_mc": {"value": inst.value, "std_error": inst.std_error},
        "violations": [n for n, b in bounds.items()
                       if (b["kind"] == "upper" and b["value"] < mc - 4 * se_check)
                       or (b["kind"] == "lower" and b["value"] > mc + 4 * se_check)],
        "last_depth_change": abs(tab.value(-1) - tab.value(-2)),
        "seconds": time.perf_counter() - t0,
    }
    if with_steps:
        out["step_events"] = step_events(dist, env, samples, seed + 2)
    if dist.intra_step.law.path == "smooth":
        from trajrisk.continuous import rice_bound

        out["rice_grid"] = {str(K): rice_bound(dist, env, points_per_step=K)[0] for K in (4, 16, 64)}
    return out


def _exact_steps(r) -> str:
    se = r.get("step_events")
    if not se:
        return "-"
    u = se["union"][0]
    if u <= 0:
        return f"boole {se['boole'][0]:.3g}, chain {se['chain'][0]:.3g}"
    return f"boole {se['boole'][0]:.4g} ({se['boole'][0] / u:.3f}), chain {se['chain'][0]:.4g} ({se['chain'][0] / u:.3f})"


def markdown(records) -> str:
    lines = ["| case | steps | continuous MC (SE) | instants MC | upper bounds (ratio to MC) | exact step events (MC; ratio to their union) | lower bounds | MC change, last two depths | wrong side by > 4 SE |",
             "|---|---:|---|---:|---|---|---|---:|---|"]
    for r in records:
        mc, se = r["mc"]["value"], r["mc"]["std_error"]
        ups = ", ".join(f"{n} {b['value']:.4g} ({b['value'] / mc:.3f})" if mc > 0 else f"{n} {b['value']:.3g}"
                        for n, b in r["bounds"].items() if b["kind"] == "upper")
        los = ", ".join(f"{n} {b['value']:.4g}" for n, b in r["bounds"].items() if b["kind"] == "lower")
        lines.append(f"| {r['case']} | {r['steps']} | {mc:.5f} ({se:.1e}) | {r['instants_mc']['value']:.5f} | {ups} | {_exact_steps(r)} | {los} | "
                     f"{r['last_depth_change']:.1e} | {', '.join(r['violations']) or 'none'} |")
    return "\n".join(lines) + "\n"


def rejudge(records):
    """Recompute the violations of stored records with the SE floor of :func:`check`."""
    for r in records:
        mc, se = r["mc"]["value"], max(r["mc"]["std_error"], 1.0 / r["mc"]["samples"])
        r["violations"] = [n for n, b in r["bounds"].items()
                           if (b["kind"] == "upper" and b["value"] < mc - 4 * se) or (b["kind"] == "lower" and b["value"] > mc + 4 * se)]
    return records


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "docs"))
    ap.add_argument("--reuse-mc", default=None)
    ap.add_argument("--step-events", action="store_true", help="also the Monte Carlo of the exact step events")
    args = ap.parse_args(argv)
    stored = {r["case"]: r for r in json.loads(Path(args.reuse_mc).read_text())} if args.reuse_mc else {}
    records = []
    out = Path(args.out)
    for k, (name, dist, env) in enumerate(cases(args.quick)):
        r = check(name, dist, env, args.samples, seed=1000 + k, stored=stored.get(name), with_steps=args.step_events)
        records.append(r)
        print(json.dumps({"case": name, "mc": r["mc"]["value"], "se": r["mc"]["std_error"],
                          "bounds": {n: b["value"] for n, b in r["bounds"].items()}, "violations": r["violations"],
                          "rice_grid": r.get("rice_grid"), "step_events": r.get("step_events")}), flush=True)
        (out / "continuous-validation.json").write_text(json.dumps(records, indent=1))
        (out / "continuous-validation.md").write_text(markdown(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
