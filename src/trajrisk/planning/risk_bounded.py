"""Risk-bounded planning: the shortest plan whose end-to-end risk is certified below a budget.

:func:`plan_risk_bounded` answers "the shortest path from start to goal whose
probability of collision, start to goal, is at most ``risk``, with a proof":

1. **Roadmap** (:mod:`trajrisk.planning.roadmap`): ``samples`` uniform
   samples of the free space, joined within the PRM* radius, and corner
   samples off every obstacle vertex at clearances from 0.4 to 4.8 times
   the loop's steady-state standard deviation, joined by free segments up to
   0.35 of the workspace long.
2. **Search with the risk inside** (:mod:`trajrisk.planning.search`): A* on
   length over labels (path, belief, bound); each edge's new steps add the
   chain bound's terms p_t - p_{t-1,t} under the causal loop of
   :mod:`trajrisk.planning.belief` (stationary LQR, forward Kalman filter)
   with the kernels of ``evaluate`` at the safe ends of their errors; labels
   over the budget or dominated are dropped. A path that reaches the goal is
   certified by the exact loop of ``evaluate`` (finite-horizon LQG, the
   chosen bound) before it becomes the incumbent.
3. **Shortcutting** (:mod:`trajrisk.planning.smoothing`) within the budget,
   under the loop of ``evaluate``.
4. **Certificate**: ``evaluate_distribution(execution.distribution(plan),
   environment)`` with every bound; the plan is returned only if the chosen
   bound is at most ``risk``. If the search finds no certified path although
   paths reached the goal within the budget in the search (the causal loop
   was optimistic near the goal), it runs again with a tightened internal
   budget, at most ``rounds`` times.

**Continuous time** (``time='continuous'``): the certificate is the
continuous-time version of the bound (``step_chain`` for ``hunter_chain``,
``step_boole`` for ``boole``: the bound on the step events S_t, collision
at any time, :mod:`trajrisk.continuous`), in the certification of every
goal path and of the plan returned. The search still adds up the chain bound
of the instants, which the step events' bound exceeds (by 1.5 to 3 times on
plans that pass obstacle corners); the first goal paths then fail their
certificate, and the next search's internal budget is tightened by the worst
ratio seen (the loop of step 4), so that within ``rounds`` searches the
search's instants budget stands in for the continuous-time one. Shortcuts
keep the instants' bound within that internal budget, and the plan returned
is the last of them whose continuous-time bound is within ``risk``.

The chain bound is what the search adds up, for every ``bound``: Boole's sum
for ``boole``; for ``hunter``, whose tree bound needs every pair of steps
(no sum over edges), the chain bound, which is never below it, so a plan
within the budget by the chain is within it by Hunter; the certificate is
then Hunter's bound itself.

Why not OMPL's RRT*: its cost of a motion is a function of the two states,
but the belief at a vertex (and so the risk of the next edge) depends on the
whole path to it; rewiring a vertex changes the beliefs and bounds of its
whole subtree, which RRT* does not recompute; and with one parent per vertex
the shortest path to a vertex may spend the budget a later passage needs.
The label search keeps each path's own belief and bound. It needs no OMPL,
and draws every sample from ``np.random.default_rng(seed)``: the same seed
gives the same plan in any process.
"""

from __future__ import annotations

from time import perf_counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..closed_loop import Execution
from ..distribution import TrajectoryDistribution
from ..geometry import Environment
from ..plans import Plan
from ..report import RiskReport, evaluate_distribution
from .belief import Obstacles, causal_loop, extend
from .roadmap import build_roadmap, path_length, path_plan
from .rrt_star import ClearanceChecker, PlanningError, check_endpoints
from .search import label_search
from .smoothing import PathEvaluator, smooth

__all__ = ["PLANNING_BOUNDS", "CONTINUOUS_CERTIFICATES", "RiskBoundedPlan", "plan_risk_bounded", "steady_sigma"]

#: The bounds a plan can be certified by.
PLANNING_BOUNDS = ("hunter_chain", "hunter", "boole")
#: Their continuous-time versions (``time='continuous'``; Hunter's tree has none).
CONTINUOUS_CERTIFICATES = {"hunter_chain": "step_chain", "boole": "step_boole"}

#: Clearances of the roadmap's corner samples, in steady-state standard deviations.
CORNER_SIGMAS = np.array([0.4, 0.8, 1.3, 1.9, 2.7, 3.7, 4.8])


def steady_sigma(loop, step: float, steps: int = 200) -> float:
    """The steady-state standard deviation of the position under the causal
    loop: sqrt of the largest eigenvalue of X_t after ``steps`` straight steps
    of length ``step`` (the loop forgets its start within a few tens)."""
    n, d = loop.n, loop.position.shape[0]
    states = (np.arange(steps + 1)[:, None] * step * np.eye(d)[0])[None]
    from .belief import StepMasses

    none = StepMasses(np.zeros((1, 0)), np.zeros((1, 0)), np.zeros((1, 0)))
    ext = extend(loop, Obstacles(np.zeros((0, 3, 2))), np.zeros((1, 2 * n, 2 * n)), np.zeros((1, n, n)), none,
                 states, np.array([steps]), np.zeros((1, 0)), pairs=False)
    X = loop.position @ ext.sigma[0][:n, :n] @ loop.position.T
    return float(np.sqrt(np.linalg.eigvalsh(X)[-1]))


@dataclass(frozen=True, eq=False)
class RiskBoundedPlan:
    """A plan and its certificate.

    Attributes
    ----------
    waypoints : ndarray, shape (k, 2)
        The path's vertices.
    step : float
        Largest step length; ``plan`` cuts each segment into
        ``ceil(length / step)`` equal steps (:func:`trajrisk.planning.roadmap.path_plan`).
    plan : Plan
        States (T+1, 2).
    distribution : TrajectoryDistribution
        Its closed-loop distribution under the execution (``evaluate``'s loop).
    report : RiskReport
        Every bound of the plan (``evaluate_distribution``, no Monte Carlo).
    bound : str
        The bound that certifies it (``step_chain`` or ``step_boole`` in
        continuous time).
    risk : float
        The budget.
    certified : float
        ``report.bounds[bound].value``, at most ``risk``.
    length : float
        Length of the path.
    seconds : float
        Planning time, the certificate included.
    rounds : int
        Searches run (1 unless the internal budget was tightened).
    internal_budget : float
        The budget of the last search.
    stats : dict
        Roadmap and search counts, and seconds per phase.
    time : {'discrete', 'continuous'}
        Collision at the instants, or at any time.
    """

    waypoints: np.ndarray
    step: float
    plan: Plan
    distribution: TrajectoryDistribution
    report: RiskReport
    bound: str
    risk: float
    certified: float
    length: float
    seconds: float
    rounds: int
    internal_budget: float
    stats: dict = field(default_factory=dict)
    time: str = "discrete"


def _check_args(risk, bound, step, samples, rounds, time="discrete"):
    try:
        risk = float(risk)
    except (TypeError, ValueError):
        raise ValueError(f"risk: must be a number in (0, 1), got {risk!r}") from None
    if not 0 < risk < 1:
        raise ValueError(f"risk: must lie in (0, 1), got {risk:g}")
    if bound not in PLANNING_BOUNDS:
        raise ValueError(f"bound: expected one of {', '.join(PLANNING_BOUNDS)}, got {bound!r}")
    if time not in ("discrete", "continuous"):
        raise ValueError(f"time: expected 'discrete' or 'continuous', got {time!r}")
    if time == "continuous" and bound not in CONTINUOUS_CERTIFICATES:
        raise ValueError(f"bound: {bound!r} has no continuous-time version; with time 'continuous' use one of "
                         f"{', '.join(CONTINUOUS_CERTIFICATES)}")
    step = float(step)
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"step: must be a positive number, got {step}")
    for name, v in (("samples", samples), ("rounds", rounds)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name}: must be a positive integer, got {v!r}")
    return risk, step


def _screening(risk: float, T_est: float, L: int) -> dict:
    """The search's screening, scaled to the budget over a path of ``T_est``
    steps: bounded (not integrated) masses add at most 0.1 % of it, left-out
    pair terms at most 1 % (of at least 1e-6: below, pairs cost more than
    they give); each pair mass is integrated to 1e-4 of the pair floor (the
    kernels' tolerance is absolute)."""
    pair_floor = 1e-2 * max(risk, 1e-6) / T_est
    return dict(floor=1e-3 * risk / (T_est * max(L, 1)), pair_floor=pair_floor,
                tol=float(np.clip(1e-4 * pair_floor, 1e-14, 1e-9)))


def plan_risk_bounded(
    environment: Environment,
    start,
    goal,
    risk: float,
    *,
    bound: str = "hunter_chain",
    step: float = 0.02,
    execution: Execution | None = None,
    seed: int = 0,
    samples: int = 1000,
    radius: float | None = None,
    rounds: int = 3,
    smoothing: int = 12,
    tol: float = 1e-10,
    progress: Callable[[int, int], None] | None = None,
    time: str = "discrete",
) -> RiskBoundedPlan:
    """The shortest plan found whose end-to-end collision risk is certified at most ``risk``.

    Parameters
    ----------
    environment : Environment
        2D workspace and convex polygon obstacles.
    start, goal : array_like, shape (2,)
    risk : float
        The budget, in (0, 1).
    bound : {'hunter_chain', 'hunter', 'boole'}
        The upper bound that certifies the plan.
    step : float
        Largest step length of the plan.
    execution : Execution, optional
        Model, noise and LQG weights (the paper's ground robot with the
        scenario defaults if None); the state must be the position and the
        model time-invariant (:func:`trajrisk.planning.belief.causal_loop`).
    seed : int
        Seed of the roadmap samples and the shortcuts.
    samples : int
        Uniform roadmap samples (the search's size, as RRT*'s iterations),
        besides the corner samples.
    radius : float, optional
        Connection radius of the roadmap (PRM*'s by default).
    rounds : int
        Searches allowed, each with a tighter internal budget.
    smoothing : int
        Shortcuts allowed (0: none).
    tol : float
        Accuracy of the certificate's event probabilities (``evaluate``'s).
    progress : callable(done, total), optional
        Called during the search (roadmap vertices reached, of all).
    time : {'discrete', 'continuous'}
        Certify collision at the instants (the paper's) or at any time
        (module notes, "Continuous time"; the model needs an intra-step law,
        as the ground robot's).

    Returns
    -------
    RiskBoundedPlan
        ``certified <= risk``.

    Raises
    ------
    ValueError
        ``risk`` outside (0, 1), an unknown ``bound``, a bad argument.
    PlanningError
        Invalid start or goal; no path; or no plan within the budget, naming
        the smallest certified risk found.
    """
    t_start = perf_counter()
    risk, step = _check_args(risk, bound, step, samples, rounds, time)
    execution = Execution() if execution is None else execution
    if not isinstance(execution, Execution):
        raise ValueError(f"execution: expected an Execution (trajrisk.closed_loop.Execution), got {type(execution).__name__}")
    loop = causal_loop(execution, environment.dim)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    check_endpoints(ClearanceChecker(environment, 0.0), start, goal)
    if np.allclose(start, goal, rtol=0, atol=1e-12):
        raise PlanningError("start and goal coincide")
    obstacles = Obstacles.of(environment)
    pairs = bound != "boole"
    T_est = max(1.0, 1.5 * float(np.linalg.norm(goal - start)) / step)  # steps of a path 1.5 times the straight line
    kw = _screening(risk, T_est, obstacles.L)
    stats: dict = {}
    t0 = perf_counter()
    size = float(np.max(np.ptp(environment.workspace.vertices, axis=0)))
    sigma = steady_sigma(loop, step)
    roadmap = build_roadmap(environment, start, goal, samples, step, radius=radius, rng=np.random.default_rng(seed),
                            corners=sigma * CORNER_SIGMAS, visibility=0.35 * size)
    stats.update(vertices=roadmap.n, edges=roadmap.edges, radius=roadmap.radius, roadmap_seconds=perf_counter() - t0)
    check_name = "hunter_chain" if bound == "hunter" else bound  # the search's certificate: the bound it adds up
    final = bound
    if time == "continuous":
        check_name = final = CONTINUOUS_CERTIFICATES[bound]

    def value_of(dist, name) -> float:
        return evaluate_distribution(dist, environment, bounds=[name], tol=tol, time=time).bounds[name].value

    def certify(path) -> float:
        return value_of(execution.distribution(path_plan(roadmap.points[path], step)), check_name)

    t0 = perf_counter()
    internal, result, used = risk, None, 0
    for used in range(1, rounds + 1):
        result = label_search(roadmap, loop, obstacles, internal, certify, certified_budget=risk, pairs=pairs,
                              progress=progress, **kw)
        if result.path is not None or not result.failures:
            break
        optimism = max(c / max(r, 1e-300) for r, c in result.failures)
        internal = min(0.9 * internal, 0.95 * risk / optimism)
    stats.update(search=result.stats, search_seconds=perf_counter() - t0)
    if result.path is None:
        safest = label_search(roadmap, loop, obstacles, 1.0, certify, objective="risk", pairs=pairs,
                              **_screening(1e-3, T_est, obstacles.L))
        if safest.path is None:
            raise PlanningError(f"no path from start to goal in a roadmap of {samples} samples (try more samples)")
        raise PlanningError(f"no plan with risk <= {risk:.3g} within {samples} samples; "
                            f"the safest found is certified at {safest.certified:.2g}")
    waypoints = roadmap.points[result.path]
    t0 = perf_counter()
    if smoothing:
        ev = PathEvaluator(loop, environment, step, pairs=pairs, **kw)
        target = (risk if time == "discrete" else internal) * (1 - 1e-6)  # the instants' bound, the search's own
        waypoints, history = smooth(waypoints, ev, target, rng=np.random.default_rng([seed, 1]), rounds=smoothing)
    else:
        history = [waypoints]
    stats.update(smoothing_steps=len(history) - 1, smoothing_seconds=perf_counter() - t0)
    # the certificate: the last shortcut path that evaluate certifies (the search's path is)
    for w in reversed(history):
        plan = path_plan(w, step)
        dist = execution.distribution(plan)
        value = value_of(dist, final)
        if value <= risk:
            waypoints = w
            break
    else:  # pragma: no cover - the search's path is certified by the chain bound, which Hunter's never exceeds
        raise PlanningError(f"no certified plan: the search's path has {final} {value:.3g} > {risk:.3g}")
    report = evaluate_distribution(dist, environment, tol=tol, time=time)
    return RiskBoundedPlan(
        waypoints=np.array(waypoints),
        step=step,
        plan=plan,
        distribution=dist,
        report=report,
        bound=final,
        risk=risk,
        certified=float(report.bounds[final].value),
        length=path_length(waypoints),
        seconds=perf_counter() - t_start,
        rounds=used,
        internal_budget=internal,
        stats=stats,
        time=time,
    )
