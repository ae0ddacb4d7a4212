"""What happens between the sampling instants: a model's intra-step law.

A sampled-data loop holds the control over each step (zero-order hold) and
measures only at the instants. Between them the deviation follows a
continuous-time linear stochastic differential equation,

    dx = (A x + B u_t) ds + dbeta,   Cov dbeta = Q ds,   s in [0, h_t],

whose exact discretization over the whole step is the model's discrete-time
system (van Loan 1978):

    Phi(s) = e^{A s},  Gamma(s) = int_0^s e^{A r} dr B,
    W(s) = int_0^s e^{A r} Q e^{A^T r} dr.

Two kinds of path:

* ``'brownian'``: the state is the position, A = 0 and B = I in units of
  one step (h_t = 1), so x(t + tau) = x_t + tau u_t + B_t(tau) with a
  Brownian motion of covariance tau W_t (the paper's ground robot). Given
  the deviations at both ends of a step the path between is a Brownian
  bridge, mean the linear interpolation, covariance tau (1 - tau) W_t.
* ``'smooth'``: the noise and the control enter only derivatives of the
  position (P Q P^T = 0 and P B = 0), so the position is differentiable
  with velocity P A x (the double integrator with white acceleration noise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ._validate import as_array, check_psd

__all__ = ["ZeroOrderHold", "van_loan"]

Path = Literal["brownian", "smooth"]


def van_loan(A: np.ndarray, B: np.ndarray, Q: np.ndarray, s: np.ndarray):
    """Exact discretization of dx = (A x + B u) ds + dbeta over durations s.

    Parameters
    ----------
    A : ndarray, shape (T, n, n)
    B : ndarray, shape (T, n, m)
    Q : ndarray, shape (T, n, n)
        Noise intensity (covariance per unit time).
    s : ndarray, shape (T,)
        Durations.

    Returns
    -------
    Phi : ndarray, shape (T, n, n)
    Gamma : ndarray, shape (T, n, m)
    W : ndarray, shape (T, n, n)
        Symmetrized.

    References
    ----------
    C. F. van Loan, "Computing integrals involving the matrix exponential",
    IEEE Trans. Automatic Control 23 (1978) 395-404.
    """
    from scipy.linalg import expm

    T, n, m = B.shape
    s = np.asarray(s, float)[:, None, None]
    M = np.zeros((T, n + m, n + m))
    M[:, :n, :n] = A
    M[:, :n, n:] = B
    E = expm(M * s)
    Phi, Gamma = E[:, :n, :n], E[:, :n, n:]
    N = np.zeros((T, 2 * n, 2 * n))
    N[:, :n, :n] = -A
    N[:, :n, n:] = Q
    N[:, n:, n:] = np.swapaxes(A, 1, 2)
    F = expm(N * s)
    W = np.swapaxes(F[:, n:, n:], 1, 2) @ F[:, :n, n:]
    return Phi, Gamma, 0.5 * (W + np.swapaxes(W, 1, 2))


@dataclass(frozen=True, eq=False)
class ZeroOrderHold:
    """The intra-step law of a sampled-data model (module notes).

    Attributes
    ----------
    A : ndarray, shape (T, n, n)
        Continuous-time drift of the deviation.
    B : ndarray, shape (T, n, m)
        Continuous-time input matrix (the control is held over the step).
    Q : ndarray, shape (T, n, n)
        White-noise intensity.
    duration : ndarray, shape (T,)
        Length of each step in the time unit of A, B, Q.
    position : ndarray, shape (d, n)
        Position = position @ x.
    path : {'brownian', 'smooth'}
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    duration: np.ndarray
    position: np.ndarray
    path: Path

    def __post_init__(self):
        A = as_array(self.A, "intra_step.A", ndim=3)
        T, n, _ = A.shape
        B = as_array(self.B, "intra_step.B", ndim=3)
        Q = as_array(self.Q, "intra_step.Q", shape=(T, n, n))
        dur = as_array(self.duration, "intra_step.duration", shape=(T,))
        P = as_array(self.position, "intra_step.position", ndim=2)
        if A.shape != (T, n, n) or B.shape[:2] != (T, n) or P.shape[1] != n:
            raise ValueError(f"intra_step: inconsistent shapes A {A.shape}, B {B.shape}, position {P.shape}")
        if not np.all(dur > 0):
            raise ValueError("intra_step.duration: every step needs a positive duration")
        check_psd(Q, "intra_step.Q")
        if self.path not in ("brownian", "smooth"):
            raise ValueError(f"intra_step.path: expected 'brownian' or 'smooth', got {self.path!r}")
        if self.path == "brownian" and (np.any(A != 0) or P.shape[0] != n or not np.array_equal(P, np.eye(n))):
            raise ValueError("intra_step: a 'brownian' path needs the state to be the position and A = 0")
        if self.path == "smooth":
            PQP = P @ Q @ P.T
            if np.abs(P @ B).max(initial=0.0) > 0 or np.abs(PQP).max(initial=0.0) > 1e-14 * max(1.0, np.abs(Q).max()):
                raise ValueError("intra_step: a 'smooth' path needs noise and control to enter only derivatives of the position")
        for name, arr in (("A", A), ("B", B), ("Q", Q), ("duration", dur), ("position", P)):
            arr = np.ascontiguousarray(arr)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def T(self) -> int:
        return self.A.shape[0]

    def discretize(self, fraction: float = 1.0):
        """(Phi, Gamma, W) over ``fraction`` of each step, shapes (T, n, n),
        (T, n, m), (T, n, n)."""
        if self.path == "brownian":  # closed form: Phi = I, Gamma = s B, W = s Q
            T, n, _ = self.A.shape
            s = fraction * self.duration[:, None, None]
            return np.broadcast_to(np.eye(n), (T, n, n)).copy(), s * self.B, s * self.Q
        return van_loan(self.A, self.B, self.Q, fraction * self.duration)

    @property
    def bridge_cov(self) -> np.ndarray:
        """W_t of the Brownian bridge of each step, shape (T, d, d) ('brownian' only)."""
        if self.path != "brownian":
            raise ValueError("intra_step: the path is smooth, not a Brownian bridge")
        return self.Q * self.duration[:, None, None]

    @property
    def velocity_map(self) -> np.ndarray:
        """Velocity = velocity_map @ x, shape (T, d, n) ('smooth' only): P A."""
        if self.path != "smooth":
            raise ValueError("intra_step: a Brownian path has no velocity")
        return self.position @ self.A
