"""Planned trajectories: states x_t^plan (t = 0..T) and controls u_t^plan (t = 0..T-1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_array

__all__ = ["Plan"]


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned trajectory (paper, Sec. I.B).

    Attributes
    ----------
    states : ndarray, shape (T+1, n)
        Planned states x_0^plan .. x_T^plan.
    controls : ndarray, shape (T, m)
        Planned controls u_0^plan .. u_{T-1}^plan. They do not enter the
        deviation dynamics (the tracker acts on deviations) and are kept for
        reference and for writing scenario files.
    """

    states: np.ndarray
    controls: np.ndarray

    def __post_init__(self):
        states = as_array(self.states, "plan.states", ndim=2)
        if states.shape[0] < 2:
            raise ValueError(f"plan.states: a plan needs at least two states (T >= 1), got {states.shape[0]}")
        controls = as_array(self.controls, "plan.controls", ndim=2)
        if controls.shape[0] != states.shape[0] - 1:
            raise ValueError(
                f"plan.controls: expected {states.shape[0] - 1} controls (one per step), got {controls.shape[0]}"
            )
        states.flags.writeable = False
        controls.flags.writeable = False
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "controls", controls)

    @property
    def T(self) -> int:
        """Number of steps T (there are T+1 states)."""
        return self.states.shape[0] - 1

    @property
    def steps(self) -> int:
        """Number of states T+1."""
        return self.states.shape[0]

    @classmethod
    def from_states(cls, states) -> "Plan":
        """A single-integrator plan x_{t+1} = x_t + u_t: controls are the differences."""
        s = as_array(states, "plan.states", ndim=2)
        if s.shape[0] < 2:
            raise ValueError(f"plan.states: a plan needs at least two states (T >= 1), got {s.shape[0]}")
        return cls(states=s, controls=np.diff(s, axis=0))

    @classmethod
    def from_waypoints(cls, points, step: float | None = None, steps: int | None = None) -> "Plan":
        """Resample a polyline into steps of equal arc length.

        Parameters
        ----------
        points : array_like, shape (k, d)
            Waypoints of the polyline, k >= 2.
        step : float, optional
            Largest step length: the polyline is cut into ``ceil(length / step)``
            steps of equal arc length.
        steps : int, optional
            Number of steps T instead of ``step``.

        Returns
        -------
        Plan
            States of shape (T+1, d) on the polyline (the first and last
            waypoints included), controls their differences (single integrator,
            as in the paper's ground robot).
        """
        pts = as_array(points, "waypoints", ndim=2)
        if pts.shape[0] < 2:
            raise ValueError(f"waypoints: need at least two points, got {pts.shape[0]}")
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 0])
        pts, seg = pts[keep], seg[seg > 0]
        length = float(seg.sum())
        if length == 0:
            raise ValueError("waypoints: all points coincide (the path has zero length)")
        if (step is None) == (steps is None):
            raise ValueError("give exactly one of step or steps")
        if step is not None:
            try:
                step = float(step)
            except (TypeError, ValueError):
                raise ValueError(f"step: must be a positive number, got {step!r}") from None
            if not np.isfinite(step) or step <= 0:
                raise ValueError(f"step: must be a positive number, got {step}")
            if step > length * (1 + 1e-12):
                raise ValueError(f"step: {step:g} is larger than the path length {length:g}")
            T = max(1, int(np.ceil(length / step - 1e-9)))
        else:
            if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
                raise ValueError(f"steps: must be a positive integer, got {steps!r}")
            T = int(steps)
        s_knots = np.concatenate([[0.0], np.cumsum(seg)])
        s = np.linspace(0.0, length, T + 1)
        states = np.stack([np.interp(s, s_knots, pts[:, i]) for i in range(pts.shape[1])], axis=1)
        states[0], states[-1] = pts[0], pts[-1]
        return cls.from_states(states)
