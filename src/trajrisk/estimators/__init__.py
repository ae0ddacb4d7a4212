"""Stochastic estimators of the end-to-end collision probability P(union_t E_t).

:func:`monte_carlo` is naive Monte Carlo (Wilson or Clopper-Pearson
interval); :func:`importance_sampling` is the mixture importance sampler over
the events of Owen, Maximov and Chertkov (2019, "ALOE") for rare events. Both
return an :class:`Estimate`.
"""

from trajrisk.estimators.importance import importance_sampling
from trajrisk.estimators.monte_carlo import Estimate, clopper_pearson_interval, monte_carlo, wilson_interval

__all__ = ["Estimate", "monte_carlo", "importance_sampling", "wilson_interval", "clopper_pearson_interval"]
