import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from trajrisk.lqg import kalman_gains, lqg_tracker, lqr_gains
from trajrisk.systems import LinearGaussianSystem


def _system(T):
    A = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.0, -0.2, 0.9]])
    B = np.array([[0.0], [0.0], [0.1]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    W = np.diag([1e-3, 2e-3, 5e-3])
    V = np.array([[1e-2, 2e-3], [2e-3, 3e-2]])
    return LinearGaussianSystem.time_invariant(A, B, C, W, V, position=np.eye(3)[:2], T=T), (A, B, C, W, V)


def test_gains_converge_to_dare():
    T = 600
    system, (A, B, C, W, V) = _system(T)
    Q = np.diag([1.0, 0.5, 0.1])
    R = np.array([[0.3]])
    F, H = lqr_gains(system.A, system.B, np.broadcast_to(Q, (T, 3, 3)), np.broadcast_to(R, (T, 1, 1)))
    X = solve_discrete_are(A, B, Q, R)
    F_inf = -np.linalg.solve(B.T @ X @ B + R, B.T @ X @ A)
    np.testing.assert_allclose(H[0], X, rtol=1e-8, atol=1e-8 * np.abs(X).max())
    np.testing.assert_allclose(F[0], F_inf, rtol=1e-8, atol=1e-8 * np.abs(F_inf).max())
    G, P_prior, _ = kalman_gains(system.A, system.C, system.W, system.V)
    P = solve_discrete_are(A.T, C.T, W, V)
    G_inf = P @ C.T @ np.linalg.inv(C @ P @ C.T + V)
    np.testing.assert_allclose(P_prior[-1], P, rtol=1e-8, atol=1e-8 * np.abs(P).max())
    np.testing.assert_allclose(G[-1], G_inf, rtol=1e-8, atol=1e-8 * np.abs(G_inf).max())


def test_first_steps_match_the_paper_recursions():
    system, (A, B, C, W, V) = _system(3)
    Q, R = np.eye(3), np.eye(1)
    F, H = lqr_gains(system.A, system.B, np.broadcast_to(Q, (3, 3, 3)), np.broadcast_to(R, (3, 1, 1)))
    # H_{T-1} = Q_{T-1}; H_{t-1} = Q + A^T H A - A^T H B (B^T H B + R)^-1 B^T H A
    np.testing.assert_allclose(H[2], Q)
    H1 = Q + A.T @ Q @ A - A.T @ Q @ B @ np.linalg.inv(B.T @ Q @ B + R) @ B.T @ Q @ A
    np.testing.assert_allclose(H[1], H1, rtol=1e-13)
    np.testing.assert_allclose(F[1], -np.linalg.inv(B.T @ H1 @ B + R) @ B.T @ H1 @ A, rtol=1e-12)
    G, P_prior, P_post = kalman_gains(system.A, system.C, system.W, system.V)
    np.testing.assert_array_equal(G[0], 0.0)  # P_{0|0} = 0
    np.testing.assert_allclose(P_prior[1], W)
    P1 = np.linalg.inv(np.linalg.inv(W) + C.T @ np.linalg.inv(V) @ C)  # paper's information form
    np.testing.assert_allclose(P_post[1], P1, rtol=1e-10)
    np.testing.assert_allclose(G[1], W @ C.T @ np.linalg.inv(C @ W @ C.T + V), rtol=1e-12)


@pytest.mark.parametrize(
    "Q, R, message",
    [
        (1.0, 0.0, r"R\[0\]: not positive definite"),
        (1.0, -1.0, r"R\[0\]: not positive definite"),
        (np.diag([1.0, -1.0, 1.0]), 1.0, r"Q\[0\]: not positive semidefinite"),
        (np.eye(2), 1.0, "Q: expected shape"),
        (1.0, np.nan, "R: contains NaN"),
    ],
)
def test_bad_weights(Q, R, message):
    system, _ = _system(5)
    with pytest.raises(ValueError, match=message):
        lqg_tracker(system, Q=Q, R=R)
