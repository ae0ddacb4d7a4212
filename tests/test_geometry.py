import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, Delaunay

from trajrisk.geometry import Environment, Polytope, _interiors_meet


def _random_convex(rng, center, radius, k):
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    return center + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.integers(3, 9))
def test_from_vertices_matches_qhull_and_contains(seed, k):
    rng = np.random.default_rng(seed)
    pts = _random_convex(rng, rng.uniform(-1, 1, 2), rng.uniform(0.1, 2), k)
    P = Polytope.from_vertices(rng.permutation(pts))  # any order
    hull = ConvexHull(pts)
    assert len(P.vertices) == len(hull.vertices)
    # counter-clockwise, unit inward normals, vertices on their facets
    area2 = np.sum(P.vertices[:, 0] * np.roll(P.vertices[:, 1], -1) - np.roll(P.vertices[:, 0], -1) * P.vertices[:, 1])
    assert area2 > 0 and np.isclose(area2 / 2, hull.volume)
    np.testing.assert_allclose(np.linalg.norm(P.A, axis=1), 1.0)
    np.testing.assert_allclose(np.einsum("ij,ij->i", P.A, P.vertices), P.b, atol=1e-12)
    x = rng.uniform(-3, 3, size=(2000, 2))
    np.testing.assert_array_equal(P.contains(x), Delaunay(pts).find_simplex(x) >= 0)


def test_bad_vertex_lists():
    with pytest.raises(ValueError, match="not convex"):
        Polytope.from_vertices([[0, 0], [1, 0], [0.2, 0.2], [0, 1]])
    with pytest.raises(ValueError, match="needs at least 3 vertices"):
        Polytope.from_vertices([[0, 0], [1, 0]])
    with pytest.raises(ValueError, match="degenerate"):
        Polytope.from_vertices([[0, 0], [1, 1], [2, 2]])
    with pytest.raises(ValueError, match="contains NaN or inf"):
        Polytope.from_vertices([[0, 0], [1, np.nan], [0, 1]])
    with pytest.raises(ValueError, match="needs at least 4 vertices"):
        Polytope.from_vertices([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    # collinear points on an edge are harmless: dropped
    P = Polytope.from_vertices([[0, 0], [0.5, 0], [1, 0], [1, 1], [0, 1]])
    assert len(P.vertices) == 4


def test_box_and_halfspaces():
    B = Polytope.box([0, 0, 0], [1, 2, 3])
    assert len(B.b) == 6 and len(B.vertices) == 8
    assert B.contains([0.5, 1, 2.9]) and not B.contains([0.5, 2.1, 1])
    H = Polytope.from_halfspaces([[2, 0], [-1, 0], [0, 1], [0, -1]], [0.2, -0.2, 0.6, -0.7])
    np.testing.assert_allclose(np.sort(H.vertices, axis=0), [[0.1, 0.6], [0.1, 0.6], [0.2, 0.7], [0.2, 0.7]])
    with pytest.raises(ValueError, match="unbounded"):
        Polytope.from_halfspaces([[1, 0], [0, 1], [1, 1]], [0, 0, 0])
    with pytest.raises(ValueError, match="empty"):
        Polytope.from_halfspaces([[1, 0], [-1, 0], [0, 1], [0, -1]], [1, 0, 0, -1])
    with pytest.raises(ValueError, match=r"high\[1\] = 0.0 must be greater"):
        Polytope.box([0, 1], [1, 0])


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 10**6))
def test_separating_axes_agree_with_the_linear_program(seed):
    rng = np.random.default_rng(seed)
    p = Polytope.from_vertices(_random_convex(rng, rng.uniform(-1, 1, 2), rng.uniform(0.2, 1), rng.integers(3, 7)))
    q = Polytope.from_vertices(_random_convex(rng, rng.uniform(-1, 1, 2), rng.uniform(0.2, 1), rng.integers(3, 7)))
    A = np.vstack([p.A, q.A])
    b = np.concatenate([p.b, q.b])
    res = linprog([0, 0, -1], A_ub=np.hstack([-A, np.ones((len(b), 1))]), b_ub=-b, bounds=[(None, None)] * 3)
    radius = -res.fun
    if abs(radius) > 1e-7:  # away from touching, the two tests must agree
        assert _interiors_meet(p, q) == (radius > 0)


def test_environment_overlaps_and_dimensions():
    ws = Polytope.box([0, 0], [1, 1])
    a = Polytope.box([0.1, 0.1], [0.3, 0.3])
    touching = Polytope.box([0.3, 0.1], [0.5, 0.3])
    Environment(ws, [a, touching])  # touching along an edge is fine
    with pytest.raises(ValueError, match=r"obstacles\[1\]: overlaps obstacles\[0\]"):
        Environment(ws, [a, Polytope.box([0.25, 0.25], [0.4, 0.4])])
    with pytest.raises(ValueError, match=r"obstacles\[0\]: has dimension 3"):
        Environment(ws, [Polytope.box([0, 0, 0], [1, 1, 1])])
    ws3 = Polytope.box([0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="overlaps"):
        Environment(ws3, [Polytope.box([0, 0, 0], [0.5, 0.5, 0.5]), Polytope.box([0.4, 0.4, 0.4], [0.6, 0.6, 0.6])])


def test_segments_free_against_dense_sampling():
    rng = np.random.default_rng(1)
    env = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.from_vertices(_random_convex(rng, [0.5, 0.5], 0.2, 6))])
    p0, p1 = rng.uniform(0, 1, (400, 2)), rng.uniform(0, 1, (400, 2))
    s = np.linspace(0, 1, 4001)[None, :, None]
    brute = ~env.in_collision(p0[:, None] + s * (p1 - p0)[:, None]).any(axis=1)
    exact = env.segments_free(p0, p1)
    # the exact test may only find more contact than the samples (grazing segments)
    assert np.all(exact <= brute) and np.mean(exact == brute) > 0.99
