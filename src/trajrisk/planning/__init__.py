"""Planning: RRT* with OMPL, the instantaneous safety criterion, random environments.

- :func:`rrt_star`: shortest-path RRT* (OMPL) with exact segment clearance.
- :func:`safety_margins`, :func:`is_safe`: the exact instantaneous safety
  check (Pedram et al. 2021, used by Patil and Tanaka, Sec. IV).
- :func:`plan_safe`, :func:`plan_nominal`: plans for the paper's ground robot.
- :func:`plan_risk_bounded`: the shortest plan whose end-to-end risk is
  certified below a budget (the chain bound inside the search).
- :func:`random_environment`: seeded random environments.
- :func:`scenario_dict`: a plan and its environment as a scenario-file dict;
  writing it is the CLI's job.
"""

from __future__ import annotations

import numpy as np

from ..closed_loop import Execution
from ..geometry import Environment
from ..plans import Plan
from .random_env import grid_path_exists, polygon_distance, random_environment
from .rrt_star import ClearanceChecker, PlanningError, rrt_star, shortcut
from .safety import (
    PlanResult,
    confidence_radius,
    is_safe,
    mahalanobis_distances,
    plan_nominal,
    plan_safe,
    safety_margins,
)

__all__ = [
    "PlanningError",
    "ClearanceChecker",
    "rrt_star",
    "shortcut",
    "confidence_radius",
    "mahalanobis_distances",
    "safety_margins",
    "is_safe",
    "PlanResult",
    "plan_safe",
    "plan_nominal",
    "plan_risk_bounded",
    "RiskBoundedPlan",
    "PLANNING_BOUNDS",
    "random_environment",
    "grid_path_exists",
    "polygon_distance",
    "scenario_dict",
]


# loaded on first use: the risk-bounded planner imports the bounds and
# kernels, which the RRT* child processes (that import this package) never need
_LAZY = {"plan_risk_bounded": "risk_bounded", "RiskBoundedPlan": "risk_bounded", "PLANNING_BOUNDS": "risk_bounded"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _plain(x):
    """A scalar stays a float; an array becomes nested lists of floats."""
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else arr.tolist()


def scenario_dict(
    environment: Environment,
    plan: "Plan | PlanResult | np.ndarray",
    step: float | None = None,
    execution: Execution | None = None,
    monte_carlo: dict | None = None,
) -> dict:
    """The scenario-file mapping of a plan.

    Parameters
    ----------
    environment : Environment
        2D or higher; the workspace must be an axis-aligned box.
    plan : PlanResult, Plan or array_like (k, d)
        A :class:`PlanResult` is written as ``{waypoints, step}`` (which the
        reader resamples to the same states); a :class:`Plan` as
        ``{states}``; an array as waypoints with ``step`` (required).
    step : float, optional
        Resampling step for waypoints given as an array.
    execution : Execution, optional
        The model, its noise and the LQG weights (``model``/``noise`` or
        ``system``, and ``controller``); the paper's ground robot if None.
    monte_carlo : dict, optional
        e.g. ``{"samples": 100000, "seed": 0}``.

    Returns
    -------
    dict
        Plain Python types only (floats and lists), ready for a YAML writer.
    """
    ws = environment.workspace
    lo, hi = ws.vertices.min(axis=0), ws.vertices.max(axis=0)
    corners = np.all(np.isclose(ws.vertices, lo) | np.isclose(ws.vertices, hi), axis=1)
    if len(ws.vertices) != 2 ** ws.dim or not np.all(corners):
        raise ValueError("workspace: the scenario format takes an axis-aligned box workspace")
    out: dict = {
        "workspace": {"low": _plain(lo), "high": _plain(hi)},
        "obstacles": [{"vertices": _plain(ob.vertices)} for ob in environment.obstacles],
    }
    if isinstance(plan, PlanResult):
        length = float(np.linalg.norm(np.diff(plan.waypoints, axis=0), axis=1).sum())
        if plan.step <= length:
            out["plan"] = {"waypoints": _plain(plan.waypoints), "step": float(plan.step)}
        else:
            out["plan"] = {"states": _plain(plan.plan.states)}
    elif isinstance(plan, Plan):
        out["plan"] = {"states": _plain(plan.states)}
    else:
        wp = np.asarray(plan, dtype=float)
        if wp.ndim != 2 or len(wp) < 2:
            raise ValueError(f"plan: expected waypoints of shape (k, d), k >= 2, got shape {wp.shape}")
        if step is None:
            raise ValueError("step: required with waypoints")
        out["plan"] = {"waypoints": _plain(wp), "step": float(step)}
    execution = Execution() if execution is None else execution
    model = execution.model
    params = {k: _plain(v) for k, v in model.parameters.items() if v is not None}
    if model.type.section == "noise":
        out["model"] = model.kind
        out["noise"] = params
    else:
        out[model.type.section] = params
    out["controller"] = {"Q": _plain(execution.Q), "R": _plain(execution.R)}
    if monte_carlo is not None:
        out["monte_carlo"] = dict(monte_carlo)
    return out
