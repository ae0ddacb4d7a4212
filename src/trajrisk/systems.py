"""Time-varying linear Gaussian systems of the deviation from the plan.

x_{t+1} = A_t x_t + B_t u_t + w_t,  w_t ~ N(0, W_t)
y_t     = C_t x_t + v_t,            v_t ~ N(0, V_t),     t = 0..T-1
(paper, Sec. III.A, eq. "deviation from the planned path"); the robot's
position is ``position @ x``. The models that build such systems along a
plan are in :mod:`trajrisk.models`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validate import as_array, check_psd, per_step

__all__ = ["LinearGaussianSystem"]


@dataclass(frozen=True, eq=False)
class LinearGaussianSystem:
    """Time-varying linear Gaussian system over T steps.

    Attributes
    ----------
    A : ndarray, shape (T, n, n)
    B : ndarray, shape (T, n, m)
    C : ndarray, shape (T, k, n)
    W : ndarray, shape (T, n, n)
        Process noise covariances, symmetric positive semidefinite.
    V : ndarray, shape (T, k, k)
        Measurement noise covariances, symmetric positive semidefinite (the
        innovation covariance C P C^T + V must be invertible where used).
    position : ndarray, shape (d, n)
        Map from state to configuration space.
    intra_step : ZeroOrderHold or None
        What happens between the instants (:mod:`trajrisk.intra_step`),
        when the model defines it; needed for continuous-time risk.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    V: np.ndarray
    position: np.ndarray
    intra_step: Any = None

    def __post_init__(self):
        A = as_array(self.A, "A")
        if A.ndim == 2:
            raise ValueError("A: use LinearGaussianSystem.time_invariant(...) for a single matrix")
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A: expected shape (T, n, n), got {A.shape}")
        T, n, _ = A.shape
        if T < 1:
            raise ValueError("A: need at least one step")
        B = as_array(self.B, "B")
        if B.ndim != 3 or B.shape[:2] != (T, n):
            raise ValueError(f"B: expected shape ({T}, {n}, m), got {B.shape}")
        C = as_array(self.C, "C")
        if C.ndim != 3 or C.shape[0] != T or C.shape[2] != n:
            raise ValueError(f"C: expected shape ({T}, k, {n}), got {C.shape}")
        k = C.shape[1]
        W = per_step(self.W, "W", T, (n, n))
        V = per_step(self.V, "V", T, (k, k))
        check_psd(W, "W")
        check_psd(V, "V")
        P = as_array(self.position, "position", ndim=2)
        if P.shape[1] != n:
            raise ValueError(f"position: expected shape (d, {n}), got {P.shape}")
        if P.shape[0] < 1:
            raise ValueError("position: needs at least one row")
        law = self.intra_step
        if law is not None and (getattr(law, "T", None) != T or law.position.shape != P.shape):
            raise ValueError(f"intra_step: expected a ZeroOrderHold of {T} steps with position shape {P.shape}")
        for name, arr in (("A", A), ("B", B), ("C", C), ("W", W), ("V", V), ("position", P)):
            arr = np.ascontiguousarray(arr)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def T(self) -> int:
        return self.A.shape[0]

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[1]

    @property
    def d(self) -> int:
        """Configuration-space dimension."""
        return self.position.shape[0]

    @classmethod
    def time_invariant(cls, A, B, C, W, V, position, T: int) -> "LinearGaussianSystem":
        """The same (A, B, C, W, V) at each of T steps; scalars W, V mean multiples of I."""
        if isinstance(T, bool) or not isinstance(T, (int, np.integer)) or T < 1:
            raise ValueError(f"T: must be a positive integer, got {T!r}")
        A = as_array(A, "A", ndim=2)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"A: must be square, got shape {A.shape}")
        n = A.shape[0]
        B = as_array(B, "B", ndim=2)
        if B.shape[0] != n:
            raise ValueError(f"B: expected {n} rows (the state dimension), got shape {B.shape}")
        C = as_array(C, "C", ndim=2)
        if C.shape[1] != n:
            raise ValueError(f"C: expected {n} columns (the state dimension), got shape {C.shape}")
        rep = lambda M: np.broadcast_to(M, (T, *M.shape))  # noqa: E731
        return cls(A=rep(A), B=rep(B), C=rep(C), W=W, V=V, position=position)
