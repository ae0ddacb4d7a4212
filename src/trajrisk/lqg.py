"""The LQG tracking controller: finite-horizon LQR gains and Kalman gains.

Exactly as in the paper (Sec. III.A): the cost is
sum_{t=0}^{T-1} E[|x_{t+1}|_{Q_t}^2 + |u_t|_{R_t}^2], so the backward Riccati
recursion starts from H_{T-1} = Q_{T-1}; the Kalman filter starts from
P_{0|0} = 0 (the robot starts exactly on the plan), hence G_0 = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import check_pd, check_psd, per_step
from .systems import LinearGaussianSystem

__all__ = ["lqr_gains", "kalman_gains", "LQGTracker", "lqg_tracker"]


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def _solve_pd(S: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """S^{-1} rhs for symmetric PSD S; the pseudo-inverse where S is singular
    (perfect measurements along some direction), which is the minimum-variance
    gain because range(C P C^T) lies in range(S)."""
    try:
        return np.linalg.solve(S, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(S, hermitian=True) @ rhs


def lqr_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray):
    """Finite-horizon LQR by the backward Riccati recursion (paper, Sec. III.A).

    F_t = -(B_t^T H_t B_t + R_t)^{-1} B_t^T H_t A_t,
    H_{T-1} = Q_{T-1},
    H_{t-1} = Q_{t-1} + A_t^T H_t A_t - A_t^T H_t B_t (B_t^T H_t B_t + R_t)^{-1} B_t^T H_t A_t.

    Parameters
    ----------
    A : ndarray, shape (T, n, n)
    B : ndarray, shape (T, n, m)
    Q : ndarray, shape (T, n, n)
        Weights on x_{t+1}, positive semidefinite.
    R : ndarray, shape (T, m, m)
        Weights on u_t, positive definite.

    Returns
    -------
    F : ndarray, shape (T, m, n)
        Feedback gains, u_t = F_t xhat_{t|t}.
    H : ndarray, shape (T, n, n)
        Cost-to-go matrices H_t (weight on x_{t+1}).
    """
    T, n, m = B.shape
    F = np.empty((T, m, n))
    H = np.empty((T, n, n))
    Ht = Q[T - 1]
    for t in range(T - 1, -1, -1):
        H[t] = Ht
        HB = Ht @ B[t]
        F[t] = -np.linalg.solve(B[t].T @ HB + R[t], HB.T @ A[t])
        if t > 0:
            # Q + A^T H A - A^T H B (B^T H B + R)^{-1} B^T H A, with F substituted.
            Ht = _sym(Q[t - 1] + A[t].T @ Ht @ A[t] + A[t].T @ HB @ F[t])
    return F, H


def kalman_gains(A: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray):
    """Kalman gains by the forward Riccati recursion from P_{0|0} = 0 (paper, Sec. III.A).

    P_{t|t-1} = A_{t-1} P_{t-1|t-1} A_{t-1}^T + W_{t-1},
    G_t = P_{t|t-1} C_t^T (C_t P_{t|t-1} C_t^T + V_t)^{-1},
    P_{t|t} = (I - G_t C_t) P_{t|t-1} (I - G_t C_t)^T + G_t V_t G_t^T
    (Joseph form of the paper's P_{t|t}^{-1} = P_{t|t-1}^{-1} + C^T V^{-1} C,
    which needs no inverse of a singular P). P_{0|-1} = 0, so G_0 = 0.

    Parameters
    ----------
    A : ndarray, shape (T, n, n)
    C : ndarray, shape (T, k, n)
    W : ndarray, shape (T, n, n)
    V : ndarray, shape (T, k, k)

    Returns
    -------
    G : ndarray, shape (T, n, k)
        Gains G_0 .. G_{T-1}.
    P_prior : ndarray, shape (T, n, n)
        P_{t|t-1} for t = 0..T-1 (P_{0|-1} = 0).
    P_post : ndarray, shape (T, n, n)
        P_{t|t} for t = 0..T-1.
    """
    T, k, n = C.shape
    G = np.empty((T, n, k))
    P_prior = np.empty((T, n, n))
    P_post = np.empty((T, n, n))
    P = np.zeros((n, n))
    I = np.eye(n)
    for t in range(T):
        P_prior[t] = P
        PCt = P @ C[t].T
        S = C[t] @ PCt + V[t]
        G[t] = _solve_pd(S, PCt.T).T
        IGC = I - G[t] @ C[t]
        Pp = _sym(IGC @ P @ IGC.T + G[t] @ V[t] @ G[t].T)
        P_post[t] = Pp
        P = _sym(A[t] @ Pp @ A[t].T + W[t])
    return G, P_prior, P_post


@dataclass(frozen=True, eq=False)
class LQGTracker:
    """Gains of the LQG tracker u_t = F_t xhat_{t|t}.

    Attributes
    ----------
    F : ndarray, shape (T, m, n)
        LQR gains.
    G : ndarray, shape (T, n, k)
        Kalman gains.
    """

    F: np.ndarray
    G: np.ndarray


def lqg_tracker(system: LinearGaussianSystem, Q=1.0, R=1.0) -> LQGTracker:
    """Design the LQG tracker of ``system`` by the separation principle.

    Parameters
    ----------
    system : LinearGaussianSystem
    Q : float, ndarray (n, n) or (T, n, n)
        State weights (on x_{t+1}), positive semidefinite; a scalar is q I.
    R : float, ndarray (m, m) or (T, m, m)
        Control weights, positive definite; a scalar is r I.
    """
    if not isinstance(system, LinearGaussianSystem):
        raise ValueError(f"system: expected a LinearGaussianSystem (e.g. ground_robot(plan)), got {type(system).__name__}")
    T, n, m = system.B.shape
    Qa = per_step(Q, "Q", T, (n, n))
    Ra = per_step(R, "R", T, (m, m))
    check_psd(Qa, "Q")
    check_pd(Ra, "R")
    F, _ = lqr_gains(system.A, system.B, Qa, Ra)
    G, _, _ = kalman_gains(system.A, system.C, system.W, system.V)
    return LQGTracker(F=F, G=G)
