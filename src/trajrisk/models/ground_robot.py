"""The paper's ground robot (Sec. IV): x_{t+1} = x_t + u_t + w_t, y_t = x_t + v_t.

The process noise grows with the distance travelled, W_t = |x_{t+1}^plan -
x_t^plan| Z; the position is measured with noise V (C = I). The paper does
not give C, V, Q, R: these defaults are our choice.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_array, check_psd
from ..intra_step import ZeroOrderHold
from ..plans import Plan
from ..systems import LinearGaussianSystem
from . import ModelType, register_model

__all__ = ["ground_robot"]


def _matrix(x, name: str, d: int) -> np.ndarray:
    M = as_array(x, name)
    if M.ndim == 0:
        return M * np.eye(d)
    if M.shape != (d, d):
        raise ValueError(f"{name}: expected a scalar or a {d}x{d} matrix, got shape {M.shape}")
    return M


def ground_robot(plan: Plan, Z=1e-3, V=1e-3) -> LinearGaussianSystem:
    """The paper's ground robot along ``plan``.

    Parameters
    ----------
    plan : Plan
        States of shape (T+1, d) are positions.
    Z : float or ndarray, shape (d, d)
        Process noise per unit length (a scalar is that multiple of I).
    V : float or ndarray, shape (d, d)
        Measurement noise covariance (C = I).

    Returns
    -------
    LinearGaussianSystem
        A = B = C = I, W_t = |x_{t+1}^plan - x_t^plan| Z, V_t = V; its
        intra-step law is Brownian: x(t + tau) = x_t + tau u_t + B_t(tau)
        with Cov B_t(tau) = tau W_t (time in steps).
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan: expected a Plan (e.g. Plan.from_waypoints(points, step=0.02)), got {type(plan).__name__}")
    d = plan.states.shape[1]
    Zm = _matrix(Z, "Z", d)
    Vm = _matrix(V, "V", d)
    check_psd(Zm[None], "Z")
    lengths = np.linalg.norm(np.diff(plan.states, axis=0), axis=1)
    eye = np.eye(d)
    T = plan.T
    W = lengths[:, None, None] * Zm
    intra = ZeroOrderHold(A=np.zeros((T, d, d)), B=np.broadcast_to(eye, (T, d, d)), Q=W, duration=np.ones(T),
                          position=eye, path="brownian")
    return LinearGaussianSystem(
        A=np.broadcast_to(eye, (T, d, d)),
        B=np.broadcast_to(eye, (T, d, d)),
        C=np.broadcast_to(eye, (T, d, d)),
        W=W,
        V=np.broadcast_to(Vm, (T, d, d)),
        position=eye,
        intra_step=intra,
    )


register_model(
    ModelType(
        name="ground_robot",
        section="noise",
        defaults={"Z": 1.0e-3, "V": 1.0e-3},
        build=ground_robot,
        state_dim=lambda d: d,
        description="x_{t+1} = x_t + u_t + w_t, W_t = |x_{t+1}^plan - x_t^plan| Z, C = I",
    )
)
