"""Experiment 1 (paper, Sec. IV, Figs. 2-3): plans at instantaneous safety levels.

One environment (the demo's unit square with seven polygons), RRT* plans
whose every confidence ellipse at level alpha misses the obstacles
(Pedram et al. 2021), for alpha = 25, 50, 75 and 99 %; every bound and
Monte Carlo (1e5 samples) for each plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from .. import plotting
from ..parallel import SerialExecutor
from ..planning import confidence_radius, plan_safe
from .common import PLANNER_TIME_LIMIT, RARE, as_list, evaluate_rows, label, paper_environment

__all__ = ["Config", "configure", "run", "render", "safe_plans", "plan_level", "evaluate_level"]


@dataclass(frozen=True)
class Config:
    """What the experiment runs.

    Attributes
    ----------
    levels : tuple of float
        Instantaneous safety levels.
    step : float
        Step length of the plans.
    samples : int
        Monte Carlo samples per plan.
    seed : int
        Seed of the planner (level i uses seed + i) and of Monte Carlo.
    iterations : int
        RRT* iterations per planner run.
    tol : float
        Accuracy of each event probability (the bounds stay valid at any
        tolerance; the quick versions use a coarser one).
    """

    levels: tuple = (0.25, 0.5, 0.75, 0.99)
    step: float = 0.02
    samples: int = 100_000
    seed: int = 0
    iterations: int = 2000
    tol: float = 1e-10

    @classmethod
    def full(cls, seed: int = 0) -> "Config":
        return cls(seed=seed)

    @classmethod
    def quick(cls, seed: int = 0) -> "Config":
        return cls(seed=seed, samples=4_000, iterations=800, step=0.03, tol=1e-7)


def plan_level(config: Config, i: int):
    """The plan at level ``config.levels[i]`` (planner seed ``config.seed + i``,
    in a fresh process: the same plan wherever and whenever it runs)."""
    env, start, goal = paper_environment()
    return plan_safe(env, start, goal, config.levels[i], step=config.step, seed=config.seed + i, iterations=config.iterations,
                     time_limit=PLANNER_TIME_LIMIT, fresh_process=True)


def safe_plans(config: Config, progress=None, executor=None) -> list:
    """The plans at each level: list of PlanResult (from :func:`plan_safe`),
    planned on ``executor`` (a :mod:`trajrisk.parallel` executor; default:
    here, one after another)."""
    ex = executor if executor is not None else SerialExecutor()
    out: dict[int, object] = {}
    for k, res in ex.imap(partial(plan_level, config), range(len(config.levels))):
        out[k] = res
        if progress:
            progress(len(out), len(config.levels))
    return [out[k] for k in range(len(config.levels))]


def evaluate_level(config: Config, i: int, plan=None) -> dict:
    """Level ``i``'s record: its plan (:func:`plan_level` unless given), every
    bound, Monte Carlo (seed ``config.seed + 1000 + i``) and, where the risk
    is rare, importance sampling."""
    alpha = config.levels[i]
    res = plan_level(config, i) if plan is None else plan
    env, _, _ = paper_environment()
    dist = res.distribution
    rows = evaluate_rows(dist, env, samples=config.samples, seed=config.seed + 1000 + i, tol=config.tol, rare_reference=True)
    return {
        "alpha": float(alpha),
        "steps": int(dist.T),  # T, as in Plan.from_waypoints(steps=T)
        "waypoints": as_list(res.waypoints),
        "mean": as_list(dist.mean),
        "covs": as_list(dist.marginal_cov),
        "min_margin": float(np.min(res.margins)),
        **rows,
    }


def _evaluate_item(config: Config, item: tuple) -> dict:
    i, plan = item
    return evaluate_level(config, i, plan)


def run(config: Config, progress=None, plans: list | None = None, executor=None) -> dict:
    """Plan at each level, then bound and simulate each plan.

    ``plans``, when given, are :func:`safe_plans` of ``config`` computed
    already (they depend on the configuration and the seed only).
    ``executor`` (a :mod:`trajrisk.parallel` executor; default: here, one
    after another) runs one level per unit; the values do not depend on it.

    Returns
    -------
    dict
        ``levels``: one record per level with its waypoints, planned positions
        ``mean`` (T+1, 2), covariances ``covs`` (T+1, 2, 2), ``bounds`` and
        ``monte_carlo``, ``importance_sampling`` and ``reference`` (see
        :func:`evaluate_rows`: the reference is importance sampling where
        the risk is below 1e-2); ``config``.
    """
    ex = executor if executor is not None else SerialExecutor()
    n = len(config.levels)
    items = [(i, None if plans is None else plans[i]) for i in range(n)]
    records: dict[int, dict] = {}
    for k, rec in ex.imap(partial(_evaluate_item, config), items):
        records[k] = rec
        if progress:
            progress(len(records), n)
    return {"config": config.__dict__ | {"levels": list(config.levels)}, "levels": [records[i] for i in range(n)]}


def render(data: dict, out_dir) -> list[Path]:
    """Fig. 2 (four panels of plans with their ellipses), Fig. 3 (bounds
    against the safety level) and a CSV of every value."""
    out_dir = Path(out_dir)
    env, _, _ = paper_environment()
    recs = data["levels"]
    panels = [
        {
            "mean": np.array(r["mean"]),
            "covs": np.array(r["covs"]),
            "radius": confidence_radius(r["alpha"]),
            "title": f"({'abcd'[i] if i < 4 else i}) {100 * r['alpha']:g}% confidence ellipses, {r['steps']} steps",
        }
        for i, r in enumerate(recs)
    ]
    fig = plotting.plan_panels(env, panels, "Plans with the instantaneous safety criterion (RRT*)")
    p_plans = out_dir / "safety-levels-plans.png"
    plotting.save_figure(fig, p_plans)

    x = [100 * r["alpha"] for r in recs]
    series = []
    for name, b in recs[0]["bounds"].items():
        series.append({"label": f"{label(name)} ({b['kind']})", "y": [r["bounds"][name]["value"] for r in recs], "kind": b["kind"]})
    if recs[0]["monte_carlo"] is not None:
        ref = [r[r.get("reference") or "monte_carlo"] for r in recs]
        rare = any(r.get("reference") == "importance_sampling" for r in recs)
        series.append(
            {
                "label": f"Monte Carlo ({ref[0]['samples']:,} samples, 95% CI)"
                + (f"; importance sampling where the risk is below {RARE:g}" if rare else ""),
                "y": [m["value"] for m in ref],
                "low": [m["low"] for m in ref],
                "high": [m["high"] for m in ref],
                "kind": "estimate",
            }
        )
    fig = plotting.lines_figure(
        x,
        series,
        "End-to-end collision probability and its bounds",
        "instantaneous safety level [%]",
        "probability of collision",
        xticks=x,
        log_panel=True,
    )
    p_bounds = out_dir / "safety-levels-bounds.png"
    plotting.save_figure(fig, p_bounds)

    rows = []
    for r in recs:
        for name, b in r["bounds"].items():
            rows.append([r["alpha"], r["steps"], name, b["kind"], repr(b["value"]), f"{b['seconds']:.6f}"])
        for est in ("monte_carlo", "importance_sampling"):
            if r.get(est) is not None:
                m = r[est]
                rows.append([r["alpha"], r["steps"], est, "estimate", repr(m["value"]), f"{m['seconds']:.6f}", m["low"], m["high"]])
    p_csv = out_dir / "safety-levels.csv"
    plotting.write_csv(p_csv, ["alpha", "steps", "bound", "kind", "value", "seconds", "ci_low", "ci_high"], rows)
    return [p_plans, p_bounds, p_csv]


def configure(quick: bool, seed: int) -> Config:
    return Config.quick(seed) if quick else Config.full(seed)

