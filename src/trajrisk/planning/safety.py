"""The instantaneous safety criterion and plans that satisfy it.

At level alpha, a plan is *instantaneously safe* when at every step t the
confidence ellipse

    E_t = {x : (x - x_t^plan)^T X_t^{-1} (x - x_t^plan) <= chi2_d^{-1}(alpha)}

meets no obstacle (Pedram, Funada and Tanaka, "Rationally inattentive path
planning via RRT*", ACC 2021; used by Patil and Tanaka, Sec. IV). The check
is exact: in whitened coordinates z = X_t^{-1/2} (x - x_t^plan) the ellipse is
the disc of radius r = sqrt(chi2_d^{-1}(alpha)) and each polygon stays a
convex polygon, so the Mahalanobis distance from the plan to the polygon is
the Euclidean distance from the origin to the whitened polygon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..closed_loop import Execution
from ..distribution import TrajectoryDistribution
from ..geometry import Environment, Polytope
from ..plans import Plan
from .rrt_star import ClearanceChecker, PlanningError, check_endpoints, rrt_star

__all__ = [
    "confidence_radius",
    "mahalanobis_distances",
    "safety_margins",
    "is_safe",
    "PlanResult",
    "plan_safe",
    "plan_nominal",
]


def confidence_radius(alpha: float, d: int = 2) -> float:
    """r = sqrt(chi2_d^{-1}(alpha)): the ellipse's radius in Mahalanobis units."""
    alpha = float(alpha)
    if not 0 < alpha < 1:
        raise ValueError(f"alpha: must lie in (0, 1), got {alpha}")
    # chi2_d^{-1}(alpha) = 2 P^{-1}(d/2, alpha), what scipy.stats.chi2.ppf computes; imported
    # here, not at the top: the planner's fresh processes import this package and need neither
    from scipy.special import gammaincinv

    return float(np.sqrt(2.0 * gammaincinv(0.5 * d, alpha)))


def _origin_to_polygons(w: np.ndarray) -> np.ndarray:
    """Signed distance from the origin to convex ccw polygons.

    w : (n, k, 2) vertices. Positive outside (Euclidean distance), negative
    inside (minus the distance to the boundary). Shape (n,)."""
    e = np.roll(w, -1, axis=1) - w  # (n, k, 2)
    ee = np.einsum("nki,nki->nk", e, e)
    # left-of-edge value of the origin: cross(e, 0 - w) / |e| (>= 0 inside for ccw)
    side = (e[..., 0] * (-w[..., 1]) - e[..., 1] * (-w[..., 0])) / np.sqrt(ee)
    inside = np.all(side >= 0, axis=1)
    s = np.clip(np.einsum("nki,nki->nk", -w, e) / ee, 0.0, 1.0)
    diff = w + s[..., None] * e
    dist = np.sqrt(np.min(np.einsum("nki,nki->nk", diff, diff), axis=1))
    return np.where(inside, -np.min(side, axis=1), dist)


def _line_interval(m: np.ndarray, u: np.ndarray, ob: Polytope):
    """Interval {s : m + s u in ob} for one point m (2,) and direction u (2,)."""
    g0 = ob.A @ m - ob.b
    dg = ob.A @ u
    lo, hi = -np.inf, np.inf
    for g, dgi in zip(g0, dg):
        if dgi > 0:
            lo = max(lo, -g / dgi)
        elif dgi < 0:
            hi = min(hi, -g / dgi)
        elif g < 0:
            return None
    return (lo, hi) if lo <= hi else None


def mahalanobis_distances(mean, cov, polytope: Polytope, rank_tol: float = 1e-12) -> np.ndarray:
    """Signed Mahalanobis distance from each mean to a convex polygon.

    delta_t = min over x in P of sqrt((x - m_t)^T X_t^{-1} (x - m_t)) when
    m_t is outside P, and minus the Mahalanobis distance to P's boundary
    when it is inside. For a singular X_t the distance is taken in its range
    (infinite in the null directions): with X_t = 0 it is +inf outside and
    -inf inside; with rank 1 the degenerate ellipse is a segment along the
    eigenvector and the distance is measured along that line.

    Parameters
    ----------
    mean : array_like, shape (n, 2)
    cov : array_like, shape (n, 2, 2)
        Symmetric positive semidefinite.
    polytope : Polytope
        A 2D convex polygon.
    rank_tol : float
        Eigenvalues below ``rank_tol`` times the largest eigenvalue over the
        stack (or exactly 0) count as zero.

    Returns
    -------
    ndarray, shape (n,)
    """
    m = np.atleast_2d(np.asarray(mean, dtype=float))
    X = np.asarray(cov, dtype=float).reshape(-1, 2, 2)
    if m.shape[1] != 2 or polytope.dim != 2:
        raise ValueError("mahalanobis_distances: the exact check is implemented for d = 2")
    n = len(m)
    lam, U = np.linalg.eigh(0.5 * (X + np.swapaxes(X, 1, 2)))
    scale = max(float(lam.max(initial=0.0)), np.finfo(float).tiny)
    zero = lam <= rank_tol * scale
    rank = 2 - zero.sum(axis=1)
    out = np.empty(n)
    full = rank == 2
    if np.any(full):
        # symmetric whitening X^{-1/2} keeps the orientation (ccw stays ccw)
        Wi = (U[full] / np.sqrt(lam[full])[:, None, :]) @ np.swapaxes(U[full], 1, 2)
        w = np.einsum("nij,nkj->nki", Wi, polytope.vertices[None] - m[full][:, None, :])
        out[full] = _origin_to_polygons(w)
    for t in np.flatnonzero(~full):
        inside = bool(polytope.contains(m[t]))
        if rank[t] == 0:
            out[t] = -np.inf if inside else np.inf
            continue
        j = int(np.argmax(lam[t]))
        u = U[t][:, j] * np.sqrt(lam[t][j])  # one Mahalanobis unit along the range
        iv = _line_interval(m[t], u, polytope)
        if iv is None:
            out[t] = np.inf
        elif iv[0] <= 0 <= iv[1]:
            out[t] = -min(-iv[0], iv[1])
        else:
            out[t] = min(abs(iv[0]), abs(iv[1]))
    return out


def safety_margins(distribution: TrajectoryDistribution, environment: Environment, alpha: float) -> np.ndarray:
    """Per-step margin of the instantaneous safety criterion at level alpha.

    margin_t = min over obstacles of delta_t - r, with delta_t the signed
    Mahalanobis distance from x_t^plan to the obstacle under X_t (see
    :func:`mahalanobis_distances`) and r = sqrt(chi2_2^{-1}(alpha)). The
    ellipse of step t meets no obstacle iff margin_t > 0 (exactly: the
    closed ellipse and the closed polygon are disjoint).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        2D positions: ``mean`` (T+1, 2), ``marginal_cov`` (T+1, 2, 2).
    environment : Environment
    alpha : float
        Safety level in (0, 1).

    Returns
    -------
    ndarray, shape (T+1,)
        +inf where there are no obstacles (or X_t = 0 and the plan is outside).
    """
    r = confidence_radius(alpha, distribution.dim)
    m = distribution.mean
    X = distribution.marginal_cov
    delta = np.full(len(m), np.inf)
    for ob in environment.obstacles:
        delta = np.minimum(delta, mahalanobis_distances(m, X, ob))
    return delta - r


def is_safe(distribution: TrajectoryDistribution, environment: Environment, alpha: float) -> bool:
    """Whether every step's alpha-confidence ellipse misses every obstacle."""
    return bool(np.all(safety_margins(distribution, environment, alpha) > 0))


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned trajectory and how it was obtained.

    Attributes
    ----------
    waypoints : ndarray, shape (k, 2)
        The planner's polyline; ``Plan.from_waypoints(waypoints, step=step)``
        gives ``plan`` again.
    step : float
        The resampling step.
    plan : Plan
        The resampled plan, states (T+1, 2).
    distribution : TrajectoryDistribution
        Its closed-loop distribution under the given execution.
    alpha : float or None
        The safety level (None for a nominal plan).
    margins : ndarray, shape (T+1,) or None
        :func:`safety_margins` of the plan (None for a nominal plan).
    clearance : float
        The Euclidean clearance the planner was asked for.
    attempts : int
        Planner runs used.
    """

    waypoints: np.ndarray
    step: float
    plan: Plan
    distribution: TrajectoryDistribution
    alpha: float | None
    margins: np.ndarray | None
    clearance: float
    attempts: int


def _nominally_free(environment: Environment, states: np.ndarray) -> bool:
    return bool(
        not np.any(environment.in_collision(states))
        and np.all(environment.segments_free(states[:-1], states[1:]))
    )


def _sigma_max(distribution: TrajectoryDistribution) -> float:
    return float(np.sqrt(np.linalg.eigvalsh(distribution.marginal_cov).max()))


def _check_execution(execution: Execution | None) -> Execution:
    if execution is None:
        return Execution()
    if not isinstance(execution, Execution):
        raise ValueError(f"execution: expected an Execution (trajrisk.closed_loop.Execution), got {type(execution).__name__}")
    if execution.model.type.state_dim is None:
        raise ValueError(f"execution: planning needs a model whose state is the position, not {execution.model.kind!r}")
    return execution


def _check_step(step: float) -> float:
    step = float(step)
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"step: must be a positive number, got {step}")
    return step


def plan_safe(
    environment: Environment,
    start,
    goal,
    alpha: float,
    step: float = 0.02,
    execution: Execution | None = None,
    *,
    seed: int = 0,
    iterations: int = 2000,
    time_limit: float = 60.0,
    max_attempts: int = 6,
    fresh_process: bool = False,
) -> PlanResult:
    """A shortest-path plan that satisfies the instantaneous safety criterion.

    The obstacles are inflated by the radius of the largest confidence
    ellipse along the horizon, c = r sqrt(max_t lambda_max(X_t)), and RRT*
    (path length, exact segment clearance) plans against them; since the
    resampled states lie on the polyline, every ellipse then misses every
    obstacle. X_t depends on the plan, so c starts from the X_t of a
    straight reference plan and is raised to the resampled plan's own value
    (times 1.01) until the plan passes the exact check
    :func:`safety_margins` (and the nominal check of states and segments).
    The clearance is at least step / 2, which keeps the resampled chords
    (cutting the polyline's corners) off the obstacles. A planner run that
    finds no path is retried with the next seed.

    Parameters
    ----------
    environment : Environment
        2D environment.
    start, goal : array_like, shape (2,)
    alpha : float
        Safety level in (0, 1).
    step : float
        Largest resampling step (``Plan.from_waypoints(step=...)``).
    execution : Execution, optional
        The robot model, its noise and the LQG weights (the paper's ground
        robot with the scenario defaults if None); its state must be the
        position.
    seed : int
        OMPL seed of the first run (see :mod:`trajrisk.planning.rrt_star`).
    iterations, time_limit : int, float
        Budget of each RRT* run.
    max_attempts : int
        Planner runs allowed in all.
    fresh_process : bool
        Run OMPL in fresh processes (reproducible within one process).

    Returns
    -------
    PlanResult
        With ``margins > 0`` at every step.

    Raises
    ------
    PlanningError
        Invalid start or goal, or no plan passing the check within the budget.
    """
    r = confidence_radius(alpha)
    step = _check_step(step)
    execution = _check_execution(execution)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    _check_endpoints(environment, start, goal)
    # reference: a straight plan at least twice as long as the start-goal distance
    length = max(2.0 * float(np.linalg.norm(goal - start)), 4 * step)
    ref = Plan.from_waypoints(np.array([start, start + [length, 0.0]]), step=step)
    clearance = max(1.01 * r * _sigma_max(execution.distribution(ref)), 0.5 * step * 1.001)
    attempts, run_seed, last = 0, int(seed), "no attempt"
    while attempts < max_attempts:
        wp, used, run_seed, last = _find_path(environment, start, goal, clearance, run_seed, max_attempts - attempts,
                                              last, iterations=iterations, time_limit=time_limit,
                                              fresh_process=fresh_process)
        attempts += used
        if wp is None:
            break
        plan = _resample(wp, step)
        dist = execution.distribution(plan)
        margins = safety_margins(dist, environment, alpha)
        if np.all(margins > 0) and _nominally_free(environment, plan.states):
            return PlanResult(wp, step, plan, dist, float(alpha), margins, clearance, attempts)
        needed = 1.01 * r * _sigma_max(dist)
        last = (f"the plan at clearance {clearance:.4g} failed the exact check "
                f"(min margin {margins.min():.3g}); raising the clearance")
        clearance = max(clearance * 1.01, needed)
    raise PlanningError(
        f"plan_safe: no plan satisfying the safety criterion at alpha = {alpha:g} after {attempts} "
        f"planner runs (last: {last})"
    )


def plan_nominal(
    environment: Environment,
    start,
    goal,
    step: float = 0.02,
    seed: int = 0,
    execution: Execution | None = None,
    *,
    clearance: float | None = None,
    iterations: int = 2000,
    time_limit: float = 60.0,
    max_attempts: int = 4,
    fresh_process: bool = False,
) -> PlanResult:
    """A nominally safe shortest-path plan (paper, Sec. IV, the 100-trajectory study).

    Only the planned positions and the segments between them are
    collision-free (checked exactly after resampling). RRT* keeps a
    clearance of ``step / 2`` by default, the least that keeps the
    resampled chords off the obstacles whatever the corner.

    Parameters
    ----------
    environment : Environment
    start, goal : array_like, shape (2,)
    step : float
        Largest resampling step.
    seed : int
        OMPL seed of the first run; a run that finds no path is retried with the next seed.
    execution : Execution, optional
        The model of the returned distribution (the paper's ground robot if None).
    clearance : float, optional
        Euclidean clearance of the polyline; ``step / 2`` (times 1.001) if None.
    iterations, time_limit, max_attempts, fresh_process
        As in :func:`plan_safe`.

    Returns
    -------
    PlanResult
        ``alpha`` and ``margins`` are None.
    """
    step = _check_step(step)
    execution = _check_execution(execution)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    _check_endpoints(environment, start, goal)
    clearance = 0.5 * step * 1.001 if clearance is None else float(clearance)
    attempts, run_seed, last = 0, int(seed), "no attempt"
    while attempts < max_attempts:
        wp, used, run_seed, last = _find_path(environment, start, goal, clearance, run_seed, max_attempts - attempts,
                                              last, iterations=iterations, time_limit=time_limit,
                                              fresh_process=fresh_process)
        attempts += used
        if wp is None:
            break
        plan = _resample(wp, step)
        if _nominally_free(environment, plan.states):
            return PlanResult(wp, step, plan, execution.distribution(plan), None, None,
                              clearance, attempts)
        last = f"the resampled plan at clearance {clearance:.4g} hit an obstacle"
        clearance = max(2 * clearance, 0.5 * step * 1.001)
    raise PlanningError(f"plan_nominal: no collision-free plan after {attempts} planner runs (last: {last})")


def _find_path(environment, start, goal, clearance, seed, budget, last, **rrt_kwargs):
    """RRT* with seeds seed, seed + 1, ... until one finds a path, at most
    ``budget`` runs. Returns (waypoints or None, runs used, the seed that
    found it, the last failure message)."""
    used = 0
    while used < budget:
        used += 1
        try:
            return rrt_star(environment, start, goal, clearance=clearance, seed=seed, **rrt_kwargs), used, seed, last
        except PlanningError as err:
            if "no path found" not in str(err):
                raise
            last = str(err)
            seed += 1
    return None, used, seed, last


def _resample(waypoints: np.ndarray, step: float) -> Plan:
    length = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    if step > length:
        return Plan.from_waypoints(waypoints, steps=1)
    return Plan.from_waypoints(waypoints, step=step)


def _check_endpoints(environment: Environment, start: np.ndarray, goal: np.ndarray) -> None:
    check_endpoints(ClearanceChecker(environment, 0.0), start, goal)
