"""The closed-loop distribution against the paper's dense form and against a
simulation of the real loop (true dynamics, measurements, Kalman filter, LQR)."""

import numpy as np
import pytest
from scipy.linalg import block_diag

from conftest import double_integrator
from trajrisk.closed_loop import augmented_system, closed_loop
from trajrisk.lqg import lqg_tracker
from trajrisk.plans import Plan
from trajrisk.models import ground_robot


def _dense_position_cov(system, tracker):
    """The paper's X_traj = N diag(Wbar_t) N^T (Sec. III.B), built densely, then
    restricted to positions."""
    Abar, Wbar = augmented_system(system, tracker)
    T, N = Abar.shape[0], Abar.shape[1]
    Nmat = np.zeros(((T + 1) * N, T * N))
    for t in range(1, T + 1):
        M = np.eye(N)
        for s in range(t - 1, -1, -1):  # block (t, s) = Abar_{t-1} ... Abar_{s+1}
            Nmat[t * N : (t + 1) * N, s * N : (s + 1) * N] = M
            M = M @ Abar[s]
    X = Nmat @ block_diag(*Wbar) @ Nmat.T
    P = np.hstack([system.position, np.zeros_like(system.position)])
    Pbig = np.kron(np.eye(T + 1), P)
    return Pbig @ X @ Pbig.T


def _cases():
    plan = Plan.from_waypoints([[0.1, 0.1], [0.5, 0.8], [0.9, 0.9]], step=0.03)
    gr = ground_robot(plan, Z=1e-3, V=1e-3)
    di, di_plan = double_integrator(40)
    return [("ground_robot", gr, plan, 1.0, 1.0), ("double_integrator", di, di_plan, np.diag([1, 1, 0.1, 0.1]), 0.5)]


@pytest.mark.parametrize("name, system, plan, Q, R", _cases(), ids=lambda c: c if isinstance(c, str) else "")
def test_matches_dense_paper_form(name, system, plan, Q, R):
    tracker = lqg_tracker(system, Q=Q, R=R)
    dist = closed_loop(system, tracker, plan)
    dense = _dense_position_cov(system, tracker)
    T1, d = dist.steps, dist.dim
    ours = dist.pair_cov.transpose(0, 2, 1, 3).reshape(T1 * d, T1 * d)
    scale = np.abs(dense).max()
    assert np.abs(ours - dense).max() <= 1e-12 * scale
    blocks = dense.reshape(T1, d, T1, d)
    idx = np.arange(T1)
    assert np.abs(dist.marginal_cov - blocks[idx, :, idx, :]).max() <= 1e-12 * scale
    assert np.abs(dist.consecutive_cov - blocks[idx[:-1], :, idx[1:], :]).max() <= 1e-12 * scale
    for s, t in [(0, 5), (7, 3), (T1 - 1, T1 - 1), (2, T1 - 1)]:
        assert np.abs(dist.cov(s, t) - blocks[s, :, t, :]).max() <= 1e-12 * scale
    np.testing.assert_allclose(dist.mean, plan.states @ system.position.T)


def _simulate_real_loop(system, tracker, runs, rng):
    """The LQG loop step by step on the deviation: true dynamics with sampled
    w_t, noisy measurements y_t, the Kalman filter, the LQR control."""
    A, B, C, W, V, F, G = system.A, system.B, system.C, system.W, system.V, tracker.F, tracker.G
    T, n, _ = A.shape
    k = C.shape[1]
    x = np.zeros((runs, n))
    xhat_prior = np.zeros((runs, n))  # xhat_{0|-1}
    pos = np.empty((runs, T + 1, system.d))
    pos[:, 0] = x @ system.position.T
    for t in range(T):
        y = x @ C[t].T + rng.multivariate_normal(np.zeros(k), V[t], size=runs, method="eigh")
        xhat = xhat_prior + (y - xhat_prior @ C[t].T) @ G[t].T
        u = xhat @ F[t].T
        w = rng.multivariate_normal(np.zeros(n), W[t], size=runs, method="eigh")
        x = x @ A[t].T + u @ B[t].T + w
        xhat_prior = xhat @ A[t].T + u @ B[t].T
        pos[:, t + 1] = x @ system.position.T
    return pos


@pytest.mark.parametrize("name, system, plan, Q, R", _cases(), ids=lambda c: c if isinstance(c, str) else "")
def test_agrees_with_simulated_loop(name, system, plan, Q, R):
    tracker = lqg_tracker(system, Q=Q, R=R)
    dist = closed_loop(system, tracker, plan)
    n = 20_000
    pos = _simulate_real_loop(system, tracker, n, np.random.default_rng(12345))
    dev = pos - pos.mean(axis=0)  # sample covariances

    def check(a, b, model):
        # standard error of a sample covariance of jointly Gaussian a, b:
        # Var = (s_aa s_bb + s_ab^2) / n, per entry
        emp = np.einsum("ri,rj->ij", a, b) / (n - 1)
        s_aa = np.einsum("ri,ri->i", a, a) / (n - 1)
        s_bb = np.einsum("ri,ri->i", b, b) / (n - 1)
        se = np.sqrt((np.outer(s_aa, s_bb) + emp**2) / n) + 1e-300
        z = np.abs(emp - model) / se
        return z.max()

    zmax = 0.0
    for t in range(1, dist.steps):
        zmax = max(zmax, check(dev[:, t], dev[:, t], dist.marginal_cov[t]))
        if t < dist.steps - 1:
            zmax = max(zmax, check(dev[:, t], dev[:, t + 1], dist.consecutive_cov[t]))
    assert zmax < 5.0
    # step 0 is exactly the plan
    np.testing.assert_array_equal(dist.marginal_cov[0], 0.0)


def test_closed_loop_rejects_mismatch(ground_plan, ground_system):
    tracker = lqg_tracker(ground_system)
    other = Plan.from_waypoints([[0, 0], [1, 1]], steps=3)
    with pytest.raises(ValueError, match="plan: has 3 steps but the system has"):
        closed_loop(ground_system, tracker, other)
