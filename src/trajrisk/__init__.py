"""trajrisk: how likely is a planned trajectory to end in a collision, with bounds.

Upper and lower bounds on the end-to-end collision probability of a plan
executed by an LQG tracker under Gaussian noise (Patil and Tanaka, "Upper and
Lower Bounds for End-to-End Risks in Stochastic Robot Navigation").

    >>> import trajrisk
    >>> scenario = trajrisk.load_scenario("scenario.yaml")      # doctest: +SKIP
    >>> report = trajrisk.evaluate(scenario)                     # doctest: +SKIP
    >>> report.bounds["hunter"].value                            # doctest: +SKIP

Names are imported lazily so that ``import trajrisk`` stays fast and loads
neither matplotlib nor OMPL.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "load_scenario": "scenario",
    "parse_scenario": "scenario",
    "bundled_scenario": "scenario",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "evaluate": "report",
    "RiskReport": "report",
    "Plan": "plans",
    "LinearGaussianSystem": "systems",
    "ground_robot": "models",
    "ModelSpec": "models",
    "Execution": "closed_loop",
    "closed_loop_distribution": "closed_loop",
    "lqg_tracker": "lqg",
    "LQGTracker": "lqg",
    "TrajectoryDistribution": "distribution",
    "Polytope": "geometry",
    "Environment": "geometry",
    "event_probabilities": "events",
    "EventProbabilities": "events",
    "BOUNDS": "bounds",
    "compute_bounds": "bounds",
    "monte_carlo": "estimators",
}

__all__ = sorted(_EXPORTS) + ["__version__"]

# Not exported here: ``closed_loop``, which names both a submodule and its
# function (importing the submodule would shadow a lazy export); use
# ``from trajrisk.closed_loop import closed_loop`` (or closed_loop_distribution).


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'trajrisk' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
