"""Convex polytopes in H-form and the environment of obstacles.

A polytope is ``{x : A x >= b}`` with unit rows of ``A`` pointing *into* the
polytope, the convention of the paper's Appendix (Patil and Tanaka,
"Upper and Lower Bounds for End-to-End Risks in Stochastic Robot Navigation").
Every polytope here is bounded and has a non-empty interior; its vertices are
kept beside the half-spaces (counter-clockwise in 2D) because the exact
Gaussian kernels work on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ._validate import as_array

# scipy.optimize and scipy.spatial are imported where needed (d >= 3, half-space
# input): together they cost about 0.4 s at start-up, and 2D needs neither.

__all__ = ["Polytope", "Environment", "Facets", "convex_hull_2d"]

# Relative tolerance for "a point lies on a facet" in the validity checks.
_TOL = 1e-9


def _chebyshev_center(A: np.ndarray, b: np.ndarray):
    """Largest ball inside {A x >= b} (unit rows). Returns (center, radius) or
    (None, inf) when the set is unbounded, (None, -r) when it is empty."""
    from scipy.optimize import linprog

    m, d = A.shape
    # variables (x, r): maximize r  s.t.  -A x + r <= -b
    c = np.zeros(d + 1)
    c[-1] = -1.0
    A_ub = np.hstack([-A, np.ones((m, 1))])
    res = linprog(c, A_ub=A_ub, b_ub=-b, bounds=[(None, None)] * d + [(None, None)], method="highs")
    if res.status == 3:  # unbounded radius
        return None, np.inf
    if res.status != 0:
        return None, -np.inf
    return res.x[:d], res.x[-1]


def _is_bounded(A: np.ndarray) -> bool:
    """{A x >= b} is bounded iff no direction u != 0 has A u >= 0, i.e. iff
    max sum(A u) over {A u >= 0, |u|_inf <= 1} is attained only at u = 0."""
    from scipy.optimize import linprog

    m, d = A.shape
    for sign in (1.0, -1.0):
        for k in range(d):
            c = np.zeros(d)
            c[k] = -sign
            res = linprog(c, A_ub=-A, b_ub=np.zeros(m), bounds=[(-1, 1)] * d, method="highs")
            if res.status == 0 and -res.fun > 1e-9:
                return False
    return True


@dataclass(frozen=True, eq=False)
class Polytope:
    """A bounded convex polytope ``{x : A x >= b}`` with a non-empty interior.

    Attributes
    ----------
    A : ndarray, shape (m, d)
        Unit inward normals, one row per facet.
    b : ndarray, shape (m,)
        Offsets: ``x`` is inside iff ``A @ x >= b``.
    vertices : ndarray, shape (k, d)
        The vertices; in 2D in counter-clockwise order, and then facet ``i``
        runs from ``vertices[i]`` to ``vertices[i + 1]``.
    """

    A: np.ndarray
    b: np.ndarray
    vertices: np.ndarray
    name: str = field(default="", compare=False)

    @property
    def dim(self) -> int:
        """Dimension d of the space."""
        return self.A.shape[1]

    # ------------------------------------------------------------------ build
    @classmethod
    def from_vertices(cls, points, name: str = "") -> "Polytope":
        """Convex hull of ``points`` (shape (k, d), k >= d + 1, any order).

        Raises ValueError if a point lies strictly inside the hull of the
        others (the list does not describe a convex polytope), if the points
        span less than d dimensions, or on NaN/inf.
        """
        pts = as_array(points, "vertices", ndim=2)
        k, d = pts.shape
        if d < 2:
            raise ValueError(f"vertices: points must have at least 2 coordinates, got {d}")
        if k < d + 1:
            raise ValueError(f"vertices: a {d}-dimensional polytope needs at least {d + 1} vertices, got {k}")
        scale = max(np.ptp(pts, axis=0).max(), 1.0)
        if d == 2:
            verts = _hull_2d(pts, _TOL * scale)
            if verts.shape[0] < 3:
                raise ValueError("vertices: the points are degenerate (they do not span a full-dimensional polytope)")
            A, b = _edges_from_ccw(verts)
            volume = 0.5 * abs(np.sum(verts[:, 0] * np.roll(verts[:, 1], -1) - np.roll(verts[:, 0], -1) * verts[:, 1]))
        else:
            from scipy.spatial import ConvexHull, QhullError

            try:
                hull = ConvexHull(pts)
            except QhullError:
                raise ValueError("vertices: the points are degenerate (they do not span a full-dimensional polytope)") from None
            # Qhull's equations are n.x + c <= 0 inside, with outward unit n.
            A, b = _merge_facets(-hull.equations[:, :d], hull.equations[:, d], scale)
            verts, volume = pts[hull.vertices], hull.volume
        slack = pts @ A.T - b  # >= 0 inside; 0 on a facet
        on_boundary = np.any(slack <= _TOL * scale, axis=1)
        if not np.all(on_boundary):
            bad = int(np.flatnonzero(~on_boundary)[0])
            raise ValueError(f"vertices: not convex (vertex {bad} lies inside the hull of the others)")
        if volume <= (_TOL * scale) ** d:
            raise ValueError("vertices: the polytope has zero volume")
        return cls(A=A, b=b, vertices=verts, name=name)

    @classmethod
    def box(cls, low, high, name: str = "") -> "Polytope":
        """Axis-aligned box ``[low, high]`` in any dimension."""
        lo = as_array(low, "low", ndim=1)
        hi = as_array(high, "high", ndim=1)
        if lo.shape != hi.shape:
            raise ValueError(f"box: low has {lo.size} coordinates but high has {hi.size}")
        if lo.size < 2:
            raise ValueError(f"box: needs at least 2 coordinates, got {lo.size}")
        if np.any(hi <= lo):
            i = int(np.flatnonzero(hi <= lo)[0])
            raise ValueError(f"box: high[{i}] = {hi[i]} must be greater than low[{i}] = {lo[i]}")
        d = lo.size
        corners = np.array(np.meshgrid(*[[lo[i], hi[i]] for i in range(d)], indexing="ij")).reshape(d, -1).T
        return cls.from_vertices(corners, name=name)

    @classmethod
    def from_halfspaces(cls, A, b, name: str = "") -> "Polytope":
        """``{x : A x >= b}``; rows of A need not be unit (they are normalized).

        Raises ValueError if the set is empty, unbounded or flat.
        """
        A = as_array(A, "A", ndim=2)
        b = as_array(b, "b", ndim=1)
        if A.shape[0] != b.shape[0]:
            raise ValueError(f"halfspaces: A has {A.shape[0]} rows but b has {b.shape[0]} entries")
        m, d = A.shape
        if d < 2:
            raise ValueError(f"halfspaces: needs at least 2 coordinates, got {d}")
        norms = np.linalg.norm(A, axis=1)
        if np.any(norms == 0):
            raise ValueError(f"halfspaces: row {int(np.flatnonzero(norms == 0)[0])} of A is zero")
        A = A / norms[:, None]
        b = b / norms
        if m < d + 1 or not _is_bounded(A):
            raise ValueError("halfspaces: the polytope is unbounded")
        center, radius = _chebyshev_center(A, b)
        if center is None or radius <= _TOL * max(1.0, np.abs(b).max()):
            raise ValueError("halfspaces: the polytope is empty or has no interior")
        from scipy.spatial import HalfspaceIntersection

        hs = HalfspaceIntersection(np.hstack([-A, b[:, None]]), center)
        return cls.from_vertices(hs.intersections, name=name)

    # -------------------------------------------------------------- structure
    @cached_property
    def facets(self) -> "Facets":
        """The facets as polygons, and the edges (cached: the 3D kernels use
        them at every step, and the facet-vertex incidence is invariant under
        the affine maps that whiten a Gaussian). Defined for d = 3."""
        if self.dim != 3:
            raise ValueError(f"facets: defined for 3D polytopes, this one has dimension {self.dim}")
        return _facets_3d(self.A, self.b, self.vertices)

    # ---------------------------------------------------------------- queries
    def contains(self, points) -> np.ndarray:
        """Whether each point lies in the (closed) polytope.

        Parameters
        ----------
        points : array_like, shape (..., d)

        Returns
        -------
        inside : ndarray of bool, shape (...)
        """
        x = np.asarray(points, dtype=float)
        return np.all(x @ self.A.T >= self.b, axis=-1)

    def meets_segments(self, p0, p1) -> np.ndarray:
        """Whether each segment p0[i] -> p1[i] (shape (k, d)) meets the
        (closed) polytope, exactly (Cyrus-Beck clipping). Shape (k,)."""
        p0 = np.atleast_2d(np.asarray(p0, dtype=float))
        p1 = np.atleast_2d(np.asarray(p1, dtype=float))
        return _segments_hit(self, p0, p1)

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"Polytope{label}(dim={self.dim}, facets={len(self.b)}, vertices={len(self.vertices)})"


@dataclass(frozen=True, eq=False)
class Facets:
    """The facets of a 3D polytope (:attr:`Polytope.facets`).

    Attributes
    ----------
    index : ndarray of int, shape (F, Vmax)
        Vertex indices of each facet polygon, counter-clockwise seen from
        outside, padded by repeating the last one.
    count : ndarray of int, shape (F,)
        Number of vertices of each facet.
    bases : ndarray, shape (F, 3, 2)
        Orthonormal tangent bases (t1, t2) of the facet planes, with
        t1 x t2 the outward normal.
    polygons : ndarray, shape (F, Vmax, 2)
        The facets in their bases' coordinates, counter-clockwise.
    edges : ndarray of int, shape (E, 2)
        Vertex index pairs of the polytope's edges (i < j).
    fstart, fvert : ndarray of int32, shapes (F + 1,) and (fstart[-1],)
        The same facets in compressed form: the vertices of facet f are
        ``fvert[fstart[f]:fstart[f + 1]]``, counter-clockwise seen from outside.
    fedge : ndarray of int32, shape (fstart[-1],)
        The index in ``edges`` of the edge from ``fvert[k]`` to the next
        vertex of its facet.
    """

    index: np.ndarray
    count: np.ndarray
    bases: np.ndarray
    polygons: np.ndarray
    edges: np.ndarray
    fstart: np.ndarray
    fvert: np.ndarray
    fedge: np.ndarray


def _facets_3d(A: np.ndarray, b: np.ndarray, vertices: np.ndarray) -> Facets:
    """Facet polygons from the H-form (inward unit normals) and the vertices."""
    scale = max(1.0, float(np.abs(vertices).max()))
    idx, bases, polys = [], [], []
    for a, off in zip(A, b):
        on = np.flatnonzero(np.abs(vertices @ a - off) <= _TOL * scale)
        n = -a  # outward
        t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)  # t1 x t2 = n
        Tb = np.stack([t1, t2], axis=1)
        w = vertices[on] @ Tb
        cen = w.mean(axis=0)
        order = np.argsort(np.arctan2(w[:, 1] - cen[1], w[:, 0] - cen[0]))
        idx.append(on[order])
        polys.append(w[order])
        bases.append(Tb)
    vmax = max(len(i) for i in idx)
    index = np.stack([np.concatenate([i, np.repeat(i[-1:], vmax - len(i))]) for i in idx])
    polygons = np.stack([np.concatenate([w, np.repeat(w[-1:], vmax - len(w), axis=0)]) for w in polys])
    pairs = np.sort(np.concatenate([np.stack([i, np.roll(i, -1)], axis=1) for i in idx]), axis=1)
    edges, fedge = np.unique(pairs, axis=0, return_inverse=True)
    fstart = np.concatenate([[0], np.cumsum([len(i) for i in idx])]).astype(np.int32)
    fvert = np.concatenate(idx).astype(np.int32)
    out = Facets(index=index, count=np.array([len(i) for i in idx]), bases=np.stack(bases), polygons=polygons, edges=edges,
                 fstart=fstart, fvert=fvert, fedge=fedge.ravel().astype(np.int32))
    for arr in (out.index, out.polygons, out.edges, out.fstart, out.fvert, out.fedge):
        arr.flags.writeable = False
    return out


def convex_hull_2d(points) -> np.ndarray:
    """Vertices of the convex hull of 2D points (k, 2), counter-clockwise,
    collinear and repeated points dropped."""
    pts = as_array(points, "points", ndim=2, tail=(2,))
    return _hull_2d(pts, _TOL * max(np.ptp(pts, axis=0).max(), 1.0))


def _hull_2d(pts: np.ndarray, tol: float) -> np.ndarray:
    """Vertices of the convex hull of 2D points, counter-clockwise, collinear
    and repeated points dropped (Andrew's monotone chain, 1979)."""
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    p = pts[order]

    def chain(points):
        out = []
        for q in points:
            while len(out) >= 2:
                o, a = out[-2], out[-1]
                cross = (a[0] - o[0]) * (q[1] - o[1]) - (a[1] - o[1]) * (q[0] - o[0])
                if cross > tol * max(np.hypot(*(a - o)), np.hypot(*(q - o)), 1e-300):
                    break
                out.pop()
            out.append(q)
        return out

    lower, upper = chain(p), chain(p[::-1])
    return np.array(lower[:-1] + upper[:-1]).reshape(-1, 2)


def _edges_from_ccw(verts: np.ndarray):
    """Inward unit normals of the edges v_i -> v_{i+1} of a ccw polygon."""
    e = np.roll(verts, -1, axis=0) - verts
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)  # left normal points inside for ccw
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("ij,ij->i", n, verts)


def _merge_facets(A: np.ndarray, b: np.ndarray, scale: float):
    """Qhull triangulates facets in d >= 3: merge coplanar ones."""
    keep = []
    for i in range(len(b)):
        if not any(np.allclose(A[i], A[j], atol=1e-9) and abs(b[i] - b[j]) <= 1e-9 * scale for j in keep):
            keep.append(i)
    return A[keep], b[keep]


def _interiors_meet(p: Polytope, q: Polytope) -> bool:
    """True when p and q share a ball of positive radius (touching is fine).

    In 2D by the separating axis theorem (two convex polygons have disjoint
    interiors iff an edge normal of one of them separates them); in higher
    dimensions by the largest ball in the intersection (a linear program).
    """
    scale = max(1.0, np.abs(p.vertices).max(), np.abs(q.vertices).max())
    if p.dim == 2:
        for P, Q in ((p, q), (q, p)):
            # P lies in {A x >= b}; Q beyond facet i when max over Q of a_i . x <= b_i
            if np.any((Q.vertices @ P.A.T).max(axis=0) <= P.b + 1e-9 * scale):
                return False
        return True
    A = np.vstack([p.A, q.A])
    b = np.concatenate([p.b, q.b])
    _, r = _chebyshev_center(A, b)
    scale = max(1.0, np.abs(b).max())
    return bool(r > 1e-9 * scale)


@dataclass(frozen=True, eq=False)
class Environment:
    """A workspace and disjoint convex obstacles of its dimension.

    The obstacles must not overlap: p_t is the sum of per-obstacle masses
    (paper, Appendix, eq. for p_t), which would count an overlap twice.
    Obstacles may extend beyond the workspace.

    Attributes
    ----------
    workspace : Polytope
    obstacles : tuple of Polytope
    """

    workspace: Polytope
    obstacles: tuple = ()

    def __post_init__(self):
        if not isinstance(self.workspace, Polytope):
            raise ValueError(f"workspace: expected a Polytope (e.g. Polytope.box(low, high)), got {type(self.workspace).__name__}")
        if isinstance(self.obstacles, Polytope):
            raise ValueError("obstacles: expected a sequence of Polytope, got a single Polytope (wrap it in a list)")
        try:
            object.__setattr__(self, "obstacles", tuple(self.obstacles))
        except TypeError:
            raise ValueError(f"obstacles: expected a sequence of Polytope, got {type(self.obstacles).__name__}") from None
        d = self.workspace.dim
        for i, ob in enumerate(self.obstacles):
            if not isinstance(ob, Polytope):
                raise ValueError(f"obstacles[{i}]: expected a Polytope, got {type(ob).__name__}")
            if ob.dim != d:
                raise ValueError(f"obstacles[{i}]: has dimension {ob.dim} but the workspace has {d}")
        for i in range(len(self.obstacles)):
            for j in range(i + 1, len(self.obstacles)):
                if _bboxes_meet(self.obstacles[i], self.obstacles[j]) and _interiors_meet(
                    self.obstacles[i], self.obstacles[j]
                ):
                    raise ValueError(
                        f"obstacles[{j}]: overlaps obstacles[{i}]; the collision probability would count "
                        "the overlap twice (split them into disjoint convex pieces)"
                    )

    @property
    def dim(self) -> int:
        return self.workspace.dim

    def in_collision(self, points) -> np.ndarray:
        """Whether each point (shape (..., d)) lies in some obstacle. Shape (...)."""
        x = np.asarray(points, dtype=float)
        out = np.zeros(x.shape[:-1], dtype=bool)
        for ob in self.obstacles:
            out |= ob.contains(x)
        return out

    def in_workspace(self, points) -> np.ndarray:
        """Whether each point (shape (..., d)) lies in the workspace. Shape (...)."""
        return self.workspace.contains(points)

    @cached_property
    def padded_vertices(self) -> np.ndarray:
        """Obstacle vertices (L, V, d), padded by repeating the last vertex (the
        kernels' convention: zero-length edges contribute nothing)."""
        V = max(len(o.vertices) for o in self.obstacles)
        out = np.empty((len(self.obstacles), V, self.dim))
        for i, o in enumerate(self.obstacles):
            k = len(o.vertices)
            out[i, :k] = o.vertices
            out[i, k:] = o.vertices[-1]
        out.setflags(write=False)  # shared by every caller
        return out

    def segments_free(self, p0, p1) -> np.ndarray:
        """Whether each segment p0[i] -> p1[i] (shape (k, d)) misses every
        obstacle, tested exactly by clipping the segment against each
        polytope's half-spaces (Cyrus-Beck). Shape (k,)."""
        p0 = np.atleast_2d(np.asarray(p0, dtype=float))
        p1 = np.atleast_2d(np.asarray(p1, dtype=float))
        free = np.ones(p0.shape[0], dtype=bool)
        for ob in self.obstacles:
            free &= ~ob.meets_segments(p0, p1)
        return free


def _bboxes_meet(p: Polytope, q: Polytope) -> bool:
    return bool(np.all(p.vertices.min(0) <= q.vertices.max(0)) and np.all(q.vertices.min(0) <= p.vertices.max(0)))


def _segments_hit(ob: Polytope, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Segment-polytope intersection: the parameter interval {s in [0, 1] :
    A (p0 + s (p1 - p0)) >= b} is non-empty."""
    g0 = p0 @ ob.A.T - ob.b  # (k, m), >= 0 means on the inner side
    dg = (p1 - p0) @ ob.A.T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -g0 / dg
    lo = np.where(dg > 0, s, -np.inf)
    hi = np.where(dg < 0, s, np.inf)
    parallel_out = (dg == 0) & (g0 < 0)
    s_lo = np.maximum(lo.max(axis=1), 0.0)
    s_hi = np.minimum(hi.min(axis=1), 1.0)
    return (s_lo <= s_hi) & ~parallel_out.any(axis=1)

