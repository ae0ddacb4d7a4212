"""The closed-loop augmented system of an LQG-tracked plan.

xbar_t = [x_t; xhat_{t|t-1}] evolves as xbar_{t+1} = Abar_t xbar_t + wbar_t,
wbar_t ~ N(0, Wbar_t) (paper, Sec. III.B, after Patil, van den Berg and
Alterovitz 2012), with

Abar_t = [[A + B F G C,     B F (I - G C)],
          [(A + B F) G C,   (A + B F)(I - G C)]],
wbar_t = [B F G v_t + w_t;  (A + B F) G v_t].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .distribution import TrajectoryDistribution
from .lqg import LQGTracker, lqg_tracker
from .models import ModelSpec
from .plans import Plan
from .systems import LinearGaussianSystem

__all__ = ["closed_loop", "closed_loop_distribution", "augmented_system", "Execution", "IntraStepLoop"]


@dataclass(frozen=True, eq=False)
class IntraStepLoop:
    """The closed loop between the instants: what a continuous-time analysis needs.

    During step t the control u_t = K_t xbar_t + J_t v_t is held and the
    state follows the model's intra-step law; at the end,
    xhat_{t+1|t} = Hx_t xbar_t + Hv_t v_t.

    Attributes
    ----------
    law : ZeroOrderHold
        The model's intra-step law (:mod:`trajrisk.intra_step`).
    K : ndarray, shape (T, m, 2n)
        [F G C, F (I - G C)].
    J : ndarray, shape (T, m, k)
        F G.
    V : ndarray, shape (T, k, k)
        Measurement noise covariances.
    Hx : ndarray, shape (T, n, 2n)
        [(A + B F) G C, (A + B F)(I - G C)], the lower rows of Abar_t.
    Hv : ndarray, shape (T, n, k)
        (A + B F) G.
    plan_states : ndarray, shape (T+1, n)
    """

    law: Any
    K: np.ndarray
    J: np.ndarray
    V: np.ndarray
    Hx: np.ndarray
    Hv: np.ndarray
    plan_states: np.ndarray


def augmented_system(system: LinearGaussianSystem, tracker: LQGTracker):
    """Abar_t and Wbar_t of the closed loop (paper, Sec. III.B).

    Returns
    -------
    Abar : ndarray, shape (T, 2n, 2n)
    Wbar : ndarray, shape (T, 2n, 2n)
        Wbar_t = J_w W_t J_w^T + J_v V_t J_v^T with J_w = [I; 0] and
        J_v = [B F G; (A + B F) G]; this equals the paper's block formula.
    """
    A, B, C, W, V = system.A, system.B, system.C, system.W, system.V
    F, G = tracker.F, tracker.G
    T, n, _ = A.shape
    if F.shape[0] != T or G.shape[0] != T:
        raise ValueError(f"tracker: gains cover {F.shape[0]} steps but the system has {T}")
    I = np.eye(n)
    BF = B @ F  # (T, n, n)
    ABF = A + BF
    GC = G @ C
    IGC = I - GC
    Abar = np.empty((T, 2 * n, 2 * n))
    Abar[:, :n, :n] = A + BF @ GC
    Abar[:, :n, n:] = BF @ IGC
    Abar[:, n:, :n] = ABF @ GC
    Abar[:, n:, n:] = ABF @ IGC
    Jv = np.concatenate([BF @ G, ABF @ G], axis=1)  # (T, 2n, k)
    Wbar = Jv @ V @ np.swapaxes(Jv, 1, 2)
    Wbar[:, :n, :n] += W
    Wbar = 0.5 * (Wbar + np.swapaxes(Wbar, 1, 2))
    return Abar, Wbar


def closed_loop(system: LinearGaussianSystem, tracker: LQGTracker, plan: Plan) -> TrajectoryDistribution:
    """The joint Gaussian distribution of the executed trajectory's positions.

    The augmented deviation starts at xbar_0 = 0 (the robot starts on the
    plan and xhat_{0|-1} = 0), so Sigma_0 = 0.

    Parameters
    ----------
    system : LinearGaussianSystem
        T steps, state dimension n, position map (d, n).
    tracker : LQGTracker
        Gains for the same T steps.
    plan : Plan
        States of shape (T+1, n); the mean positions are ``states @ position.T``.

    Returns
    -------
    TrajectoryDistribution
    """
    for name, obj, cls in (("system", system, LinearGaussianSystem), ("tracker", tracker, LQGTracker), ("plan", plan, Plan)):
        if not isinstance(obj, cls):
            raise ValueError(f"{name}: expected a {cls.__name__}, got {type(obj).__name__} (argument order: system, tracker, plan)")
    if plan.T != system.T:
        raise ValueError(f"plan: has {plan.T} steps but the system has {system.T}")
    if plan.states.shape[1] != system.n:
        raise ValueError(f"plan: states have {plan.states.shape[1]} coordinates but the system has n = {system.n}")
    Abar, Wbar = augmented_system(system, tracker)
    n = system.n
    position_map = np.concatenate([system.position, np.zeros_like(system.position)], axis=1)
    mean = plan.states @ system.position.T
    intra = None
    if system.intra_step is not None:
        F, G, C = tracker.F, tracker.G, system.C
        GC = G @ C
        ABF = system.A + system.B @ F
        intra = IntraStepLoop(
            law=system.intra_step,
            K=np.concatenate([F @ GC, F @ (np.eye(n) - GC)], axis=2),
            J=F @ G,
            V=np.asarray(system.V),
            Hx=Abar[:, n:, :],
            Hv=ABF @ G,
            plan_states=np.asarray(plan.states),
        )
    return TrajectoryDistribution.from_chain(mean, Abar, Wbar, position_map, np.zeros((2 * n, 2 * n)), intra_step=intra)


def closed_loop_distribution(system: LinearGaussianSystem, plan: Plan, Q=1.0, R=1.0) -> TrajectoryDistribution:
    """The executed trajectory's distribution under the LQG tracker of ``system``.

    The chain system -> tracker -> closed loop in one call:
    ``closed_loop(system, lqg_tracker(system, Q, R), plan)``.

    Parameters
    ----------
    system : LinearGaussianSystem
        T steps (e.g. ``trajrisk.models.ground_robot(plan)``).
    plan : Plan
        T steps.
    Q, R : float or ndarray
        LQG weights (:func:`trajrisk.lqg.lqg_tracker`).

    Returns
    -------
    TrajectoryDistribution
    """
    return closed_loop(system, lqg_tracker(system, Q=Q, R=R), plan)


@dataclass(frozen=True, eq=False)
class Execution:
    """How a plan is executed: the robot's model and the LQG tracker's weights.

    Everything of a scenario but the environment and the plan, so that a
    planner or an experiment can evaluate any plan under the same settings
    as a scenario file.

    Attributes
    ----------
    model : ModelSpec
        The robot model and its noise parameters.
    Q, R : float or ndarray
        LQG weights on the state and the control (a scalar is that multiple of I).
    """

    model: ModelSpec = field(default_factory=ModelSpec)
    Q: Any = 1.0
    R: Any = 1.0

    def system(self, plan: Plan) -> LinearGaussianSystem:
        """The model's system along ``plan``."""
        return self.model.system(plan)

    def distribution(self, plan: Plan) -> TrajectoryDistribution:
        """The closed-loop distribution of ``plan`` under this execution."""
        return closed_loop_distribution(self.system(plan), plan, self.Q, self.R)
