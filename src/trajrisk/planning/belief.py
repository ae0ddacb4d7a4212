"""Closed-loop beliefs along a path, step by step, and the chain bound they add up to.

The planner cannot run the LQG tracker of :func:`trajrisk.lqg.lqg_tracker`
while it searches: its LQR gains come from a backward Riccati recursion over
the whole plan, which does not exist yet. The search uses a *causal* loop
(:class:`CausalLoop`) instead:

* the Kalman filter of :func:`trajrisk.lqg.kalman_gains`, unchanged: it runs
  forward from P_{0|-1} = 0 and needs only the steps already taken, so its
  gains are those of the final plan, step for step;
* the stationary LQR gain F = lim F_t of the same cost (the fixed point of
  the recursion of :func:`trajrisk.lqg.lqr_gains` with time-invariant A, B,
  Q, R), in place of the finite-horizon gain F_t. The two differ only in the
  last steps before the goal (for the ground robot with Q = R = 1:
  F_{T-1} = -0.5, F_{T-2} = -0.6, F_{T-3} = -0.615, against F = -0.618; below
  1e-12 from 15 steps before the end). :func:`extend` can also run the
  finite-horizon gains when the horizon of a whole path is known
  (``horizon=``), which is then the loop of ``evaluate`` exactly.

A belief is the covariance Sigma_t of the augmented deviation [x_t;
xhat_{t|t-1}] (paper, Sec. III.B) and the filter's P_{t|t-1}; one step of
the loop maps it by Sigma_{t+1} = Abar_t Sigma_t Abar_t^T + Wbar_t (the
matrices of :func:`trajrisk.closed_loop.augmented_system`), and the filter's
Riccati step.

The chain bound (Hunter's bound on the chain of consecutive steps, the
``hunter_chain`` of :mod:`trajrisk.bounds`) is a sum over steps,
U = sum_t p_t - sum_t p_{t-1,t}, so a path's bound is the sum of its edges'
increments: each new step t adds p_t and subtracts p_{t-1,t}. Both come from
the kernels of ``evaluate`` (:func:`trajrisk.gaussian.polygon_mass`,
:func:`trajrisk.gaussian.polygon_pair_mass`), at the safe ends of their
error intervals (:mod:`trajrisk.bounds.safe`): p_t + err added, max(0,
p_{t-1,t} - err) subtracted. Masses that cannot matter are not computed but
bounded, which keeps the sum an upper bound:

* p_{t,l} <= Phi(-D / sigma_max), D the Euclidean distance from x_t^plan to
  obstacle l and sigma_max^2 the largest eigenvalue of X_t (the half-plane
  through the nearest point contains the obstacle); below ``floor`` this bound
  is added instead of the mass;
* a pair term is subtracted only where both masses were computed and both
  exceed ``pair_floor``; leaving a term out can only raise the bound.

Boole's bound is the same sum without the pair terms (``pairs=False``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from ..closed_loop import Execution
from ..gaussian import polygon_mass, polygon_pair_mass
from ..geometry import Environment
from ..lqg import lqr_gains
from ..plans import Plan
from .._validate import per_step

__all__ = ["CausalLoop", "causal_loop", "Obstacles", "StepMasses", "Extension", "initial_masses", "extend"]

_HORIZON = 400  # backward Riccati steps for the stationary gain
_CONVERGED = 1e-14  # relative change at which a finite-horizon gain equals the stationary one


@dataclass(frozen=True, eq=False)
class CausalLoop:
    """The controller of the search: stationary LQR gain, forward Kalman filter.

    Attributes
    ----------
    execution : Execution
        The model, its noise and the LQG weights.
    A, B, C : ndarray, shape (n, n), (n, m), (k, n)
        The model's time-invariant matrices.
    position : ndarray, shape (d, n)
    F : ndarray, shape (m, n)
        The stationary LQR gain, u_t = F xhat_{t|t}.
    F_to_go : ndarray, shape (K, m, n)
        The finite-horizon gains of ``evaluate`` with 1, 2, ..., K steps to go;
        with K or more steps to go the gain is ``F`` (relative difference
        below 1e-14).
    """

    execution: Execution
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    position: np.ndarray
    F: np.ndarray
    F_to_go: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def step_noise(self, x0: np.ndarray, x1: np.ndarray):
        """W_t and V_t of the steps x0[i] -> x1[i] (each (N, d)), from the model.

        The model is evaluated on the plan x0[0], x1[0], x0[1], x1[1], ... and
        every other step kept: valid for models whose step-t matrices depend
        only on the states at t and t + 1 (the ground robot: W_t =
        |x_{t+1}^plan - x_t^plan| Z).

        Returns
        -------
        W : ndarray, shape (N, n, n)
        V : ndarray, shape (N, k, k)
        """
        N = len(x0)
        states = np.empty((2 * N, x0.shape[1]))
        states[0::2] = x0
        states[1::2] = x1
        sys = self.execution.system(Plan.from_states(states))
        return np.asarray(sys.W[0::2]), np.asarray(sys.V[0::2])

    def gains(self, to_go: np.ndarray) -> np.ndarray:
        """The LQR gain with ``to_go`` steps left (>= 1), shape (N, m, n)."""
        K = len(self.F_to_go)
        return self.F_to_go[np.minimum(np.asarray(to_go), K) - 1]


def causal_loop(execution: Execution | None = None, dim: int = 2) -> CausalLoop:
    """The causal controller of an execution whose state is the position.

    Parameters
    ----------
    execution : Execution, optional
        The paper's ground robot with the scenario defaults if None. Its
        model's A, B and C must not change from step to step, and Q and R
        must be a scalar or one matrix.
    dim : int
        Workspace dimension d.

    Returns
    -------
    CausalLoop
    """
    execution = Execution() if execution is None else execution
    mtype = execution.model.type
    if mtype.state_dim is None or mtype.state_dim(dim) != dim:
        raise ValueError(f"execution: planning needs a model whose state is the position, not {execution.model.kind!r}")
    for name in ("Q", "R"):
        if np.ndim(getattr(execution, name)) > 2:
            raise ValueError(f"execution.{name}: the planner needs one weight for every step (a scalar or a matrix)")
    ref = Plan.from_states(np.outer(np.arange(4) * 0.01, np.ones(dim)))
    sys = execution.system(ref)
    for name in ("A", "B", "C"):
        M = getattr(sys, name)
        if not np.all(M == M[0]):
            raise ValueError(f"execution: the model's {name} changes along the plan; the planner needs it time-invariant")
    A, B, C = (np.array(getattr(sys, k)[0], dtype=float) for k in ("A", "B", "C"))
    n, m = B.shape
    T = _HORIZON
    Qa = per_step(execution.Q, "Q", T, (n, n))
    Ra = per_step(execution.R, "R", T, (m, m))
    F, _ = lqr_gains(np.broadcast_to(A, (T, n, n)), np.broadcast_to(B, (T, n, m)), Qa, Ra)
    Finf = F[0]
    scale = max(float(np.abs(Finf).max()), 1e-300)
    if np.abs(F[0] - F[1]).max() > 1e-10 * scale:
        raise ValueError("execution: the LQR gain does not converge (the planner needs a stabilizable (A, B))")
    diff = np.abs(F - Finf).max(axis=(1, 2)) / scale  # by t; steps to go = T - t
    unsettled = np.flatnonzero(diff > _CONVERGED)
    K = int(T - unsettled.min()) + 1 if unsettled.size else 1
    F_to_go = np.concatenate([F[T - K + 1 :][::-1], Finf[None]])  # [k-1] = gain with k steps to go
    return CausalLoop(execution, A, B, C, np.array(sys.position, dtype=float), Finf, F_to_go)


@dataclass(frozen=True, eq=False)
class Obstacles:
    """The obstacles as padded counter-clockwise vertices, for the kernels.

    Attributes
    ----------
    vertices : ndarray, shape (L, V, 2)
        Padded by repeating the last vertex (the kernels' convention).
    """

    vertices: np.ndarray

    @classmethod
    def of(cls, environment: Environment) -> "Obstacles":
        obs = environment.obstacles
        if environment.dim != 2:
            raise ValueError(f"environment: planning is 2D only, got dimension {environment.dim}")
        V = max((len(o.vertices) for o in obs), default=3)
        out = np.empty((len(obs), V, 2))
        for i, o in enumerate(obs):
            k = len(o.vertices)
            out[i, :k] = o.vertices
            out[i, k:] = o.vertices[-1]
        return cls(out)

    @property
    def L(self) -> int:
        return len(self.vertices)


@dataclass(frozen=True, eq=False)
class StepMasses:
    """The per-obstacle masses of one step per item (where a path ends).

    Attributes
    ----------
    p, err : ndarray, shape (N, L)
        Kernel values and error bounds; NaN where the mass was only bounded.
    hi : ndarray, shape (N, L)
        The upper end added to the bound: min(1, p + err), or the screening bound.
    """

    p: np.ndarray
    err: np.ndarray
    hi: np.ndarray

    def take(self, idx) -> "StepMasses":
        return StepMasses(self.p[idx], self.err[idx], self.hi[idx])


@dataclass(frozen=True, eq=False)
class Extension:
    """What a batch of paths gains over its new steps.

    Attributes
    ----------
    s1 : ndarray, shape (N,)
        Sum over the new steps of the upper ends of p_t.
    s2 : ndarray, shape (N,)
        Sum over the new consecutive pairs (the first with the step extended
        from) of the lower ends of p_{t-1,t}.
    sigma : ndarray, shape (N, 2n, 2n)
        Sigma at the last step.
    prior : ndarray, shape (N, n, n)
        P_{t|t-1} at the last step.
    masses : StepMasses
        At the last step.
    step_risk : ndarray, shape (N, kmax)
        Per new step, its upper end of p_t minus its pair's lower end (0 beyond
        the item's steps); sums to s1 - s2.
    kernel_masses, kernel_pairs : int
        How many (step, obstacle) masses and pair masses were integrated.
    pruned : ndarray of bool, shape (N,)
        Paths whose increment provably exceeds the ``threshold`` of :func:`extend`.
    history : tuple or None
        With ``record``: (sigma (N, kmax + 1, 2n, 2n), prior (N, kmax + 1, n, n),
        masses (StepMasses of (N, kmax + 1, L) arrays)), index 0 the step
        extended from; entries beyond an item's steps repeat its last one.
    """

    s1: np.ndarray
    s2: np.ndarray
    sigma: np.ndarray
    prior: np.ndarray
    masses: StepMasses
    step_risk: np.ndarray
    kernel_masses: int
    kernel_pairs: int
    pruned: np.ndarray
    history: tuple | None = None


def _lam_max2(X: np.ndarray) -> np.ndarray:
    a, b, c = X[:, 0, 0], X[:, 0, 1], X[:, 1, 1]
    return 0.5 * (a + c) + np.sqrt(np.maximum(0.25 * (a - c) ** 2 + b * b, 0.0))


def _masses(obstacles: Obstacles, mean, cov, dist, floor):
    """Per-obstacle masses of M steps: (p, err, hi), each (M, L), and the kernel count."""
    M, L = len(mean), obstacles.L
    p = np.full((M, L), np.nan)
    err = np.full((M, L), np.nan)
    if L == 0 or M == 0:
        return p, err, np.zeros((M, L)), 0
    sig = np.sqrt(np.maximum(_lam_max2(cov), 0.0))
    d = np.maximum(np.asarray(dist) * (1 - 1e-12) - 1e-15, 0.0)  # rounding of the distances
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sig[:, None] > 0, d / sig[:, None], np.where(d > 0, np.inf, 0.0))
    ub = np.where(d > 0, ndtr(-z), 1.0)
    need = ub > floor
    i, l = np.nonzero(need)
    if i.size:
        v, e = polygon_mass(mean[i], cov[i], obstacles.vertices[l])
        p[i, l] = v
        err[i, l] = e
    hi = np.where(need, np.minimum(1.0, np.nan_to_num(p, nan=0.0) + np.nan_to_num(err, nan=0.0)), ub)
    return p, err, hi, int(i.size)


def initial_masses(obstacles: Obstacles, mean: np.ndarray, cov: np.ndarray) -> StepMasses:
    """The masses of a first step, every one integrated (shape (N, L) each).

    Parameters
    ----------
    mean : ndarray, shape (N, 2)
    cov : ndarray, shape (N, 2, 2)
        Often zero (the robot starts on the plan: p_0 is the indicator).
    """
    p, err, hi, _ = _masses(obstacles, mean, cov, np.zeros((len(mean), obstacles.L)), -1.0)
    return StepMasses(p, err, hi)


def extend(
    loop: CausalLoop,
    obstacles: Obstacles,
    sigma: np.ndarray,
    prior: np.ndarray,
    masses: StepMasses,
    states: np.ndarray,
    counts: np.ndarray,
    distance: np.ndarray,
    *,
    horizon: np.ndarray | None = None,
    offset: np.ndarray | None = None,
    pairs: bool = True,
    floor: float = 1e-13,
    pair_floor: float = 1e-12,
    tol: float = 1e-10,
    threshold: np.ndarray | None = None,
    record: bool = False,
) -> Extension:
    """Run the closed loop over new steps of N paths and add up their chain bound.

    Parameters
    ----------
    loop : CausalLoop
    obstacles : Obstacles
    sigma : ndarray, shape (N, 2n, 2n)
        Sigma at the step each path is extended from.
    prior : ndarray, shape (N, n, n)
        P_{t|t-1} at that step.
    masses : StepMasses
        The per-obstacle masses at that step.
    states : ndarray, shape (N, kmax + 1, d)
        Planned positions: ``states[i, 0]`` the step extended from, then the
        new steps ``states[i, 1 : counts[i] + 1]`` (padding beyond).
    counts : ndarray of int, shape (N,)
        New steps of each path, >= 1.
    distance : ndarray, shape (N, L) or (N, kmax, L)
        Lower bounds of the Euclidean distance from each new step (or from
        all of a path's new steps) to each obstacle, for the screening.
    horizon, offset : ndarray of int, shape (N,), optional
        The total step count T of each path and the index of its step
        ``states[i, 0]``: then the finite-horizon LQR gains of ``evaluate``
        are used (``loop.F_to_go``), else the stationary gain.
    pairs : bool
        Subtract the pair terms (chain bound); False gives Boole's sum.
    floor : float
        Masses whose screening bound is at most this are bounded, not integrated.
    pair_floor : float
        Pair terms are subtracted only where both masses exceed this.
    tol : float
        Requested absolute error of each pair mass.
    threshold : ndarray, shape (N,), optional
        Paths whose increment is provably above their threshold (from the
        masses alone: each step adds at least max(0, hi_t - hi_{t-1}), since
        p_{t-1,t} <= min(p_{t-1}, p_t)) are not given their pair terms, and
        are flagged in ``Extension.pruned`` (their s1 - s2 is then Boole's).
    record : bool
        Also return the belief and the masses at every new step
        (``Extension.history``).

    Returns
    -------
    Extension
    """
    counts = np.asarray(counts, dtype=np.intp)
    N = len(counts)
    kmax = int(counts.max(initial=0))
    n = loop.n
    d = loop.position.shape[0]
    L = obstacles.L
    order = np.argsort(-counts, kind="stable")
    inv = np.empty(N, dtype=np.intp)
    inv[order] = np.arange(N)
    cnt = counts[order]
    S = np.array(sigma[order], dtype=float)
    P = np.array(prior[order], dtype=float)
    st = states[order]
    active = np.searchsorted(-cnt, -np.arange(1, kmax + 1), side="right")  # items with >= j steps
    A, B, C, Pm = loop.A, loop.B, loop.C, loop.position
    I = np.eye(n)
    # the noise of every new step in one model call
    jj = [np.arange(active[j - 1]) for j in range(1, kmax + 1)]
    x0 = np.concatenate([st[a, j - 1] for j, a in zip(range(1, kmax + 1), jj)]) if kmax else np.zeros((0, d))
    x1 = np.concatenate([st[a, j] for j, a in zip(range(1, kmax + 1), jj)]) if kmax else np.zeros((0, d))
    W_all, V_all = loop.step_noise(x0, x1) if kmax else (None, None)
    starts = np.concatenate([[0], np.cumsum(active)])
    if horizon is not None:
        to_go0 = (np.asarray(horizon) - np.asarray(offset))[order]
    X_steps, cross_steps = [], []
    X_prev0 = Pm @ S[:, :n, :n] @ Pm.T
    if record:
        S_hist = np.repeat(S[:, None], kmax + 1, axis=1)
        P_hist = np.repeat(P[:, None], kmax + 1, axis=1)
    for j in range(1, kmax + 1):
        a = active[j - 1]
        W = W_all[starts[j - 1] : starts[j]]
        V = V_all[starts[j - 1] : starts[j]]
        Sa, Pa = S[:a], P[:a]
        if horizon is None:
            F = loop.F
        else:
            F = loop.gains(to_go0[:a] - (j - 1))
        PCt = Pa @ C.T
        Sm = C @ PCt + V
        try:
            G = np.swapaxes(np.linalg.solve(Sm, np.swapaxes(PCt, 1, 2)), 1, 2)
        except np.linalg.LinAlgError:
            G = PCt @ np.linalg.pinv(Sm, hermitian=True)
        BF = B @ F
        ABF = A + BF
        GC = G @ C
        IGC = I - GC
        Ab = np.empty((a, 2 * n, 2 * n))
        Ab[:, :n, :n] = A + BF @ GC
        Ab[:, :n, n:] = BF @ IGC
        Ab[:, n:, :n] = ABF @ GC
        Ab[:, n:, n:] = ABF @ IGC
        Jv = np.concatenate([BF @ G, ABF @ G], axis=1)
        Wb = Jv @ V @ np.swapaxes(Jv, 1, 2)
        Wb[:, :n, :n] += W
        SAt = Sa @ np.swapaxes(Ab, 1, 2)
        cross_steps.append(Pm @ SAt[:, :n, :n] @ Pm.T)
        Sn = Ab @ SAt + Wb
        S[:a] = 0.5 * (Sn + np.swapaxes(Sn, 1, 2))
        Pp = IGC @ Pa @ np.swapaxes(IGC, 1, 2) + G @ V @ np.swapaxes(G, 1, 2)
        Pn = A @ (0.5 * (Pp + np.swapaxes(Pp, 1, 2))) @ A.T + W
        P[:a] = 0.5 * (Pn + np.swapaxes(Pn, 1, 2))
        X = Pm @ S[:a, :n, :n] @ Pm.T
        X_steps.append(0.5 * (X + np.swapaxes(X, 1, 2)))
        if record:
            S_hist[:a, j:] = S[:a, None]
            P_hist[:a, j:] = P[:a, None]
    # the masses of every new step at once
    item = np.concatenate(jj) if kmax else np.zeros(0, dtype=np.intp)
    jstep = np.concatenate([np.full(len(a), j) for j, a in zip(range(1, kmax + 1), jj)]) if kmax else np.zeros(0, dtype=np.intp)
    mean = st[item, jstep]
    X = np.concatenate(X_steps) if kmax else np.zeros((0, d, d))
    dist = np.asarray(distance, dtype=float)[order]
    dist = dist[item] if dist.ndim == 2 else dist[item, jstep - 1]
    p, err, hi, n_mass = _masses(obstacles, mean, X, dist, floor)
    step_risk = np.zeros((N, kmax))
    np.add.at(step_risk, (item, jstep - 1), hi.sum(axis=1))
    s1 = step_risk.sum(axis=1)
    s2 = np.zeros(N)
    n_pair = 0
    pruned = np.zeros(N, dtype=bool)
    if pairs and L and len(item):
        # the previous step of each new step: the path's start step, or the new step before it
        # (rows run over j, then over the active items 0..active[j-1]-1: row of (i, j) = starts[j-1] + i)
        prev_row = np.where(jstep > 1, starts[np.maximum(jstep - 2, 0)] + item, -1)
        m0 = masses.take(order)
        first = prev_row < 0
        pp = np.where(first[:, None], m0.p[item], p[np.maximum(prev_row, 0)])
        pe = np.where(first[:, None], m0.err[item], err[np.maximum(prev_row, 0)])
        ph = np.where(first[:, None], m0.hi[item], hi[np.maximum(prev_row, 0)])
        prev_mean = st[item, jstep - 1]
        prev_X = np.where(first[:, None, None], X_prev0[item], X[np.maximum(prev_row, 0)])
        cross = np.concatenate(cross_steps)
        ok = (np.isfinite(pp)[:, :, None] & np.isfinite(p)[:, None, :]
              & (np.minimum(ph[:, :, None], hi[:, None, :]) > pair_floor))
        if threshold is not None:
            # a lower bound of each step's increment without any pair mass
            hi_t, hi_prev = hi.sum(axis=1), ph.sum(axis=1)
            lb_step = np.where(ok.any(axis=(1, 2)), np.maximum(hi_t - np.minimum(hi_prev, hi_t), 0.0), hi_t)
            lb = np.zeros(N)
            np.add.at(lb, item, lb_step)
            pruned = lb > np.asarray(threshold, dtype=float)[order]
            ok &= ~pruned[item][:, None, None]
        r, l, m = np.nonzero(ok)
        if r.size:
            v, e = polygon_pair_mass(prev_mean[r], prev_X[r], obstacles.vertices[l], mean[r], X[r],
                                     obstacles.vertices[m], cross[r], tol=tol,
                                     marginals=(pp[r, l], pe[r, l], p[r, m], err[r, m]))
            low = np.maximum(v - e, 0.0)
            pair_lo = np.zeros(len(item))
            np.add.at(pair_lo, r, low)
            np.add.at(step_risk, (item, jstep - 1), -pair_lo)
            s2 = np.zeros(N)
            np.add.at(s2, item, pair_lo)
            n_pair = int(r.size)
    # the last step of each item
    last_row = starts[np.maximum(cnt - 1, 0)] + np.arange(N)
    masses_out = StepMasses(p[last_row], err[last_row], hi[last_row]) if kmax else masses.take(order)
    step_risk = np.maximum(step_risk, 0.0)
    history = None
    if record:
        m0 = masses.take(order)
        hist = []
        for arr, first in ((p, m0.p), (err, m0.err), (hi, m0.hi)):
            h = np.repeat(first[:, None], kmax + 1, axis=1)
            for j in range(1, kmax + 1):
                a = active[j - 1]
                h[:a, j:] = arr[starts[j - 1] : starts[j]][:, None]
            hist.append(h[inv])
        history = (S_hist[inv], P_hist[inv], StepMasses(*hist))
    return Extension(
        s1=s1[inv],
        s2=s2[inv],
        sigma=S[inv],
        prior=P[inv],
        masses=masses_out.take(inv),
        step_risk=step_risk[inv],
        kernel_masses=n_mass,
        kernel_pairs=n_pair,
        pruned=pruned[inv],
        history=history,
    )
