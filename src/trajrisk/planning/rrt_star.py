"""RRT* in a 2D workspace with OMPL, with exact segment collision checking.

The planner is OMPL's ``RRTstar`` (Karaman and Frazzoli, "Sampling-based
algorithms for optimal motion planning", IJRR 2011) minimising path length.
Validity is checked exactly: a Python :class:`ompl.base.MotionValidator`
tests whole segments against the polygons (with an optional clearance), not
only sampled states along them, and the returned polyline is verified again
with :meth:`trajrisk.geometry.Environment.segments_free`.

Reproducibility
---------------
OMPL draws every planner's and sampler's seed from one process-wide seed
generator that can be seeded only once, before its first random number
(``ompl.util.RNG.setSeed``); the bindings do not let a planner or a state
sampler be given its own generator. Hence:

* in a fresh process, ``rrt_star(..., seed=s)`` seeds OMPL with ``s`` and a
  given sequence of calls is reproducible run after run (the CLI case);
* within one process only the first seed takes effect, and later calls draw
  from the continuing stream;
* ``fresh_process=True`` runs the OMPL part in a newly spawned interpreter
  (about 0.5 s overhead) so that the same seed gives the same plan whatever
  ran before in the calling process.

The termination is by iteration count (a counter in a
``PlannerTerminationCondition`` callable), with a wall-time cap as a safety
net only; hitting the cap makes the result depend on the machine's speed.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from ..geometry import Environment

__all__ = ["PlanningError", "rrt_star", "ClearanceChecker", "shortcut"]


class PlanningError(ValueError):
    """A plan could not be found (invalid start or goal, no path, budget exhausted)."""


# ----------------------------------------------------------------- geometry
class ClearanceChecker:
    """Exact point and segment tests against an environment's 2D polygons.

    A point is valid when it lies in the workspace, outside every (closed)
    obstacle and, when ``clearance > 0``, at Euclidean distance at least
    ``clearance`` from every obstacle. A segment is valid when both ends are
    and, with ``clearance > 0``, its distance to every obstacle is at least
    ``clearance`` (without clearance: it does not touch any obstacle). The
    segment-polygon distance is the minimum over the polygon's edges of the
    segment-segment distance, exact for disjoint convex polygons.

    Parameters
    ----------
    environment : Environment
        A 2D environment.
    clearance : float
        Required distance to the obstacles, >= 0.
    """

    def __init__(self, environment: Environment, clearance: float = 0.0):
        if environment.dim != 2:
            raise ValueError(f"environment: planning is 2D only, got dimension {environment.dim}")
        clearance = float(clearance)
        if not np.isfinite(clearance) or clearance < 0:
            raise ValueError(f"clearance: must be a non-negative number, got {clearance}")
        self.environment = environment
        self.clearance = clearance
        obs = environment.obstacles
        if obs:
            self._e0 = np.concatenate([o.vertices for o in obs])
            self._e1 = np.concatenate([np.roll(o.vertices, -1, axis=0) for o in obs])
            self._A = np.concatenate([o.A for o in obs])
            self._b = np.concatenate([o.b for o in obs])
            counts = np.array([len(o.b) for o in obs])
            self._starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        else:
            self._e0 = np.zeros((0, 2))
        self._d = self._e1 - self._e0 if obs else np.zeros((0, 2))
        self._dd = np.einsum("ij,ij->i", self._d, self._d) if obs else np.zeros(0)
        ws = environment.workspace
        self._lo = ws.vertices.min(axis=0)
        self._hi = ws.vertices.max(axis=0)
        # an axis-aligned box workspace needs only the bounds test
        self._box = len(ws.vertices) == 4 and bool(
            np.all(np.isclose(ws.vertices, self._lo) | np.isclose(ws.vertices, self._hi))
        )

    # distances --------------------------------------------------------
    def inside(self, points) -> np.ndarray:
        """Whether each point (shape (n, 2)) lies in some closed obstacle. Shape (n,)."""
        x = np.atleast_2d(np.asarray(points, dtype=float))
        if len(self._e0) == 0:
            return np.zeros(len(x), dtype=bool)
        g = x @ self._A.T - self._b  # (n, M)
        return np.any(np.minimum.reduceat(g, self._starts, axis=1) >= 0, axis=1)

    def distance(self, points) -> np.ndarray:
        """Euclidean distance from each point (n, 2) to the nearest obstacle
        boundary (0 inside is not distinguished: combine with :meth:`inside`).
        Shape (n,); inf without obstacles."""
        x = np.atleast_2d(np.asarray(points, dtype=float))
        if len(self._e0) == 0:
            return np.full(len(x), np.inf)
        rel = x[:, None, :] - self._e0[None]  # (n, E, 2)
        s = np.clip(np.einsum("nei,ei->ne", rel, self._d) / self._dd, 0.0, 1.0)
        diff = rel - s[..., None] * self._d
        return np.sqrt(np.min(np.einsum("nei,nei->ne", diff, diff), axis=1))

    def clearance_of(self, points) -> np.ndarray:
        """Signed clearance: distance to the obstacles, negative (-0.0 or
        less) inside one. Shape (n,)."""
        d = self.distance(points)
        return np.where(self.inside(points), -d, d)

    def segment_distance(self, p, q) -> float:
        """Distance from segment p-q (each shape (2,)) to the nearest obstacle
        edge; 0 when it crosses or touches one."""
        if len(self._e0) == 0:
            return np.inf
        p = np.asarray(p, dtype=float)
        q = np.asarray(q, dtype=float)
        a0, d = self._e0, self._d
        u = q - p
        # intersection by orientations (collinear overlap counts as touching)
        w0 = a0 - p
        w1 = self._e1 - p
        o1 = u[0] * w0[:, 1] - u[1] * w0[:, 0]
        o2 = u[0] * w1[:, 1] - u[1] * w1[:, 0]
        pa = p - a0
        qa = q - a0
        o3 = d[:, 0] * pa[:, 1] - d[:, 1] * pa[:, 0]
        o4 = d[:, 0] * qa[:, 1] - d[:, 1] * qa[:, 0]
        if ((o1 * o2 <= 0) & (o3 * o4 <= 0)).any():
            return 0.0
        if self.clearance <= 0:
            return np.inf  # only "does not touch" matters; the exact distance is not needed
        # endpoints of the segment to the edges
        best = np.inf
        for x in (p, q):
            rel = x - a0
            s = np.clip(np.einsum("ei,ei->e", rel, d) / self._dd, 0.0, 1.0)
            diff = rel - s[:, None] * d
            best = min(best, float(np.min(np.einsum("ei,ei->e", diff, diff))))
        # edge endpoints to the segment
        uu = float(u @ u)
        if uu > 0:
            s = np.clip((w0 @ u) / uu, 0.0, 1.0)
            diff = w0 - s[:, None] * u
            best = min(best, float(np.min(np.einsum("ei,ei->e", diff, diff))))
        return float(np.sqrt(best))

    # validity -----------------------------------------------------------
    def in_workspace(self, x) -> bool:
        """Whether the point ``x`` (2,) lies in the workspace."""
        x0, x1 = float(x[0]), float(x[1])
        if not (self._lo[0] <= x0 <= self._hi[0] and self._lo[1] <= x1 <= self._hi[1]):
            return False
        return self._box or bool(self.environment.in_workspace(np.array([x0, x1])))

    def point_valid(self, x) -> bool:
        """Workspace, outside obstacles and clearance. ``x`` shape (2,)."""
        if not self.in_workspace(x):
            return False
        if len(self._e0) == 0:
            return True
        xa = np.array([[float(x[0]), float(x[1])]])
        if self.inside(xa)[0]:
            return False
        return self.clearance <= 0 or bool(self.distance(xa)[0] >= self.clearance)

    def segment_valid(self, p, q) -> bool:
        """Whether the segment p-q is valid (ends and whole segment)."""
        if not (self.in_workspace(p) and self.in_workspace(q)):
            return False
        if len(self._e0) == 0:
            return True
        pq = np.array([[float(p[0]), float(p[1])], [float(q[0]), float(q[1])]])
        if self.inside(pq).any():
            return False
        dist = self.segment_distance(pq[0], pq[1])
        return dist >= self.clearance if self.clearance > 0 else dist > 0

    def polyline_valid(self, points) -> bool:
        """Every vertex and segment of a polyline (k, 2) valid; also checked
        with the environment's exact segment test."""
        pts = np.asarray(points, dtype=float)
        if not all(self.point_valid(x) for x in pts):
            return False
        if not np.all(self.environment.segments_free(pts[:-1], pts[1:])):
            return False
        return all(self.segment_valid(pts[i], pts[i + 1]) for i in range(len(pts) - 1))


def _greedy(pts: np.ndarray, checker: ClearanceChecker) -> np.ndarray:
    out = [pts[0]]
    i, k = 0, len(pts)
    while i < k - 1:
        j = k - 1
        while j > i + 1 and not checker.segment_valid(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)


def _densify(pts: np.ndarray, spacing: float) -> np.ndarray:
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        s = np.arange(1, n + 1)[:, None] / n
        seg = a + s * (b - a)
        seg[-1] = b  # exactly, so that the ends are kept bit for bit
        out.append(seg)
    return np.concatenate(out)


def shortcut(points: np.ndarray, checker: ClearanceChecker, spacing: float = 0.02, passes: int = 2) -> np.ndarray:
    """Deterministic shortcutting of a valid polyline.

    A greedy pass keeps, from each kept vertex, the farthest later vertex
    reachable by a valid straight segment; then the polyline is subdivided
    at ``spacing`` and the greedy pass repeated (``passes`` times), which
    pulls it taut around the (inflated) obstacles. Each pass gives a valid
    polyline no longer than its input (a pass whose result is longer is
    discarded), with the same first and last points.

    Parameters
    ----------
    points : ndarray, shape (k, 2)
        A polyline whose segments are valid for ``checker``.
    checker : ClearanceChecker
    spacing : float
        Subdivision length between the passes.
    passes : int
        Number of subdivide-and-shortcut passes after the first greedy pass.

    Returns
    -------
    ndarray, shape (k', 2)
    """

    def length(p):
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    best = _greedy(np.asarray(points, dtype=float), checker)
    for _ in range(passes):
        cand = _greedy(_densify(best, spacing), checker)
        if length(cand) >= length(best) - 1e-12:
            break
        best = cand
    return best


# --------------------------------------------------------------------- OMPL
_SEEDED: list = []  # the seed given to OMPL in this process, if any


def _seed_ompl(seed: int) -> None:
    import ompl.util as ou

    if _SEEDED:
        return  # OMPL accepts one seed per process; later calls would only log an error
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % (2**32 - 1) + 1)  # OMPL wants a positive seed
    finally:
        ou.setLogLevel(level)
    _SEEDED.append(int(seed))


def _solve_ompl(
    checker: ClearanceChecker,
    start: np.ndarray,
    goal: np.ndarray,
    seed: int,
    iterations: int,
    time_limit: float,
    goal_bias: float,
    max_range: float | None,
) -> tuple[np.ndarray | None, str]:
    """One RRT* run. Returns (polyline or None, status string)."""
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_NONE)
    _seed_ompl(seed)

    class _Motion(ob.MotionValidator):
        def __init__(self, si, chk):
            super().__init__(si)
            self._chk = chk

        def checkMotion(self, s1, s2):  # noqa: N802 (OMPL's name)
            return self._chk.segment_valid((s1[0], s1[1]), (s2[0], s2[1]))

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for i in range(2):
        bounds.setLow(i, float(checker._lo[i]))
        bounds.setHigh(i, float(checker._hi[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: checker.point_valid((s[0], s[1])))
    si = ss.getSpaceInformation()
    motion = _Motion(si, checker)
    si.setMotionValidator(motion)
    s_state = space.allocState()
    g_state = space.allocState()
    for i in range(2):
        s_state[i] = float(start[i])
        g_state[i] = float(goal[i])
    ss.setStartAndGoalStates(s_state, g_state, 1e-9)
    objective = ob.PathLengthOptimizationObjective(si)
    ss.setOptimizationObjective(objective)
    planner = og.RRTstar(si)
    planner.setGoalBias(float(goal_bias))
    if max_range is not None:
        planner.setRange(float(max_range))
    ss.setPlanner(planner)

    count = [0]
    deadline = time.perf_counter() + float(time_limit)
    timed_out = [False]

    def stop() -> bool:
        count[0] += 1
        if count[0] > iterations:
            return True
        if time.perf_counter() > deadline:
            timed_out[0] = True
            return True
        return False

    ptc = ob.PlannerTerminationCondition(stop)
    path = None
    try:
        ss.solve(ptc)
        if ss.haveExactSolutionPath():
            p = ss.getSolutionPath()
            path = np.array([[p.getState(i)[0], p.getState(i)[1]] for i in range(p.getStateCount())])
            del p
        status = "timeout" if timed_out[0] else "iterations"
    finally:
        ss.clear()
        # release every OMPL object before returning (nanobind reports leaks at exit otherwise)
        del ptc, planner, objective, motion, s_state, g_state, si, ss, bounds, space
    return path, status


def check_endpoints(checker: "ClearanceChecker", start: np.ndarray, goal: np.ndarray):
    """Raise PlanningError unless start and goal are finite 2D points in the
    workspace and outside every obstacle; returns ``[("start", start), ("goal", goal)]``."""
    pts = [("start", start), ("goal", goal)]
    for name, x in pts:
        if x.shape != (2,) or not np.all(np.isfinite(x)):
            raise PlanningError(f"{name}: expected two finite coordinates, got {x!r}")
        if not checker.in_workspace(x):
            raise PlanningError(f"{name} {x.tolist()} is outside the workspace")
        if checker.inside(x[None])[0]:
            raise PlanningError(f"{name} {x.tolist()} is inside an obstacle")
    return pts


def _rrt_star_local(environment, start, goal, clearance, seed, iterations, time_limit, goal_bias, max_range, simplify):
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    checker = ClearanceChecker(environment, clearance)
    for name, x in check_endpoints(checker, start, goal):
        if clearance > 0 and checker.distance(x[None])[0] < clearance:
            raise PlanningError(
                f"{name} {x.tolist()} is {checker.distance(x[None])[0]:.4g} from an obstacle, "
                f"less than the required clearance {clearance:.4g}"
            )
    if np.allclose(start, goal, rtol=0, atol=1e-12):
        raise PlanningError("start and goal coincide")
    if checker.segment_valid(start, goal):
        return np.array([start, goal])
    path, status = _solve_ompl(checker, start, goal, seed, iterations, time_limit, goal_bias, max_range)
    if path is None:
        if status == "timeout":
            raise PlanningError(
                f"RRT*: no path found before the time limit of {time_limit:g} s "
                f"(iteration budget {iterations}, clearance {clearance:.4g})"
            )
        raise PlanningError(
            f"RRT*: no path found within the iteration budget of {iterations} "
            f"(clearance {clearance:.4g}); the goal may be unreachable"
        )
    path[0], path[-1] = start, goal
    if not checker.polyline_valid(path):  # cannot happen with the exact motion validator; kept as a guard
        raise PlanningError("RRT*: the returned path failed the exact segment check")
    if simplify:
        path = shortcut(path, checker)
    return path


def rrt_star(
    environment: Environment,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    clearance: float = 0.0,
    seed: int = 0,
    iterations: int = 3000,
    time_limit: float = 60.0,
    goal_bias: float = 0.05,
    max_range: float | None = None,
    simplify: bool = True,
    fresh_process: bool = False,
) -> np.ndarray:
    """Shortest-path RRT* between two points of a 2D environment.

    Parameters
    ----------
    environment : Environment
        2D workspace (its bounding box is the sampling domain; a non-box
        workspace is also checked point-wise) and convex polygon obstacles.
    start, goal : array_like, shape (2,)
    clearance : float
        Minimum Euclidean distance of the path (vertices and segments) to
        every obstacle; 0 asks only that the path does not touch them.
    seed : int
        OMPL's seed (see the module notes: one seed per process unless
        ``fresh_process``).
    iterations : int
        Iteration budget of RRT* (it keeps improving the path until then).
    time_limit : float
        Wall-time cap in seconds, a safety net only: the iteration budget
        ends a run (a cap that a loaded machine reaches would make the path
        depend on the load, not only on the seed).
    goal_bias : float
        Probability of sampling the goal.
    max_range : float, optional
        RRT*'s extension length; OMPL's default (0.2 of the workspace
        diagonal) if None.
    simplify : bool
        Apply the deterministic greedy :func:`shortcut` to the result.
    fresh_process : bool
        Run OMPL in a newly spawned interpreter so that the result depends
        only on the arguments (reproducible within one process).

    Returns
    -------
    ndarray, shape (k, 2)
        The polyline from ``start`` to ``goal``, k >= 2; each vertex and
        segment satisfies the clearance exactly. A straight segment is
        returned without running OMPL when it is valid.

    Raises
    ------
    PlanningError
        Start or goal outside the workspace, inside an obstacle or closer
        than ``clearance`` to one; no path within the budget.
    """
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ValueError(f"iterations: must be a positive integer, got {iterations!r}")
    args = (environment, start, goal, float(clearance), int(seed), int(iterations), float(time_limit),
            float(goal_bias), max_range, bool(simplify))
    if not fresh_process:
        return _rrt_star_local(*args)
    return _run_fresh(args)


def _run_fresh(args: tuple) -> np.ndarray:
    """Run :func:`_rrt_star_local` in a new interpreter (fresh OMPL seed
    generator); arguments and result travel pickled over stdin/stdout."""
    import pickle
    import subprocess
    import sys

    code = "from trajrisk.planning.rrt_star import _child_main; _child_main()"
    proc = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(args), capture_output=True, check=False)
    if proc.returncode != 0 or not proc.stdout:
        raise RuntimeError(f"rrt_star: the planning subprocess failed: {proc.stderr.decode(errors='replace')[-2000:]}")
    kind, value = pickle.loads(proc.stdout)
    if kind == "error":
        raise PlanningError(value)
    return value


def _child_main() -> None:  # pragma: no cover - runs in the subprocess
    import pickle
    import sys

    args = pickle.loads(sys.stdin.buffer.read())
    try:
        out = ("ok", _rrt_star_local(*args))
    except PlanningError as err:
        out = ("error", str(err))
    sys.stdout.buffer.write(pickle.dumps(out))
    sys.stdout.buffer.flush()
