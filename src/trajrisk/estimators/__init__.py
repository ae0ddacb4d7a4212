"""Stochastic estimators of the end-to-end collision probability P(union_t E_t).

Each estimator is registered in :data:`ESTIMATORS` under its name and called
as ``estimator(distribution, environment, samples, rng=None, progress=None,
events=None) -> Estimate`` (the :class:`Estimator` protocol); ``events``
carries the :class:`~trajrisk.events.EventProbabilities` already computed,
for estimators that use them.

* ``monte_carlo``: naive Monte Carlo of the closed loop (Wilson or
  Clopper-Pearson interval), :func:`monte_carlo`;
* ``continuous_monte_carlo``: the collision of the continuous path at any
  time (Brownian-bridge refinement inside each step, or a fine grid for
  smooth paths), :func:`continuous_monte_carlo`;
* ``importance_sampling``: the mixture importance sampler over the events of
  Owen, Maximov and Chertkov (2019, "ALOE") for rare collisions,
  :func:`importance_sampling`, which needs the per-obstacle masses.
"""

from __future__ import annotations

from typing import Callable, Protocol

from ..events import obstacle_masses
from .continuous import DepthTable, StepEventTable, continuous_monte_carlo, step_event_monte_carlo
from .estimate import Estimate, clopper_pearson_interval, wilson_interval
from .importance import importance_sampling
from .monte_carlo import monte_carlo

__all__ = [
    "Estimate",
    "Estimator",
    "ESTIMATORS",
    "register_estimator",
    "monte_carlo",
    "importance_sampling",
    "continuous_monte_carlo",
    "DepthTable",
    "step_event_monte_carlo",
    "StepEventTable",
    "wilson_interval",
    "clopper_pearson_interval",
]


class Estimator(Protocol):
    """What a registered estimator is called with."""

    def __call__(self, distribution, environment, samples: int, rng=None, progress=None, events=None) -> Estimate: ...


ESTIMATORS: dict[str, Estimator] = {}


def register_estimator(name: str, *, overwrite: bool = False) -> Callable[[Estimator], Estimator]:
    """Decorator registering an :class:`Estimator` as ``ESTIMATORS[name]``
    (refused if the name is taken, unless ``overwrite``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    if name in ESTIMATORS and not overwrite:
        raise ValueError(f"name: an estimator {name!r} is already registered (pass overwrite=True to replace it)")

    def deco(func: Estimator) -> Estimator:
        ESTIMATORS[name] = func
        return func

    return deco


@register_estimator("monte_carlo")
def _monte_carlo(distribution, environment, samples, rng=None, progress=None, events=None) -> Estimate:
    return monte_carlo(distribution, environment, samples=samples, rng=rng, progress=progress)


@register_estimator("importance_sampling")
def _importance_sampling(distribution, environment, samples, rng=None, progress=None, events=None) -> Estimate:
    if events is None or events.p_obstacle is None:
        p_obstacle, _ = obstacle_masses(distribution, environment)
    else:
        p_obstacle = events.p_obstacle
    return importance_sampling(distribution, environment, p_obstacle, samples=samples, rng=rng, progress=progress)


@register_estimator("continuous_monte_carlo")
def _continuous_monte_carlo(distribution, environment, samples, rng=None, progress=None, events=None) -> Estimate:
    return continuous_monte_carlo(distribution, environment, samples=samples, rng=rng, progress=progress).estimate()
