"""A roadmap of the free space and the one rule that turns a path into a plan.

The risk-bounded planner (:mod:`trajrisk.planning.risk_bounded`) searches a
random geometric graph (PRM*, Karaman and Frazzoli, "Sampling-based
algorithms for optimal motion planning", IJRR 2011): uniform samples of the
free space plus the start and the goal, joined by every straight segment
shorter than the connection radius that misses the obstacles (tested exactly,
:meth:`trajrisk.geometry.Environment.segments_free`).

Shortest paths bend only at obstacle corners; a path within a risk budget
bends near them, at a distance that the budget sets corner by corner. So the
roadmap also has *corner samples* (:func:`corner_points`): on each obstacle
vertex's exterior bisector, at each of a few clearances, joined to each
other, to the start and to the goal by every free segment up to
``visibility`` long (a visibility graph of offset corners, as in the
classical shortest paths among polygons, Lozano-Perez and Wesley 1979, at
several clearances at once).

Each directed edge carries its length, its step count and its Euclidean
distance to every obstacle, which the search uses to skip Gaussian masses
that cannot matter (:mod:`trajrisk.planning.belief`).

Discretization (:func:`segment_states`, :func:`path_plan`): each segment of
a path is cut into ``ceil(length / step)`` equal steps, so the plan's states
are the path's vertices and the points between them. The search's edges and
the returned plan use this one rule, bit for bit, so the beliefs carried in
the search are those of the plan that is certified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import Environment
from ..plans import Plan
from .rrt_star import ClearanceChecker

__all__ = ["Roadmap", "build_roadmap", "corner_points", "segment_steps", "segment_states", "path_states", "path_plan",
           "segment_obstacle_distances", "path_length"]

_CHUNK = 4096  # segments per vectorized distance call (bounded work arrays)


def segment_steps(lengths, step: float) -> np.ndarray:
    """Steps of each segment: ``ceil(length / step)`` (at least 1). Shape as ``lengths``."""
    lengths = np.asarray(lengths, dtype=float)
    return np.maximum(1, np.ceil(lengths / step - 1e-9)).astype(np.intp)


def segment_states(p0: np.ndarray, p1: np.ndarray, counts: np.ndarray, kmax: int | None = None) -> np.ndarray:
    """The states of segments cut into equal steps.

    State j of segment i is ``p0[i] + (j / counts[i]) * (p1[i] - p0[i])``,
    j = 0..counts[i], its last state exactly ``p1[i]``; beyond ``counts[i]``
    the last state is repeated (padding).

    Parameters
    ----------
    p0, p1 : ndarray, shape (N, d)
    counts : ndarray of int, shape (N,)
        Steps of each segment, >= 1.
    kmax : int, optional
        Padded step count, at least ``counts.max()``.

    Returns
    -------
    ndarray, shape (N, kmax + 1, d)
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    counts = np.asarray(counts)
    kmax = int(counts.max(initial=1)) if kmax is None else int(kmax)
    j = np.minimum(np.arange(kmax + 1)[None, :], counts[:, None])  # (N, kmax+1)
    frac = j / counts[:, None]
    out = p0[:, None, :] + frac[..., None] * (p1 - p0)[:, None, :]
    last = j == counts[:, None]
    out[last] = np.repeat(p1, kmax + 1 - counts, axis=0)
    return out


def path_states(waypoints, step: float) -> np.ndarray:
    """The states of a polyline by :func:`segment_states`, shape (T+1, d):
    each segment of ``waypoints`` (k, d) in ``ceil(length / step)`` equal steps
    (zero-length segments dropped)."""
    w = np.asarray(waypoints, dtype=float)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    w = w[keep]
    if len(w) < 2:
        raise ValueError("waypoints: the path has zero length")
    counts = segment_steps(np.linalg.norm(np.diff(w, axis=0), axis=1), step)
    st = segment_states(w[:-1], w[1:], counts)
    parts = [w[:1]] + [st[i, 1 : counts[i] + 1] for i in range(len(counts))]
    return np.concatenate(parts)


def path_plan(waypoints, step: float) -> Plan:
    """The plan of a polyline (:func:`path_states`), a single-integrator :class:`Plan`."""
    return Plan.from_states(path_states(waypoints, step))


def path_length(points) -> float:
    """Length of a polyline (k, d)."""
    p = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def segment_obstacle_distances(environment: Environment, p0: np.ndarray, p1: np.ndarray, cap: float = np.inf,
                               free: bool = False) -> np.ndarray:
    """Euclidean distance from each segment p0[i]-p1[i] to each obstacle.

    The minimum over the obstacle's edges of the segment-segment distance
    (0 when the segment meets the obstacle), exact for convex polygons;
    every point of the segment is at least this far from the obstacle.

    Parameters
    ----------
    environment : Environment
        2D.
    p0, p1 : ndarray, shape (N, 2)
    cap : float
        Distances are exact up to ``cap``; beyond it, a lower bound at least
        ``cap`` (the gap between the bounding boxes) may be returned.
    free : bool
        The segments are known to miss every obstacle (skips that test).

    Returns
    -------
    ndarray, shape (N, L)
    """
    p0 = np.atleast_2d(np.asarray(p0, dtype=float))
    p1 = np.atleast_2d(np.asarray(p1, dtype=float))
    obs = environment.obstacles
    out = np.empty((len(p0), len(obs)))
    lo, hi = np.minimum(p0, p1), np.maximum(p0, p1)
    for l, ob in enumerate(obs):
        a0 = ob.vertices
        a1 = np.roll(a0, -1, axis=0)
        # the gap between bounding boxes: a lower bound of the distance
        gap = np.maximum(np.maximum(a0.min(axis=0) - hi, lo - a0.max(axis=0)), 0.0)
        out[:, l] = np.hypot(gap[:, 0], gap[:, 1])
        near = np.flatnonzero(out[:, l] < cap)
        for s in range(0, len(near), _CHUNK):
            idx = near[s : s + _CHUNK]
            out[idx, l] = _seg_seg(p0[idx], p1[idx], a0, a1)
    hit = ~environment.segments_free(p0, p1) if (len(obs) and not free) else np.zeros(len(p0), dtype=bool)
    if hit.any():  # a crossing segment: 0 to the obstacles it meets
        for l, ob in enumerate(obs):
            inside = ~Environment(environment.workspace, (ob,)).segments_free(p0[hit], p1[hit])
            out[np.flatnonzero(hit)[inside], l] = 0.0
    return out


def _point_seg(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distance from points x (N, 1, 2) to segments a-b (1, E, 2) -> (N, E)."""
    d = b - a
    dd = np.maximum(np.einsum("...i,...i->...", d, d), 1e-300)
    s = np.clip(np.einsum("...i,...i->...", x - a, d) / dd, 0.0, 1.0)
    diff = x - a - s[..., None] * d
    return np.einsum("...i,...i->...", diff, diff)


def _seg_seg(p0, p1, a0, a1) -> np.ndarray:
    """Distance from each segment p0-p1 (N, 2) to the nearest of the edges a0-a1 (E, 2), shape (N,);
    crossings are handled by the caller (0 there)."""
    P0, P1 = p0[:, None, :], p1[:, None, :]
    A0, A1 = a0[None], a1[None]
    best = np.minimum(_point_seg(P0, A0, A1), _point_seg(P1, A0, A1))
    best = np.minimum(best, _point_seg(A0, P0, P1))
    best = np.minimum(best, _point_seg(A1, P0, P1))
    return np.sqrt(best.min(axis=1))


@dataclass(frozen=True, eq=False)
class Roadmap:
    """A roadmap of directed straight edges, in compressed sparse rows.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        Vertex 0 is the start, vertex 1 the goal, the rest free samples.
    indptr : ndarray of int, shape (n + 1,)
        The edges out of vertex u are ``indptr[u]:indptr[u + 1]``.
    target : ndarray of int, shape (E,)
    length : ndarray, shape (E,)
    steps : ndarray of int, shape (E,)
        ``ceil(length / step)``.
    clearance : ndarray, shape (E, L)
        Euclidean distance from the edge to each obstacle.
    step : float
    radius : float
        The connection radius.
    """

    points: np.ndarray
    indptr: np.ndarray
    target: np.ndarray
    length: np.ndarray
    steps: np.ndarray
    clearance: np.ndarray
    step: float
    radius: float

    @property
    def n(self) -> int:
        """Number of vertices."""
        return len(self.points)

    @property
    def edges(self) -> int:
        """Number of directed edges."""
        return len(self.target)

    def out(self, u: int) -> slice:
        """The edges out of vertex ``u``."""
        return slice(int(self.indptr[u]), int(self.indptr[u + 1]))


def _sample_free(checker: ClearanceChecker, n: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """n uniform samples of the free space by rejection from the bounding box;
    also the free fraction of the box (for the PRM* radius)."""
    lo, hi = checker._lo, checker._hi
    pts, drawn = [], 0
    got = 0
    while got < n:
        m = max(64, int(1.3 * (n - got)) + 16)
        x = lo + (hi - lo) * rng.random((m, 2))
        drawn += m
        ok = ~checker.inside(x) & checker.environment.in_workspace(x)
        x = x[ok][: n - got]
        pts.append(x)
        got += len(x)
        if drawn > 1000 * max(n, 1):
            raise ValueError("environment: no free space to sample (the obstacles cover the workspace)")
    free_fraction = got / drawn if drawn else 1.0
    return (np.concatenate(pts) if pts else np.zeros((0, 2))), free_fraction


def _pairs_within(pts: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """All pairs i < j with |pts[i] - pts[j]| <= radius, by a sweep along x in
    blocks (each block compared with the points within ``radius`` in x)."""
    order = np.argsort(pts[:, 0], kind="stable")
    xs = pts[order]
    src, dst = [], []
    r2 = radius * radius
    for s in range(0, len(xs), 256):
        blk = xs[s : s + 256]
        e = int(np.searchsorted(xs[:, 0], blk[-1, 0] + radius, side="right"))
        cand = xs[s:e]
        d2 = np.sum((blk[:, None, :] - cand[None, :, :]) ** 2, axis=2)
        a, b = np.nonzero(d2 <= r2)
        keep = a < b  # b indexes cand, which starts at block row 0
        src.append(order[s + a[keep]])
        dst.append(order[s + b[keep]])
    i = np.concatenate(src) if src else np.zeros(0, dtype=np.intp)
    j = np.concatenate(dst) if dst else np.zeros(0, dtype=np.intp)
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return lo, hi


def corner_points(environment: Environment, clearances) -> np.ndarray:
    """Points off each obstacle corner, one per clearance: shape (k, 2).

    For each vertex v of each obstacle and each clearance c, the point
    v + c / cos(phi) b on the exterior bisector b, phi half the turning angle
    at v (capped at cos(phi) >= 0.3): the corner of the polygon offset by c.
    Points inside an obstacle or outside the workspace are dropped.
    """
    pts = []
    for ob in environment.obstacles:
        v = ob.vertices
        e_prev = v - np.roll(v, 1, axis=0)
        e_next = np.roll(v, -1, axis=0) - v
        n_prev = np.stack([e_prev[:, 1], -e_prev[:, 0]], axis=1)  # outward normals (ccw polygon)
        n_next = np.stack([e_next[:, 1], -e_next[:, 0]], axis=1)
        n_prev /= np.linalg.norm(n_prev, axis=1)[:, None]
        n_next /= np.linalg.norm(n_next, axis=1)[:, None]
        b = n_prev + n_next
        b /= np.linalg.norm(b, axis=1)[:, None]
        cos_half = np.maximum(np.einsum("ij,ij->i", b, n_next), 0.3)
        for c in clearances:
            pts.append(v + (float(c) / cos_half)[:, None] * b)
    if not pts:
        return np.zeros((0, 2))
    p = np.concatenate(pts)
    checker = ClearanceChecker(environment, 0.0)
    return p[~checker.inside(p) & environment.in_workspace(p)]


def prm_radius(n: int, free_area: float) -> float:
    """The PRM* connection radius gamma (log n / n)^(1/2), gamma = 2 (1 + 1/2)^(1/2)
    (free_area / pi)^(1/2) (Karaman and Frazzoli 2011, Thm. 34), times 1.1."""
    n = max(int(n), 2)
    gamma = 2.0 * np.sqrt(1.5) * np.sqrt(free_area / np.pi)
    return float(1.1 * gamma * np.sqrt(np.log(n) / n))


def build_roadmap(
    environment: Environment,
    start,
    goal,
    samples: int,
    step: float,
    radius: float | None = None,
    rng=None,
    corners=(),
    visibility: float = 0.0,
) -> Roadmap:
    """Sample the free space and join the samples within ``radius``.

    Parameters
    ----------
    environment : Environment
        2D.
    start, goal : array_like, shape (2,)
        Free points (checked by the caller).
    samples : int
        Free samples besides the start and the goal.
    step : float
        Step length of the discretization.
    radius : float, optional
        Connection radius; the PRM* radius (:func:`prm_radius`) by default,
        at least 2.5 steps. The straight start-goal segment is always an
        edge when it is free.
    rng : None, int or numpy.random.Generator
    corners : sequence of float
        Clearances of the corner samples (:func:`corner_points`); none by default.
    visibility : float
        Corner samples, the start and the goal are also joined by every free
        segment up to this long.

    Returns
    -------
    Roadmap
        Vertices: the start, the goal, the uniform samples, the corner samples.
    """
    rng = np.random.default_rng(rng)
    checker = ClearanceChecker(environment, 0.0)
    x, free_fraction = _sample_free(checker, int(samples), rng)
    n_uniform = len(x) + 2
    box_area = float(np.prod(checker._hi - checker._lo))
    if radius is None:
        radius = max(prm_radius(n_uniform, free_fraction * box_area), 2.5 * step)
    radius = float(radius)
    pts = np.concatenate([np.asarray(start, dtype=float)[None], np.asarray(goal, dtype=float)[None], x,
                          corner_points(environment, corners)])
    n = len(pts)
    i, j = _pairs_within(pts, radius)
    special = np.concatenate([[0, 1], np.arange(n_uniform, n)])  # start, goal and the corner samples
    a, b = np.triu_indices(len(special), 1)
    a, b = special[a], special[b]
    near = np.linalg.norm(pts[a] - pts[b], axis=1) <= max(visibility, radius)
    near[(a == 0) & (b == 1)] = True  # the direct segment, always a candidate
    i, j = np.concatenate([i, a[near]]), np.concatenate([j, b[near]])
    key = np.unique(np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1), axis=0)
    i, j = key[:, 0], key[:, 1]
    free = environment.segments_free(pts[i], pts[j]) if environment.obstacles else np.ones(len(i), dtype=bool)
    i, j = i[free], j[free]
    # both directions, sorted by source then target (deterministic order)
    u = np.concatenate([i, j])
    v = np.concatenate([j, i])
    order = np.lexsort((v, u))
    u, v = u[order], v[order]
    # exact up to a tenth of the workspace (beyond, a bounding-box lower bound: screening needs no more)
    cap = 0.1 * float(np.max(checker._hi - checker._lo))
    half_clear = (segment_obstacle_distances(environment, pts[i], pts[j], cap=cap, free=True) if environment.obstacles
                  else np.zeros((len(i), 0)))
    clearance = np.concatenate([half_clear, half_clear])[order]
    length = np.linalg.norm(pts[v] - pts[u], axis=1)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(u, minlength=n))])
    return Roadmap(
        points=pts,
        indptr=indptr.astype(np.intp),
        target=v.astype(np.intp),
        length=length,
        steps=segment_steps(length, step),
        clearance=clearance,
        step=float(step),
        radius=radius,
    )
