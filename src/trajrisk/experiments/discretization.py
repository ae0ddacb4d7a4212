"""Experiment 3 (paper, Sec. V.A, Figs. 4-6): refining the time step.

The plans of :mod:`safety_levels` (the same polylines) are resampled at
several step counts up to 206; Boole, Hunter on the chain and Dawson-Sankoff
are computed at each, and Monte Carlo at 206 steps, against the safety level.

What is held fixed as the step shrinks: the planned path, and the
continuous-time model the discretizations come from.

* Process noise per unit length, as the paper says: W_t = |x_{t+1} - x_t| Z,
  so the noise accumulated along the path does not depend on the step.
* Measurement noise per unit length too: V_t = V * (step_ref / step_t). A
  sensor sampled k times as often with the same per-sample noise would gather
  k times the information, and the robot would track better the finer the
  discretization: the risk would change because the robot changed, not
  because the check got finer. Scaling V like a white-noise spectral density
  keeps the information per unit length fixed.
* Controller weights per unit length: Q_t = Q step_t / step_ref and
  R_t = R step_ref / step_t (u_t = v_t step_t is a displacement, so
  R |u_t|^2 = R step_ref |v_t|^2 step_t), the discretization of one
  continuous-time LQR cost.
With these, the closed loop converges to one continuous-time LQG tracker and
each discretization checks collisions of the same executed path at more
instants. At the reference step (that of the safety-levels plans) every
value equals the scenario defaults.

The second study is the one a safety engineer asks about: the controller
fixed at the paper's step (the safety-levels loop itself), and the collision
check refined from the instants to K = 2, 4, ... 64 points per step
(:func:`trajrisk.continuous.refine`: the path between the instants is the
model's Brownian bridge). Boole's and Hunter's chain bound on the refined
grid bound the risk of the grid, which grows towards the continuous-time
risk, and they grow without limit; the continuous-time bounds
(``step_boole``, ``step_chain`` on the step events, and the grid lower
bounds) bound the risk at any time, and the continuous-time Monte Carlo is
the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from .. import plotting
from ..parallel import SerialExecutor
from ..closed_loop import closed_loop_distribution
from ..models import ground_robot
from ..plans import Plan
from . import safety_levels
from ..report import evaluate_distribution
from .common import as_list, evaluate_rows, label, paper_environment

__all__ = ["Config", "configure", "run", "render", "refined_distribution", "run_refined_check"]

BOUNDS = ("boole", "hunter_chain", "dawson_sankoff")
GRID_BOUNDS = ("boole", "hunter_chain")
CONTINUOUS = ("step_boole", "step_chain", "grid_frechet")


@dataclass(frozen=True)
class Config:
    """What the experiment runs.

    Attributes
    ----------
    plans : safety_levels.Config
        The plans (their levels, step and seed).
    steps : tuple of int
        Step counts T to evaluate.
    samples : int
        Monte Carlo samples at the finest step count, and of the continuous-time Monte Carlo.
    Z, V, Q, R : float
        Model at the reference step (``plans.step``).
    points : tuple of int
        Points per step of the refined check (controller fixed).
    refined_levels : tuple of int, optional
        Indices of the levels that get the refined check (all by default).
    depth : int
        Refinement depth of the continuous-time Monte Carlo.
    """

    plans: safety_levels.Config = safety_levels.Config()
    steps: tuple = (26, 52, 103, 155, 206)
    samples: int = 100_000
    Z: float = 1e-3
    V: float = 1e-3
    Q: float = 1.0
    R: float = 1.0
    points: tuple = (1, 2, 4, 8, 16, 32, 64)
    refined_levels: tuple | None = None
    depth: int = 8

    @classmethod
    def full(cls, seed: int = 0) -> "Config":
        return cls(plans=safety_levels.Config.full(seed))

    @classmethod
    def quick(cls, seed: int = 0) -> "Config":
        return cls(plans=safety_levels.Config.quick(seed), steps=(13, 26), samples=4_000, points=(1, 2),
                   refined_levels=(3,), depth=2)


def configure(quick: bool, seed: int) -> Config:
    return Config.quick(seed) if quick else Config.full(seed)


def refined_distribution(waypoints, T: int, step_ref: float, Z=1e-3, V=1e-3, Q=1.0, R=1.0):
    """The closed-loop distribution of the polyline resampled to T steps, with
    V, Q and R scaled per unit length (module notes)."""
    plan = Plan.from_waypoints(waypoints, steps=T)
    step = float(np.linalg.norm(np.diff(plan.states, axis=0), axis=1).mean())
    ratio = step_ref / step
    return closed_loop_distribution(ground_robot(plan, Z=Z, V=V * ratio), plan, Q=Q / ratio, R=R * ratio)


def _unit(config: Config, item: tuple):
    """One unit of :func:`run`: ``("steps", i, T, waypoints)`` (the bounds at T
    steps, and Monte Carlo at the finest) or ``("refined", i, distribution)``
    (:func:`run_refined_check`). Seeds from ``config`` and ``i`` alone."""
    env, _, _ = paper_environment()
    if item[0] == "refined":
        _, i, distribution = item
        return run_refined_check(distribution, env, config, seed=config.plans.seed + 3000 + i)
    _, i, T, waypoints = item
    dist = refined_distribution(waypoints, T, config.plans.step, config.Z, config.V, config.Q, config.R)
    samples = config.samples if T == max(config.steps) else 0
    rows = evaluate_rows(dist, env, bounds=BOUNDS, samples=samples, seed=config.plans.seed + 2000 + i, tol=config.plans.tol)
    return {"bounds": {n: rows["bounds"][n]["value"] for n in BOUNDS}, "monte_carlo": rows["monte_carlo"] if samples else None}


def run(config: Config, progress=None, plans: list | None = None, executor=None) -> dict:
    """Bounds at every step count and Monte Carlo at the finest, per level.

    ``plans``, when given, are ``safety_levels.safe_plans(config.plans)``
    computed already. ``executor`` (a :mod:`trajrisk.parallel` executor;
    default: here, one after another) runs the plans, then each (level, step
    count) and each level's refined check as a unit; the values do not
    depend on it.
    """
    plans = safety_levels.safe_plans(config.plans, executor=executor) if plans is None else plans
    ex = executor if executor is not None else SerialExecutor()
    items = []
    for i, res in enumerate(plans):
        items += [("steps", i, T, res.waypoints) for T in config.steps]
        if config.refined_levels is None or i in config.refined_levels:
            items.append(("refined", i, res.distribution))
    results = {}
    for k, value in ex.imap(partial(_unit, config), items):
        results[k] = value
        if progress:
            progress(len(results), len(items))
    by_item = {item[:3] if item[0] == "steps" else item[:2]: results[k] for k, item in enumerate(items)}
    levels = []
    for i, (alpha, res) in enumerate(zip(config.plans.levels, plans)):
        per_steps = {str(T): by_item["steps", i, T]["bounds"] for T in config.steps}
        levels.append({"alpha": float(alpha), "waypoints": as_list(res.waypoints), "bounds": per_steps,
                       "monte_carlo": by_item["steps", i, max(config.steps)]["monte_carlo"],
                       "refined": by_item.get(("refined", i))})
    return {"config": {"steps": list(config.steps), "samples": config.samples, "levels": list(config.plans.levels),
                       "points": list(config.points)}, "levels": levels}


def run_refined_check(distribution, environment, config: Config, seed: int) -> dict:
    """The controller fixed, the check refined: grid bounds at each K, the
    continuous-time bounds and the continuous-time Monte Carlo (module notes)."""
    from ..continuous import refined_distribution as on_grid
    from ..estimators import continuous_monte_carlo

    grid = {}
    for K in config.points:
        rows = evaluate_rows(on_grid(distribution, K), environment, bounds=GRID_BOUNDS, tol=config.plans.tol)
        grid[str(K)] = {n: rows["bounds"][n]["value"] for n in GRID_BOUNDS}
    rep = evaluate_distribution(distribution, environment, bounds=CONTINUOUS, time="continuous", tol=config.plans.tol)
    cont = {b.name: b.value for b in rep.bounds.values()}
    tab = continuous_monte_carlo(distribution, environment, samples=config.samples, depth=config.depth, rng=seed)
    mc = {"value": tab.value(), "std_error": tab.std_error(), "samples": tab.samples,
          "depths": [tab.value(d) for d in range(len(tab.depths))]}
    return {"grid": grid, "continuous": cont, "continuous_monte_carlo": mc}


_TITLES = {
    "boole": "Boole's upper bound at different step counts",
    "hunter_chain": "Hunter's suboptimal (chain) upper bound at different step counts",
    "dawson_sankoff": "Dawson and Sankoff's lower bound at different step counts",
}


def render(data: dict, out_dir) -> list[Path]:
    """One figure per bound (the paper's Figs. 4-6) and a CSV."""
    out_dir = Path(out_dir)
    levels = data["levels"]
    x = [100 * lv["alpha"] for lv in levels]
    steps = data["config"]["steps"]
    finest = max(steps)
    written = []
    colors = plotting.step_colors(len(steps))
    for name in BOUNDS:
        kind = "lower" if name == "dawson_sankoff" else "upper"
        series = [
            {
                "label": f"{label(name)}, {T} steps",
                "y": [lv["bounds"][str(T)][name] for lv in levels],
                "kind": kind,
                "style": {"color": c},
            }
            for T, c in zip(steps, colors)
        ]
        if levels[0]["monte_carlo"] is not None:
            series.append(
                {
                    "label": f"Monte Carlo, {finest} steps ({levels[0]['monte_carlo']['samples']:,} samples, 95% CI)",
                    "y": [lv["monte_carlo"]["value"] for lv in levels],
                    "low": [lv["monte_carlo"]["low"] for lv in levels],
                    "high": [lv["monte_carlo"]["high"] for lv in levels],
                    "kind": "estimate",
                }
            )
        fig = plotting.lines_figure(
            x,
            series,
            _TITLES[name],
            "instantaneous safety level [%]",
            "probability of collision",
            xticks=x,
            log_panel=name == "dawson_sankoff",  # the paper zooms in on this one
        )
        path = out_dir / f"discretization-{name.replace('_', '-')}.png"
        plotting.save_figure(fig, path)
        written.append(path)
    rows = []
    for lv in levels:
        for T, vals in lv["bounds"].items():
            for name, v in vals.items():
                rows.append([lv["alpha"], T, name, repr(v)])
        if lv["monte_carlo"] is not None:
            m = lv["monte_carlo"]
            rows.append([lv["alpha"], finest, "monte_carlo", repr(m["value"]), m["low"], m["high"]])
    path = out_dir / "discretization.csv"
    plotting.write_csv(path, ["alpha", "steps", "bound", "value", "ci_low", "ci_high"], rows)
    written.append(path)
    written += _render_refined(data, out_dir)
    return written


def _render_refined(data: dict, out_dir: Path) -> list[Path]:
    """One figure per level: grid bounds against K, the continuous-time ones flat."""
    written, rows = [], []
    for lv in data["levels"]:
        ref = lv.get("refined")
        if ref is None:
            continue
        Ks = [int(k) for k in ref["grid"]]
        x = np.log2(Ks)
        mc = ref["continuous_monte_carlo"]
        flat = lambda v: [v] * len(Ks)  # noqa: E731
        series = [
            {"label": "Boole on the grid", "y": [ref["grid"][str(k)]["boole"] for k in Ks], "kind": "upper",
             "style": {"color": "#d62728", "linestyle": "--"}},
            {"label": "Hunter's chain on the grid", "y": [ref["grid"][str(k)]["hunter_chain"] for k in Ks], "kind": "upper",
             "style": {"color": "#ff7f0e", "linestyle": "--"}},
            {"label": "step_boole (continuous time)", "y": flat(ref["continuous"]["step_boole"]), "kind": "upper",
             "style": {"color": "#d62728"}},
            {"label": "step_chain (continuous time)", "y": flat(ref["continuous"]["step_chain"]), "kind": "upper",
             "style": {"color": "#2ca02c"}},
            {"label": "grid_frechet (continuous time, lower)", "y": flat(ref["continuous"]["grid_frechet"]), "kind": "lower",
             "style": {"color": "#1f77b4"}},
            {"label": f"continuous-time Monte Carlo ({mc['samples']:,}, +-2 SE)", "y": flat(mc["value"]),
             "low": flat(mc["value"] - 2 * mc["std_error"]), "high": flat(mc["value"] + 2 * mc["std_error"]), "kind": "estimate"},
        ]
        fig = plotting.lines_figure(x, series, f"Refining the check, controller fixed: {100 * lv['alpha']:g}% plan",
                                    "log2(points per step)", "probability of collision", xticks=x)
        path = out_dir / f"discretization-refined-{100 * lv['alpha']:g}.png"
        plotting.save_figure(fig, path)
        written.append(path)
        for k in Ks:
            for n, v in ref["grid"][str(k)].items():
                rows.append([lv["alpha"], k, f"grid_{n}", repr(v)])
        for n, v in ref["continuous"].items():
            rows.append([lv["alpha"], "", n, repr(v)])
        rows.append([lv["alpha"], "", "continuous_monte_carlo", repr(mc["value"]), repr(mc["std_error"])])
    if rows:
        path = out_dir / "discretization-refined.csv"
        plotting.write_csv(path, ["alpha", "points_per_step", "bound", "value", "std_error"], rows)
        written.append(path)
    return written
