"""trajrisk.planning.roadmap: the discretization rule, the roadmap's edges and their clearances."""

import numpy as np
import pytest

from trajrisk.geometry import Environment, Polytope
from trajrisk.planning.roadmap import (
    _pairs_within,
    build_roadmap,
    path_length,
    path_plan,
    path_states,
    segment_obstacle_distances,
    segment_states,
    segment_steps,
)

UNIT = Polytope.box([0, 0], [1, 1])
ENV = Environment(UNIT, [
    Polytope.from_vertices([[0.30, 0.20], [0.45, 0.25], [0.40, 0.42]]),
    Polytope.box([0.55, 0.45], [0.75, 0.60]),
])


def _dense_distance(env, p, q, n=150):
    """Independent reference: dense points of the segment against dense points of each obstacle boundary."""
    s = np.linspace(0, 1, n)[:, None]
    pts = p + s * (q - p)
    out = []
    for ob in env.obstacles:
        v = ob.vertices
        bnd = np.concatenate([a + s * (b - a) for a, b in zip(v, np.roll(v, -1, axis=0))])
        out.append(np.sqrt(((pts[:, None] - bnd[None]) ** 2).sum(-1)).min())
    return np.array(out)


def test_path_states_cut_each_segment_in_equal_steps():
    w = np.array([[0.1, 0.1], [0.4, 0.1], [0.4, 0.13], [0.9, 0.8]])
    step = 0.05
    st = path_states(w, step)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    k = segment_steps(seg, step)
    assert list(k) == [6, 1, 17]
    assert len(st) == k.sum() + 1
    idx = np.concatenate([[0], np.cumsum(k)])
    np.testing.assert_array_equal(st[idx], w)  # the vertices are states, bit for bit
    d = np.linalg.norm(np.diff(st, axis=0), axis=1)
    assert d.max() <= step * (1 + 1e-12)
    for a, b, kk in zip(idx[:-1], idx[1:], k):
        np.testing.assert_allclose(d[a:b], seg[list(idx).index(a)] / kk, rtol=1e-12)
    plan = path_plan(w, step)
    np.testing.assert_array_equal(plan.states, st)
    assert path_length(st) == pytest.approx(path_length(w), rel=1e-14)


def test_segment_states_are_those_of_the_path_bit_for_bit():
    rng = np.random.default_rng(0)
    p0 = rng.uniform(0, 1, (20, 2))
    p1 = rng.uniform(0, 1, (20, 2))
    k = segment_steps(np.linalg.norm(p1 - p0, axis=1), 0.03)
    batch = segment_states(p0, p1, k, kmax=int(k.max()) + 3)
    for i in range(20):
        one = path_states(np.array([p0[i], p1[i]]), 0.03)
        np.testing.assert_array_equal(batch[i, : k[i] + 1], one)
        np.testing.assert_array_equal(batch[i, k[i] + 1 :], np.broadcast_to(p1[i], (batch.shape[1] - k[i] - 1, 2)))


def test_pairs_within_the_radius():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 1, (700, 2))
    i, j = _pairs_within(pts, 0.07)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    I, J = np.nonzero(np.triu(d <= 0.07, 1))
    assert set(zip(i.tolist(), j.tolist())) == set(zip(I.tolist(), J.tolist()))


def test_segment_obstacle_distances():
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 1, (25, 2))
    q = p + rng.uniform(-0.15, 0.15, p.shape)
    free = ENV.segments_free(p, q)
    D = segment_obstacle_distances(ENV, p, q)
    for k in range(25):
        ref = _dense_distance(ENV, p[k], q[k])
        if free[k]:
            # exact: at most the dense distance, and within its resolution
            assert np.all(D[k] <= ref + 1e-12) and np.all(D[k] >= ref - 2e-3)
        else:
            assert np.any(D[k] == 0)
    capped = segment_obstacle_distances(ENV, p, q, cap=0.1)
    assert np.all(capped <= D + 1e-15)
    assert np.all(np.where(D < 0.1, capped == D, capped >= 0.1 - 1e-12) | (capped == D))


def test_roadmap_edges():
    start, goal = np.array([0.05, 0.05]), np.array([0.9, 0.9])
    rm = build_roadmap(ENV, start, goal, 300, 0.02, rng=4)
    np.testing.assert_array_equal(rm.points[0], start)
    np.testing.assert_array_equal(rm.points[1], goal)
    assert not ENV.in_collision(rm.points).any()
    u = np.repeat(np.arange(rm.n), np.diff(rm.indptr))
    v = rm.target
    assert ENV.segments_free(rm.points[u], rm.points[v]).all()
    np.testing.assert_allclose(rm.length, np.linalg.norm(rm.points[v] - rm.points[u], axis=1))
    assert np.all((rm.length <= rm.radius + 1e-12) | ((u == 0) & (v == 1)) | ((u == 1) & (v == 0)))
    assert set(zip(u.tolist(), v.tolist())) == set(zip(v.tolist(), u.tolist()))  # both directions
    np.testing.assert_array_equal(rm.steps, segment_steps(rm.length, 0.02))
    # clearances: lower bounds of the true distances, exact where they can matter
    k = np.random.default_rng(5).choice(rm.edges, 12, replace=False)
    for e in k:
        ref = _dense_distance(ENV, rm.points[u[e]], rm.points[v[e]])
        assert np.all(rm.clearance[e] <= ref + 1e-12)
    # the same seed gives the same roadmap
    again = build_roadmap(ENV, start, goal, 300, 0.02, rng=4)
    np.testing.assert_array_equal(again.points, rm.points)
    np.testing.assert_array_equal(again.target, rm.target)
    # the straight segment is an edge when free, whatever the radius
    open_env = Environment(UNIT, [Polytope.box([0.8, 0.0], [0.9, 0.1])])
    rm2 = build_roadmap(open_env, start, goal, 50, 0.02, radius=0.05, rng=0)
    assert 1 in rm2.target[rm2.out(0)].tolist()
