"""A general time-invariant linear model (the scenario's ``system:`` mapping).

x_{t+1} = A x_t + B u_t + w_t, w_t ~ N(0, W); y_t = C x_t + v_t,
v_t ~ N(0, V); the position is ``position @ x``.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_array
from ..plans import Plan
from ..systems import LinearGaussianSystem
from . import REQUIRED, ModelType, register_model

__all__ = ["linear_system"]


def linear_system(plan: Plan, A, B, W, V, position, C=None) -> LinearGaussianSystem:
    """The same (A, B, C, W, V) at every step of ``plan``; C = I by default.

    W and V may be scalars (multiples of I).
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan: expected a Plan, got {type(plan).__name__}")
    n = np.shape(A)[0] if np.ndim(A) == 2 else None
    C = np.eye(n) if C is None and n is not None else C
    position = as_array(position, "position", ndim=2)
    return LinearGaussianSystem.time_invariant(A, B, C, W, V, position, plan.T)


register_model(
    ModelType(
        name="linear",
        section="system",
        defaults={"A": REQUIRED, "B": REQUIRED, "C": None, "W": REQUIRED, "V": REQUIRED, "position": REQUIRED},
        build=linear_system,
        description="any time-invariant linear model: system: {A, B, C, W, V, position}",
    )
)
