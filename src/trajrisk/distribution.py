"""The joint Gaussian distribution of a closed-loop trajectory's positions.

The augmented deviation xbar_t is a zero-mean Gauss-Markov chain
xbar_{t+1} = Abar_t xbar_t + wbar_t. Its marginal covariances follow
Sigma_{t+1} = Abar_t Sigma_t Abar_t^T + Wbar_t and its cross-covariances are
Cov(xbar_t, xbar_s) = Abar_{t-1} ... Abar_s Sigma_s for s < t. This is the
paper's N diag(Wbar) N^T (Sec. III.B, eq. X_traj) without the dense matrix.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ._linalg import psd_factor
from ._validate import as_array, check_psd

__all__ = ["TrajectoryDistribution"]


def _check_count(n) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n: must be a non-negative integer, got {n!r}")


@dataclass(frozen=True, eq=False)
class TrajectoryDistribution:
    """Positions x_0..x_T of an executed trajectory: jointly Gaussian.

    Build with :func:`trajrisk.closed_loop.closed_loop` or
    :meth:`from_chain`; :meth:`from_dense` wraps any joint Gaussian (tests).

    Attributes
    ----------
    mean : ndarray, shape (T+1, d)
        Planned positions (the deviation has mean zero).
    transition : ndarray, shape (T, N, N)
        Abar_t of the Gauss-Markov chain of the augmented state.
    noise_cov : ndarray, shape (T, N, N)
        Wbar_t.
    state_cov : ndarray, shape (T+1, N, N)
        Sigma_t = Cov(xbar_t).
    position_map : ndarray, shape (d, N)
        Position deviation = position_map @ xbar_t.
    intra_step : IntraStepLoop or None
        The closed loop between the instants
        (:class:`trajrisk.closed_loop.IntraStepLoop`), when the model defines
        it: what continuous-time risk needs.
    """

    mean: np.ndarray
    transition: np.ndarray
    noise_cov: np.ndarray
    state_cov: np.ndarray
    position_map: np.ndarray
    intra_step: Any = None

    # ----------------------------------------------------------- constructors
    @classmethod
    def from_chain(cls, mean, transition, noise_cov, position_map, initial_cov=None, intra_step=None) -> "TrajectoryDistribution":
        """Propagate Sigma_{t+1} = Abar_t Sigma_t Abar_t^T + Wbar_t from Sigma_0.

        Parameters
        ----------
        mean : array_like, shape (T+1, d)
        transition : array_like, shape (T, N, N)
        noise_cov : array_like, shape (T, N, N)
        position_map : array_like, shape (d, N)
        initial_cov : array_like, shape (N, N), optional
            Sigma_0; zero by default (the robot starts on the plan).
        intra_step : IntraStepLoop, optional
            The closed loop between the instants (kept as given).
        """
        mean = as_array(mean, "mean", ndim=2)
        A = as_array(transition, "transition", ndim=3)
        W = as_array(noise_cov, "noise_cov", ndim=3)
        P = as_array(position_map, "position_map", ndim=2)
        T, N, N2 = A.shape
        if N != N2:
            raise ValueError(f"transition: expected shape (T, N, N), got {A.shape}")
        if W.shape != (T, N, N):
            raise ValueError(f"noise_cov: expected shape {A.shape} like transition, got {W.shape}")
        if T:
            check_psd(W, "noise_cov")
        if mean.shape != (T + 1, P.shape[0]) or P.shape[1] != N:
            raise ValueError(f"mean: expected shape ({T + 1}, {P.shape[0]}), got {mean.shape}")
        S = np.empty((T + 1, N, N))
        if initial_cov is None:
            S[0] = 0.0
        else:
            S0 = as_array(initial_cov, "initial_cov", ndim=2)
            if S0.shape != (N, N):
                raise ValueError(f"initial_cov: expected shape ({N}, {N}), got {S0.shape}")
            check_psd(S0[None], "initial_cov")
            S[0] = S0
        for t in range(T):
            St = A[t] @ S[t] @ A[t].T + W[t]
            S[t + 1] = 0.5 * (St + St.T)
        return cls(mean=mean, transition=A, noise_cov=W, state_cov=S, position_map=P, intra_step=intra_step)

    @classmethod
    def from_dense(cls, mean, cov) -> "TrajectoryDistribution":
        """Any joint Gaussian of T+1 positions, as a Gauss-Markov chain.

        The chain's state is the history [x_t, x_{t-1}, ..., x_0, 0, ...]
        (dimension (T+1) d); each step regresses x_{t+1} on the history.
        Meant for tests and small cases.

        Parameters
        ----------
        mean : array_like, shape (T+1, d)
        cov : array_like, shape ((T+1) d, (T+1) d)
            Covariance of the stacked positions [x_0; x_1; ...; x_T].
        """
        mean = as_array(mean, "mean", ndim=2)
        K = as_array(cov, "cov", ndim=2)
        T1, d = mean.shape
        N = T1 * d
        if K.shape != (N, N):
            raise ValueError(f"cov: expected shape ({N}, {N}), got {K.shape}")
        K = 0.5 * (K + K.T)
        blocks = K.reshape(T1, d, T1, d)
        # history order h_t = [x_t, ..., x_0]: index j <-> time t - j
        A = np.zeros((T1 - 1, N, N))
        W = np.zeros((T1 - 1, N, N))
        for t in range(T1 - 1):
            times = np.arange(t, -1, -1)
            Khh = blocks[np.ix_(times, np.arange(d), times, np.arange(d))].reshape((t + 1) * d, (t + 1) * d)
            Knh = blocks[t + 1][:, times, :].reshape(d, (t + 1) * d)
            beta = Knh @ np.linalg.pinv(Khh, hermitian=True)
            A[t, :d, : (t + 1) * d] = beta
            A[t, d : (t + 2) * d, : (t + 1) * d] = np.eye((t + 1) * d)
            Wc = blocks[t + 1, :, t + 1, :] - beta @ Knh.T
            W[t, :d, :d] = 0.5 * (Wc + Wc.T)
        S0 = np.zeros((N, N))
        S0[:d, :d] = blocks[0, :, 0, :]
        P = np.zeros((d, N))
        P[:, :d] = np.eye(d)
        return cls.from_chain(mean, A, W, P, S0)

    # ------------------------------------------------------------- properties
    @property
    def T(self) -> int:
        """Number of steps T."""
        return self.transition.shape[0]

    @property
    def steps(self) -> int:
        """Number of positions T+1."""
        return self.mean.shape[0]

    @property
    def dim(self) -> int:
        """Configuration-space dimension d."""
        return self.mean.shape[1]

    @cached_property
    def marginal_cov(self) -> np.ndarray:
        """X_t = Cov(x_t), shape (T+1, d, d)."""
        P = self.position_map
        X = P @ self.state_cov @ P.T
        return 0.5 * (X + np.swapaxes(X, 1, 2))

    @cached_property
    def consecutive_cov(self) -> np.ndarray:
        """cov(t, t+1) = E[(x_t - m_t)(x_{t+1} - m_{t+1})^T], shape (T, d, d).

        Cov(xbar_{t+1}, xbar_t) = Abar_t Sigma_t, so cov(t, t+1) = P Sigma_t Abar_t^T P^T.
        """
        P = self.position_map
        return P @ self.state_cov[:-1] @ np.swapaxes(self.transition, 1, 2) @ P.T

    @cached_property
    def pair_cov(self) -> np.ndarray:
        """cov(s, t) for all pairs, shape (T+1, T+1, d, d); ``[t, t]`` is X_t.

        Built step by step: Z_t = [Abar_{t-1} ... Abar_s Sigma_s P^T]_{s <= t},
        an N x (t+1) d matrix, so that E[(x_t - m)(x_s - m)^T] = P Z_t[s] and
        Z_{t+1} = [Abar_t Z_t, Sigma_{t+1} P^T]: one matrix product per step
        (T in all, O(T^2 N^2 d) work, instead of T^2 / 2 small ones) and
        (T+1)^2 d^2 memory.
        """
        T1, d = self.steps, self.dim
        out = np.empty((T1, T1, d, d))
        for t, E in self._rows_after(0, T1):
            out[t, : t + 1] = E
        # the upper triangle by the transposed lower one, in tiles that fit
        # the cache (a plain transposed copy of the whole array is 3x slower)
        b = 64
        for i in range(0, T1, b):
            tile = out[i : i + b, i : i + b]  # on the diagonal: its own lower part
            upper = np.triu(np.ones(tile.shape[:2], dtype=bool), 1)
            tile[upper] = np.swapaxes(tile, 0, 1).swapaxes(2, 3)[upper]
            for j in range(i + b, T1, b):
                out[i : i + b, j : j + b] = np.swapaxes(out[j : j + b, i : i + b], 0, 1).swapaxes(2, 3)
        idx = np.arange(T1)
        out[idx, idx] = self.marginal_cov
        return out

    def _rows_after(self, s0: int, s1: int):
        """For t = s0, ..., T: (t, E) with E[j] = E[(x_t - m)(x_{s0+j} - m)^T]
        for the steps s0 <= s0 + j <= min(t, s1 - 1), shape (k, d, d)."""
        T1, d = self.steps, self.dim
        P = self.position_map
        N = P.shape[1]
        SP = self.state_cov[s0:s1] @ P.T  # (s1 - s0, N, d)
        Z = np.empty((N, (s1 - s0) * d))
        for t in range(s0, T1):
            k = min(t, s1 - 1) - s0 + 1  # columns s0 .. min(t, s1 - 1)
            if t > s0:
                j = min(t - s0, s1 - s0) * d  # the columns already there
                Z[:, :j] = self.transition[t - 1] @ Z[:, :j]
            if t < s1:
                Z[:, (t - s0) * d : (t - s0 + 1) * d] = SP[t - s0]
            yield t, (P @ Z[:, : k * d]).reshape(d, k, d).transpose(1, 0, 2)

    def cov_rows(self, s0: int, s1: int) -> np.ndarray:
        """cov(s, t) for the rows s0 <= s < s1 and every later step t > s.

        The blocks of :attr:`pair_cov` above its diagonal, computed step by
        step from the block's own state covariances (one matrix product per
        later step), so that all pairs of a long plan can be visited in
        blocks without the (T+1)^2 d^2 array.

        Returns
        -------
        ndarray, shape (s1 - s0, T+1, d, d)
            ``[i, t]`` = E[(x_{s0+i} - m)(x_t - m)^T] for t > s0 + i; zero
            for t <= s0 + i.
        """
        T1, d = self.steps, self.dim
        if not (0 <= s0 <= s1 <= T1):
            raise ValueError(f"s0, s1: expected 0 <= s0 <= s1 <= {T1}, got {s0}, {s1}")
        n = s1 - s0
        out = np.zeros((n, T1, d, d))
        if n == 0:
            return out
        for t, E in self._rows_after(s0, s1):
            k = min(t - s0, n)  # rows s < t
            if k:
                out[:k, t] = np.swapaxes(E[:k], 1, 2)
        return out

    def cov(self, s: int, t: int) -> np.ndarray:
        """E[(x_s - m_s)(x_t - m_t)^T], shape (d, d)."""
        T1 = self.steps
        for name, v in (("s", s), ("t", t)):
            if not (isinstance(v, (int, np.integer)) and 0 <= v < T1):
                raise ValueError(f"{name}: must be an integer step in [0, {T1 - 1}], got {v!r}")
        if "pair_cov" in self.__dict__:
            return self.pair_cov[s, t].copy()
        lo, hi = (s, t) if s <= t else (t, s)
        R = self.state_cov[lo] @ self.position_map.T
        for k in range(lo, hi):
            R = self.transition[k] @ R
        C = self.position_map @ R  # E[x_hi x_lo^T]
        return C.T if s <= t else C

    # --------------------------------------------------------------- sampling
    @cached_property
    def noise_factor(self) -> np.ndarray:
        """L_t with L_t L_t^T = Wbar_t, shape (T, N, r) (r: the largest rank)."""
        return psd_factor(self.noise_cov)

    @cached_property
    def initial_factor(self) -> np.ndarray:
        """L_0 with L_0 L_0^T = Sigma_0, shape (N, r0)."""
        return psd_factor(self.state_cov[0])

    def simulate(self, n: int, rng=None):
        """Simulate n trajectories of the chain, step by step.

        The one simulator of the package: :meth:`sample` and the Monte Carlo
        estimator use it. States are stored transposed, one column per
        trajectory, so that the small matrix products run over contiguous
        rows; the work arrays are allocated once and reused across steps.

        Parameters
        ----------
        n : int
            Number of trajectories.
        rng : None, int or numpy.random.Generator

        Yields
        ------
        t : int
            The step, 0..T.
        x : ndarray, shape (N, n)
            The augmented deviations xbar_t of the n trajectories (a reused
            buffer: copy what you keep).
        """
        _check_count(n)
        rng = np.random.default_rng(rng)
        N = self.state_cov.shape[1]
        L0, L = self.initial_factor, self.noise_factor
        x = np.zeros((N, n))
        xn = np.empty((N, n))
        tmp = np.empty((N, n))
        r = L.shape[2] if self.T else 0
        z = np.empty((r, n))
        if L0.shape[1]:
            np.matmul(L0, rng.standard_normal((L0.shape[1], n)), out=x)
        yield 0, x
        for t in range(self.T):
            np.matmul(self.transition[t], x, out=xn)
            if r:
                rng.standard_normal(out=z)
                np.matmul(L[t], z, out=tmp)
                xn += tmp
            x, xn = xn, x
            yield t + 1, x

    def sample(self, n: int, rng=None) -> np.ndarray:
        """Sample whole trajectories of positions (:meth:`simulate`).

        Parameters
        ----------
        n : int
            Number of trajectories.
        rng : None, int or numpy.random.Generator

        Returns
        -------
        positions : ndarray, shape (n, T+1, d)
        """
        _check_count(n)
        out = np.empty((n, self.steps, self.dim))
        for t, x in self.simulate(n, rng):
            out[:, t] = (self.position_map @ x).T
        out += self.mean
        return out
