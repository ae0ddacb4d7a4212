"""A double integrator given in continuous time: white acceleration noise, held control.

State [position (d), velocity (d)]; dp = v ds, dv = (u_t + noise) ds with
noise intensity q (covariance per unit time); the acceleration u_t is held
over each step of duration dt (zero-order hold) and the position is measured
at the instants with noise V. The discrete-time system is the exact (van
Loan) discretization:

    A = [[I, dt I], [0, I]],  B = [[dt^2/2 I], [dt I]],
    W = [[dt^3/3 q, dt^2/2 q], [dt^2/2 q, dt q]].

Between the instants the position is differentiable (its intra-step law is
'smooth', :mod:`trajrisk.intra_step`), so the expected number of entries into
an obstacle is finite (Rice's formula). Plans are given as states
[position, velocity].
"""

from __future__ import annotations

import numpy as np

from ..intra_step import ZeroOrderHold
from ..plans import Plan
from ..systems import LinearGaussianSystem
from . import ModelType, register_model
from .ground_robot import _matrix

__all__ = ["double_integrator"]


def double_integrator(plan: Plan, q=1e-2, V=1e-4, dt=0.1) -> LinearGaussianSystem:
    """The continuous-time double integrator along ``plan``, discretized exactly.

    Parameters
    ----------
    plan : Plan
        States of shape (T+1, 2d): [position, velocity].
    q : float or ndarray, shape (d, d)
        White acceleration noise intensity (a scalar is that multiple of I).
    V : float or ndarray, shape (d, d)
        Position measurement noise covariance.
    dt : float
        Step duration.

    Returns
    -------
    LinearGaussianSystem
        With its 'smooth' intra-step law.
    """
    from .._validate import check_psd

    if not isinstance(plan, Plan):
        raise ValueError(f"plan: expected a Plan with states [position, velocity], got {type(plan).__name__}")
    n = plan.states.shape[1]
    if n % 2:
        raise ValueError(f"plan: states need [position, velocity] (an even number of coordinates), got {n}")
    d = n // 2
    qm = _matrix(q, "q", d)
    Vm = _matrix(V, "V", d)
    check_psd(qm[None], "q")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt: expected a positive number, got {dt!r}") from None
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError(f"dt: expected a positive number, got {dt}")
    T = plan.T
    I, Z = np.eye(d), np.zeros((d, d))
    Ac = np.block([[Z, I], [Z, Z]])
    Bc = np.vstack([Z, I])
    Qc = np.block([[Z, Z], [Z, qm]])
    rep = lambda M: np.broadcast_to(M, (T, *M.shape))  # noqa: E731
    position = np.hstack([I, Z])
    law = ZeroOrderHold(A=rep(Ac), B=rep(Bc), Q=rep(Qc), duration=np.full(T, dt), position=position, path="smooth")
    A, B, W = law.discretize(1.0)
    return LinearGaussianSystem(A=A, B=B, C=rep(position), W=W, V=rep(Vm), position=position, intra_step=law)


register_model(
    ModelType(
        name="double_integrator",
        section="noise",
        defaults={"q": 1.0e-2, "V": 1.0e-4, "dt": 0.1},
        build=double_integrator,
        state_dim=lambda d: 2 * d,
        description="continuous-time double integrator: white acceleration noise q, held control, step dt",
    )
)
