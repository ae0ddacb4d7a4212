"""Event probabilities p_t and p_st of collision at each step and each pair of steps.

E_t = {position at step t lies in some obstacle}; p_t = P(E_t) and
p_st = P(E_s and E_t) (paper, Sec. III.C and Appendix). Obstacles are
disjoint, so both are sums over obstacles (pairs of obstacles) of exact
Gaussian masses from :mod:`trajrisk.gaussian`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["EventProbabilities", "event_probabilities", "Pairs"]

Pairs = Literal["none", "consecutive", "all"]


@dataclass(frozen=True, eq=False)
class EventProbabilities:
    """Collision probabilities per step and per pair of steps, with error bounds.

    Every value comes with a bound on its absolute error: the true value lies
    in ``[value - err, value + err]`` (and in [0, 1]). Pairs skipped by
    screening have value 0 and carry their screening upper bound as error.

    Attributes
    ----------
    p : ndarray, shape (T+1,)
        p_t = P(E_t).
    p_err : ndarray, shape (T+1,)
        Absolute error bound of each p_t.
    p_consecutive : ndarray, shape (T,)
        p_{t, t+1} = P(E_t and E_{t+1}); always computed unless ``pairs='none'``
        (then NaN).
    p_consecutive_err : ndarray, shape (T,)
    p_pair : ndarray, shape (T+1, T+1) or None
        All p_st, symmetric, with p on the diagonal; None unless ``pairs='all'``.
    p_pair_err : ndarray, shape (T+1, T+1) or None
        Error bounds of ``p_pair`` (p_err on the diagonal).
    seconds : float
        Wall time spent computing these values.
    """

    p: np.ndarray
    p_err: np.ndarray
    p_consecutive: np.ndarray
    p_consecutive_err: np.ndarray
    p_pair: np.ndarray | None = None
    p_pair_err: np.ndarray | None = None
    seconds: float = 0.0

    @property
    def steps(self) -> int:
        """Number of events T + 1."""
        return self.p.shape[0]

    @property
    def pairs(self) -> Pairs:
        """Which pairs are available: 'all', 'consecutive' or 'none'."""
        if self.p_pair is not None:
            return "all"
        if self.p_consecutive.size and np.all(np.isfinite(self.p_consecutive)):
            return "consecutive"
        return "consecutive" if self.p.shape[0] == 1 else "none"

    @property
    def max_abs_error(self) -> float:
        """Largest error bound over all values held."""
        errs = [self.p_err.max(initial=0.0)]
        if self.p_consecutive_err.size and np.all(np.isfinite(self.p_consecutive_err)):
            errs.append(self.p_consecutive_err.max())
        if self.p_pair_err is not None:
            errs.append(self.p_pair_err.max(initial=0.0))
        return float(max(errs))
