"""Seeded random environments: the unit square with random convex polygons.

Used for the paper's statistical study (Patil and Tanaka, Sec. IV: "100
trajectories planned using RRT* in randomly-generated environments").
"""

from __future__ import annotations

import numpy as np

from ..geometry import Environment, Polytope, convex_hull_2d
from .rrt_star import ClearanceChecker, PlanningError

__all__ = ["random_environment", "polygon_distance", "grid_path_exists"]


def polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Euclidean distance between two disjoint-or-not convex polygons given
    by their vertices (k, 2) and (l, 2); 0 when they meet."""
    pe0, pe1 = p, np.roll(p, -1, axis=0)
    qe0, qe1 = q, np.roll(q, -1, axis=0)

    def inside(points, poly):
        e = np.roll(poly, -1, axis=0) - poly
        rel = points[:, None, :] - poly[None]
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        return np.all(cross >= 0, axis=1)

    if inside(p, q).any() or inside(q, p).any():
        return 0.0

    def pt_seg(points, a, b):
        d = b - a
        rel = points[:, None, :] - a[None]
        s = np.clip(np.einsum("nei,ei->ne", rel, d) / np.einsum("ei,ei->e", d, d), 0.0, 1.0)
        diff = rel - s[..., None] * d
        return np.sqrt(np.einsum("nei,nei->ne", diff, diff)).min()

    def crosses(a0, a1, b0, b1):
        def orient(o, u, v):
            return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0])

        A0, A1 = a0[:, None], a1[:, None]
        B0, B1 = b0[None], b1[None]
        return bool(np.any((orient(A0, A1, B0) * orient(A0, A1, B1) <= 0) & (orient(B0, B1, A0) * orient(B0, B1, A1) <= 0)))

    if crosses(pe0, pe1, qe0, qe1):
        return 0.0
    return float(min(pt_seg(p, qe0, qe1), pt_seg(q, pe0, pe1)))


def grid_path_exists(environment: Environment, start, goal, clearance: float, resolution: float = 0.01) -> bool:
    """Whether a path with Euclidean clearance >= ``clearance`` joins start
    and goal, by breadth-first search on a grid of cell size ``resolution``
    over the workspace's bounding box (4-connected cell centres).

    A cell is free when its centre has clearance >= clearance + h / 2 (h the
    resolution), so the segments between free neighbours keep the clearance;
    start and goal join their nearest centres, which needs their own
    clearance >= clearance + 1.25 h. A True answer is therefore a proof that
    such a path exists (a False answer may miss narrow passages).
    """
    checker = ClearanceChecker(environment, 0.0)
    h = float(resolution)
    lo, hi = checker._lo, checker._hi
    nx = max(1, int(np.floor((hi[0] - lo[0]) / h)))
    ny = max(1, int(np.floor((hi[1] - lo[1]) / h)))
    xs = lo[0] + (np.arange(nx) + 0.5) * (hi[0] - lo[0]) / nx
    ys = lo[1] + (np.arange(ny) + 0.5) * (hi[1] - lo[1]) / ny
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], axis=1)
    cl = np.concatenate([checker.clearance_of(pts[i : i + 2000]) for i in range(0, len(pts), 2000)])
    free = (cl >= clearance + 0.5 * h) & environment.in_workspace(pts)
    free = free.reshape(nx, ny)
    ends = np.array([start, goal], dtype=float)
    if np.any(checker.clearance_of(ends) < clearance + 1.25 * h):
        return False
    idx = [(int(np.clip(np.round((e[0] - xs[0]) / (xs[1] - xs[0] if nx > 1 else 1)), 0, nx - 1)),
            int(np.clip(np.round((e[1] - ys[0]) / (ys[1] - ys[0] if ny > 1 else 1)), 0, ny - 1))) for e in ends]
    (si, sj), (gi, gj) = idx
    if not (free[si, sj] and free[gi, gj]):
        return False
    seen = np.zeros_like(free)
    seen[si, sj] = True
    frontier = [(si, sj)]
    while frontier:
        nxt = []
        for i, j in frontier:
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                if 0 <= a < nx and 0 <= b < ny and free[a, b] and not seen[a, b]:
                    if a == gi and b == gj:
                        return True
                    seen[a, b] = True
                    nxt.append((a, b))
        frontier = nxt
    return bool(seen[gi, gj])


def _random_polygon(rng: np.random.Generator, radius: tuple, n_vertices: tuple) -> np.ndarray:
    """A random convex polygon around the origin: hull of points at random
    angles (random orientation) and radii in [0.6, 1] of a random size."""
    size = rng.uniform(*radius)
    k = int(rng.integers(n_vertices[0], n_vertices[1] + 1))
    for _ in range(100):
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = size * rng.uniform(0.6, 1.0, k)
        pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
        verts = convex_hull_2d(pts)
        area = 0.5 * abs(np.sum(verts[:, 0] * np.roll(verts[:, 1], -1) - np.roll(verts[:, 0], -1) * verts[:, 1]))
        if len(verts) >= 3 and area > 0.3 * size**2:  # not a sliver
            return verts
    return np.array([[size, 0.0], [-size / 2, size * 0.866], [-size / 2, -size * 0.866]])


def random_environment(
    seed: int,
    n_obstacles: tuple[int, int] = (5, 10),
    radius: tuple[float, float] = (0.06, 0.15),
    n_vertices: tuple[int, int] = (3, 7),
    margin: float = 0.04,
    clearance: float = 0.05,
    min_separation: float = 0.5,
    max_tries: int = 200,
) -> tuple[Environment, np.ndarray, np.ndarray]:
    """A random workspace with a feasible start-goal pair.

    The workspace is the unit square. The number of obstacles is uniform in
    ``n_obstacles`` (inclusive); each is a random convex polygon (random
    size in ``radius``, vertex count in ``n_vertices``, orientation and
    shape) at a uniform position, kept inside the square and at least
    ``margin`` from the obstacles placed before it (rejection; an obstacle
    that cannot be placed in ``max_tries`` is dropped). Start and goal are
    uniform in the square at clearance >= ``clearance`` + 0.0125 from every
    obstacle and at least ``min_separation`` apart, and
    :func:`grid_path_exists` must prove a path of clearance ``clearance``
    between them; otherwise the whole environment is drawn again.

    The default clearance 0.05 exceeds the radius of the 99% confidence
    ellipse of the paper's ground robot (about 0.038 with Z = V = 1e-3,
    Q = R = 1, step 0.02), so plans at that level are feasible.

    Parameters
    ----------
    seed : int
        Seed of ``np.random.default_rng``; the same seed gives the same result.

    Returns
    -------
    environment : Environment
    start, goal : ndarray, shape (2,)

    Raises
    ------
    PlanningError
        If no feasible environment is found in 50 draws.
    """
    lo, hi = (int(n_obstacles[0]), int(n_obstacles[1]))
    if lo < 0 or hi < lo:
        raise ValueError(f"n_obstacles: expected 0 <= lo <= hi, got {n_obstacles}")
    rng = np.random.default_rng(seed)
    workspace = Polytope.box([0.0, 0.0], [1.0, 1.0])
    for _ in range(50):
        n = int(rng.integers(lo, hi + 1))
        polys: list[np.ndarray] = []
        for _ in range(n):
            for _ in range(max_tries):
                verts = _random_polygon(rng, radius, n_vertices) + rng.uniform(0, 1, 2)
                if verts.min() < 0 or verts.max() > 1:
                    continue
                if all(polygon_distance(verts, p) >= margin for p in polys):
                    polys.append(verts)
                    break
        env = Environment(workspace, tuple(Polytope.from_vertices(v) for v in polys))
        checker = ClearanceChecker(env, 0.0)
        for _ in range(max_tries):
            ends = rng.uniform(0, 1, (2, 2))
            if np.linalg.norm(ends[0] - ends[1]) < min_separation:
                continue
            if np.any(checker.clearance_of(ends) < clearance + 0.0125):
                continue
            if grid_path_exists(env, ends[0], ends[1], clearance, resolution=0.01):
                return env, ends[0].copy(), ends[1].copy()
            break  # no path for this pair: draw a new environment
    raise PlanningError(f"random_environment: no feasible environment found for seed {seed}")
