"""Baselines for risk-bounded planning: what the paper's tools and Monte Carlo allow.

Both search a one-parameter family of RRT* plans (OMPL, exact segment
clearance, deterministic shortcutting) by bisection for the least
conservative member that meets the budget, and return the shortest plan
that met it among those tried:

* :func:`plan_safety_bisection`: the instantaneous safety criterion
  (:func:`trajrisk.planning.plan_safe`: every step's alpha-confidence ellipse
  misses the obstacles), bisecting the level alpha until the exact certified
  bound of ``evaluate`` is within the budget: the best the paper's tools allow.
* :func:`plan_inflation_mc`: MCMP style (Janson, Schmerling and Pavone,
  "Monte Carlo motion planning for robot trajectory optimization under
  uncertainty", ISRR 2015): bisecting a uniform obstacle inflation (the
  Euclidean clearance of the path) until a Monte Carlo estimate of the
  exact loop's risk is within the budget. It certifies nothing: the
  estimate can be below the budget while the risk is above it.

The levels are searched in the confidence radius r (alpha = 1 - exp(-r^2/2)
in 2D), the inflation in metres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..closed_loop import Execution
from ..estimators import monte_carlo
from ..geometry import Environment
from ..report import evaluate_distribution
from .roadmap import path_length
from .rrt_star import PlanningError
from .safety import PlanResult, plan_nominal, plan_safe

__all__ = ["BaselinePlan", "plan_safety_bisection", "plan_inflation_mc"]


@dataclass(frozen=True, eq=False)
class BaselinePlan:
    """The plan a baseline returns, and how it got there.

    Attributes
    ----------
    result : PlanResult
        The plan (``result.plan``, ``result.distribution``).
    parameter : float
        The safety level alpha, or the inflation in metres.
    value : float
        What the bisection compared with the budget: the certified bound, or
        the Monte Carlo estimate.
    length : float
        Length of the plan's states, as a polyline.
    seconds : float
        Planning time: every setting tried, its planner runs and its evaluation.
    tries : list of dict
        Each parameter tried: ``parameter``, ``value`` (inf when no plan was
        found), ``length``.
    """

    result: PlanResult
    parameter: float
    value: float
    length: float
    seconds: float
    tries: list = field(default_factory=list)


def _bisect(evaluate, lo: float, hi: float, budget: float, iterations: int, what: str):
    """Bisection on a parameter whose larger values are safer, up to where no plan exists.

    ``evaluate(x) -> (value, result, seconds)``, value inf and result None
    when no plan is found at ``x``. A setting is *feasible* (value <= budget), *risky*
    (a plan over the budget: go safer) or *empty* (no plan: go less safe).
    The upper end is tried first, then the lower end, then ``iterations``
    midpoints between the largest risky setting and the smallest feasible
    one (or the smallest empty one while none is feasible). Returns the
    shortest feasible result among those tried, and the tries.
    """
    tries, best = [], None

    def status(x):
        nonlocal best
        value, res, seconds = evaluate(x)
        length = path_length(res.plan.states) if res is not None else np.inf
        tries.append({"parameter": float(x), "value": float(value), "length": float(length), "seconds": float(seconds)})
        if res is None:
            return "empty"
        if value <= budget:
            if best is None or length < best[2]:
                best = (x, value, length, res)
            return "feasible"
        return "risky"

    def fail():
        raw = [t["value"] for t in tries if np.isfinite(t["value"])]
        found = f"; the safest plan tried is at {min(raw):.2g}" if raw else "; no plan found"
        raise PlanningError(f"{what}: no plan within the budget {budget:g}{found}")

    s_hi = status(hi)
    if s_hi == "risky":
        fail()
    feasible = hi if s_hi == "feasible" else None
    empty = hi if s_hi == "empty" else None
    s_lo = status(lo)
    if s_lo == "feasible":
        return best, tries
    risky = lo
    if s_lo == "empty":  # no plan even at the least safe setting
        fail()
    for _ in range(iterations):
        mid = 0.5 * (risky + (feasible if feasible is not None else empty))
        s = status(mid)
        if s == "feasible":
            feasible = mid
        elif s == "risky" or feasible is not None:  # (an empty midpoint below a feasible one: go safer)
            risky = mid
        else:
            empty = mid
    if best is None:
        fail()
    return best, tries


def _execution(execution):
    return Execution() if execution is None else execution


def _cached(func, cache: dict | None):
    """``func(x) -> (value, result)`` timed, and memoized in ``cache`` (shared
    by the bisections of several budgets: a setting gives the same plan for
    each); returns (value, result, seconds of the first evaluation)."""

    def run(x):
        key = float(x)
        if cache is not None and key in cache:
            return cache[key]
        t0 = time.perf_counter()
        value, res = func(x)
        out = (value, res, time.perf_counter() - t0)
        if cache is not None:
            cache[key] = out
        return out

    return run


def plan_safety_bisection(
    environment: Environment,
    start,
    goal,
    risk: float,
    *,
    bound: str = "hunter_chain",
    step: float = 0.02,
    execution: Execution | None = None,
    seed: int = 0,
    iterations: int = 2000,
    bisections: int = 6,
    radius: tuple[float, float] = (0.5, 6.0),
    fresh_process: bool = True,
    time_limit: float = 60.0,
    tol: float = 1e-10,
    cache: dict | None = None,
) -> BaselinePlan:
    """Baseline (a): the instantaneous criterion, bisecting the level until the certified bound meets the budget.

    Parameters
    ----------
    environment, start, goal, step, execution, seed, iterations, fresh_process, time_limit
        As in :func:`trajrisk.planning.plan_safe` (each level plans with the same seed).
    risk : float
        The budget.
    bound : str
        The certified bound compared with the budget.
    bisections : int
        Bisection steps after the two ends.
    radius : (float, float)
        The range of confidence radii r searched.
    tol : float
        Accuracy of the event probabilities of the certificate.
    cache : dict, optional
        Plans and values by setting, shared between calls that differ only in
        ``risk`` (each call's ``seconds`` still counts every setting it used).

    Returns
    -------
    BaselinePlan
        ``parameter`` is alpha; ``value`` the certified bound.

    Raises
    ------
    PlanningError
        If even the safest level gives no plan within the budget.
    """
    execution = _execution(execution)

    def evaluate(r):
        alpha = 1.0 - np.exp(-0.5 * r * r)
        try:
            res = plan_safe(environment, start, goal, alpha, step=step, execution=execution, seed=seed,
                            iterations=iterations, fresh_process=fresh_process, time_limit=time_limit)
        except PlanningError:
            return np.inf, None
        rep = evaluate_distribution(res.distribution, environment, bounds=[bound], tol=tol)
        return rep.bounds[bound].value, res

    best, tries = _bisect(_cached(evaluate, cache), radius[0], radius[1], risk, bisections, "safety bisection")
    for t in tries:
        t["parameter"] = float(1.0 - np.exp(-0.5 * t["parameter"] ** 2))
    r, value, length, res = best
    seconds = sum(t["seconds"] for t in tries)
    return BaselinePlan(res, float(1.0 - np.exp(-0.5 * r * r)), float(value), float(length), seconds, tries)


def plan_inflation_mc(
    environment: Environment,
    start,
    goal,
    risk: float,
    *,
    step: float = 0.02,
    execution: Execution | None = None,
    seed: int = 0,
    iterations: int = 2000,
    bisections: int = 6,
    inflation: tuple[float, float] | None = None,
    samples: int = 10_000,
    fresh_process: bool = True,
    time_limit: float = 60.0,
    cache: dict | None = None,
) -> BaselinePlan:
    """Baseline (c), MCMP style: bisecting a uniform obstacle inflation, risk by Monte Carlo.

    Parameters
    ----------
    environment, start, goal, step, execution, seed, iterations, fresh_process, time_limit
        As in :func:`trajrisk.planning.plan_nominal` (each inflation plans with the same seed).
    risk : float
        The budget, compared with the Monte Carlo estimate.
    bisections : int
        Bisection steps after the two ends.
    inflation : (float, float), optional
        The range of clearances searched; by default from ``step / 2``
        (what keeps the resampled plan off the obstacles) to 0.1.
    samples : int
        Monte Carlo samples per plan tried (seeded from ``seed``).
    cache : dict, optional
        As in :func:`plan_safety_bisection`.

    Returns
    -------
    BaselinePlan
        ``parameter`` is the clearance; ``value`` the Monte Carlo estimate.

    Raises
    ------
    PlanningError
        If even the largest inflation gives no plan within the budget.
    """
    execution = _execution(execution)
    lo, hi = inflation if inflation is not None else (0.5 * step * 1.001, 0.1)

    def evaluate(c):
        try:
            res = plan_nominal(environment, start, goal, step=step, seed=seed, execution=execution, clearance=c,
                               iterations=iterations, fresh_process=fresh_process, max_attempts=2,
                               time_limit=time_limit)
        except PlanningError:
            return np.inf, None
        est = monte_carlo(res.distribution, environment, samples=samples, rng=np.random.default_rng([seed, 7]))
        return est.value, res

    best, tries = _bisect(_cached(evaluate, cache), float(lo), float(hi), risk, bisections, "inflation bisection")
    c, value, length, res = best
    return BaselinePlan(res, float(c), float(value), float(length), sum(t["seconds"] for t in tries), tries)
