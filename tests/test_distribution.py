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


def test_pair_cov_and_cov_rows_against_dense_products():
    # every block against the product of transitions E[x_t x_s^T] = P Abar_{t-1}...Abar_s Sigma_s P^T,
    # on a dense random chain of more than one 64-step tile; cov_rows over uneven blocks
    rng = np.random.default_rng(4)
    T1, d, N = 70, 2, 4
    A = 0.9 * rng.normal(size=(T1 - 1, N, N)) / np.sqrt(N)
    G = rng.normal(size=(T1 - 1, N, N))
    S0 = rng.normal(size=(N, N))
    dist = TrajectoryDistribution.from_chain(rng.normal(size=(T1, d)), A, G @ np.swapaxes(G, 1, 2), rng.normal(size=(d, N)),
                                             S0 @ S0.T)
    P, A, S = dist.position_map, dist.transition, dist.state_cov
    want = np.empty((T1, T1, d, d))
    for s in range(T1):
        R = S[s] @ P.T
        want[s, s] = P @ R
        for t in range(s + 1, T1):
            R = A[t - 1] @ R
            want[t, s] = P @ R
            want[s, t] = want[t, s].T
    np.testing.assert_allclose(dist.pair_cov, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    for s0, s1 in [(0, 1), (0, 64), (3, 67), (60, 70), (69, 70), (5, 5)]:
        rows = dist.cov_rows(s0, s1)
        assert rows.shape == (s1 - s0, T1, d, d)
        for i, s in enumerate(range(s0, s1)):
            np.testing.assert_array_equal(rows[i, : s + 1], 0.0)
            np.testing.assert_allclose(rows[i, s + 1 :], want[s, s + 1 :], rtol=1e-9, atol=1e-9 * np.abs(want).max())
