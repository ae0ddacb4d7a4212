"""Continuous-time risk: collision at any time in [0, T], not only at the sampling instants.

* :mod:`.refine`: the closed loop on K points per step (jointly Gaussian);
* :mod:`.bridge`: Brownian-bridge crossing probabilities and bounds for polygons;
* :mod:`.steps`: the step events S_t = {touch an obstacle during step t},
  whose union is the continuous-time collision, with P(S_t) and
  P(S_{t-1} and S_t), so that the registry's bounds apply to them
  (half-plane expectations, :mod:`.halfplane`; or :mod:`.lattice`);
* :mod:`.rice`: Rice's bound for smooth paths.

The continuous-time bounds by name are :mod:`trajrisk.continuous_bounds`;
the continuous-time Monte Carlo is :mod:`trajrisk.estimators.continuous`.
"""

from .refine import Refined, refine, refined_distribution, require_intra_step
from .rice import rice_bound
from .lattice import LatticeRule
from .steps import step_event_probabilities

__all__ = [
    "Refined",
    "refine",
    "refined_distribution",
    "require_intra_step",
    "step_event_probabilities",
    "LatticeRule",
    "rice_bound",
]
