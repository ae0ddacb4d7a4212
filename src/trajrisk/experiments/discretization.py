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
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import plotting
from ..closed_loop import closed_loop_distribution
from ..models import ground_robot
from ..plans import Plan
from . import safety_levels
from .common import as_list, evaluate_rows, label, paper_environment

__all__ = ["Config", "configure", "run", "render", "refined_distribution"]

BOUNDS = ("boole", "hunter_chain", "dawson_sankoff")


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
        Monte Carlo samples at the finest step count.
    Z, V, Q, R : float
        Model at the reference step (``plans.step``).
    """

    plans: safety_levels.Config = safety_levels.Config()
    steps: tuple = (26, 52, 103, 155, 206)
    samples: int = 100_000
    Z: float = 1e-3
    V: float = 1e-3
    Q: float = 1.0
    R: float = 1.0

    @classmethod
    def full(cls, seed: int = 0) -> "Config":
        return cls(plans=safety_levels.Config.full(seed))

    @classmethod
    def quick(cls, seed: int = 0) -> "Config":
        return cls(plans=safety_levels.Config.quick(seed), steps=(13, 26), samples=4_000)


def configure(quick: bool, seed: int) -> Config:
    return Config.quick(seed) if quick else Config.full(seed)


def refined_distribution(waypoints, T: int, step_ref: float, Z=1e-3, V=1e-3, Q=1.0, R=1.0):
    """The closed-loop distribution of the polyline resampled to T steps, with
    V, Q and R scaled per unit length (module notes)."""
    plan = Plan.from_waypoints(waypoints, steps=T)
    step = float(np.linalg.norm(np.diff(plan.states, axis=0), axis=1).mean())
    ratio = step_ref / step
    return closed_loop_distribution(ground_robot(plan, Z=Z, V=V * ratio), plan, Q=Q / ratio, R=R * ratio)


def run(config: Config, progress=None, plans: list | None = None) -> dict:
    """Bounds at every step count and Monte Carlo at the finest, per level.

    ``plans``, when given, are ``safety_levels.safe_plans(config.plans)``
    computed already.
    """
    plans = safety_levels.safe_plans(config.plans) if plans is None else plans
    env, _, _ = paper_environment()
    finest = max(config.steps)
    levels = []
    total = len(plans) * len(config.steps)
    k = 0
    for i, (alpha, res) in enumerate(zip(config.plans.levels, plans)):
        per_steps = {}
        mc = None
        for T in config.steps:
            dist = refined_distribution(res.waypoints, T, config.plans.step, config.Z, config.V, config.Q, config.R)
            samples = config.samples if T == finest else 0
            rows = evaluate_rows(dist, env, bounds=BOUNDS, samples=samples, seed=config.plans.seed + 2000 + i, tol=config.plans.tol)
            per_steps[str(T)] = {n: rows["bounds"][n]["value"] for n in BOUNDS}
            if samples:
                mc = rows["monte_carlo"]
            k += 1
            if progress:
                progress(k, total)
        levels.append({"alpha": float(alpha), "waypoints": as_list(res.waypoints), "bounds": per_steps, "monte_carlo": mc})
    return {"config": {"steps": list(config.steps), "samples": config.samples, "levels": list(config.plans.levels)}, "levels": levels}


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
    return written
