"""Tests of trajrisk.planning.random_env."""

import numpy as np
import pytest

from trajrisk.geometry import Environment, Polytope
from trajrisk.planning import ClearanceChecker, grid_path_exists, polygon_distance, random_environment


def _same(a, b):
    env_a, s_a, g_a = a
    env_b, s_b, g_b = b
    assert len(env_a.obstacles) == len(env_b.obstacles)
    for p, q in zip(env_a.obstacles, env_b.obstacles):
        np.testing.assert_array_equal(p.vertices, q.vertices)
    np.testing.assert_array_equal(s_a, s_b)
    np.testing.assert_array_equal(g_a, g_b)


def test_same_seed_same_environment():
    _same(random_environment(7), random_environment(7))


def test_different_seeds_differ():
    (e1, s1, _), (e2, s2, _) = random_environment(1), random_environment(2)
    assert not np.array_equal(s1, s2)


@pytest.mark.parametrize("seed", range(5))
def test_environment_properties(seed):
    env, start, goal = random_environment(seed, n_obstacles=(5, 10), margin=0.04, clearance=0.05)
    obs = env.obstacles
    assert 1 <= len(obs) <= 10
    for ob in obs:
        assert ob.vertices.min() >= 0 and ob.vertices.max() <= 1
        assert 3 <= len(ob.vertices) <= 7
    for i in range(len(obs)):
        for j in range(i + 1, len(obs)):
            assert polygon_distance(obs[i].vertices, obs[j].vertices) >= 0.04 - 1e-12
    assert np.linalg.norm(goal - start) >= 0.5
    chk = ClearanceChecker(env)
    assert np.all(chk.clearance_of(np.array([start, goal])) >= 0.05)
    assert grid_path_exists(env, start, goal, 0.05)


def test_polygon_distance_against_brute_force():
    rng = np.random.default_rng(0)
    sq = Polytope.box([0, 0], [1, 1]).vertices
    for _ in range(6):
        shift = rng.uniform(1.05, 1.6, 2) * rng.choice([-1, 1], 2)
        ang = rng.uniform(0, np.pi)
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        other = Polytope.from_vertices(sq @ rot.T + shift).vertices
        # dense boundary points of both
        def boundary(v):
            s = np.linspace(0, 1, 400)[:, None]
            return np.concatenate([a + s * (b - a) for a, b in zip(v, np.roll(v, -1, axis=0))])
        bp, bq = boundary(sq), boundary(other)
        brute = np.sqrt(((bp[:, None] - bq[None]) ** 2).sum(-1)).min()
        d = polygon_distance(sq, other)
        if brute > 1e-3:
            assert d == pytest.approx(brute, abs=5e-3)
        assert d <= brute + 1e-12
    assert polygon_distance(sq, sq + 0.5) == 0.0


def test_grid_path_exists_false_behind_a_wall():
    env = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.box([0.45, -0.1], [0.55, 1.1])])
    assert not grid_path_exists(env, [0.2, 0.5], [0.8, 0.5], 0.02)
    env2 = Environment(Polytope.box([0, 0], [1, 1]), [Polytope.box([0.45, -0.1], [0.55, 0.8])])
    assert grid_path_exists(env2, [0.2, 0.5], [0.8, 0.5], 0.02)
