import numpy as np
import pytest

from trajrisk.closed_loop import closed_loop_distribution
from trajrisk.distribution import TrajectoryDistribution


def test_from_dense_reproduces_any_gaussian():
    rng = np.random.default_rng(3)
    T1, d = 6, 2
    M = rng.normal(size=(T1 * d, T1 * d))
    K = M @ M.T + 0.1 * np.eye(T1 * d)
    mean = rng.normal(size=(T1, d))
    dist = TrajectoryDistribution.from_dense(mean, K)
    ours = dist.pair_cov.transpose(0, 2, 1, 3).reshape(T1 * d, T1 * d)
    np.testing.assert_allclose(ours, K, rtol=1e-10, atol=1e-10)
    s = dist.sample(40_000, rng=1).reshape(40_000, -1)
    np.testing.assert_allclose(np.cov(s.T), K, atol=0.06 * np.abs(K).max())


def test_sample_matches_covariance(ground_plan, ground_system):
    dist = closed_loop_distribution(ground_system, ground_plan)
    x = dist.sample(50_000, rng=0)
    assert x.shape == (50_000, dist.steps, 2)
    np.testing.assert_array_equal(x[:, 0], np.broadcast_to(dist.mean[0], (50_000, 2)))
    t = dist.steps // 2
    emp = np.cov(x[:, t].T)
    se = np.sqrt(2 / 50_000) * dist.marginal_cov[t, 0, 0]
    assert np.abs(emp - dist.marginal_cov[t]).max() < 5 * se
    a = np.random.default_rng(5)
    np.testing.assert_array_equal(dist.sample(3, rng=7), dist.sample(3, rng=7))
    assert dist.sample(3, rng=a).shape == (3, dist.steps, 2)


def test_cov_bad_index(ground_plan, ground_system):
    dist = closed_loop_distribution(ground_system, ground_plan)
    with pytest.raises(ValueError, match="t: must be an integer step"):
        dist.cov(0, dist.steps)
    with pytest.raises(ValueError, match="n: must be a non-negative integer"):
        dist.sample(-1)
