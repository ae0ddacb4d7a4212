"""The continuous-time bounds by name, as the report computes them.

Upper bounds (a path touching an obstacle at some time in [0, T]):

* ``step_boole``, ``step_chain``: the registry's ``boole`` and
  ``hunter_chain`` on the step events S_t (:mod:`trajrisk.continuous.steps`;
  Brownian paths);
* ``rice``: P(E_0) + the expected number of entries through the facets
  (:mod:`trajrisk.continuous.rice`; smooth paths).

Lower bounds: any lower bound on a union of instants' events is one on the
continuous-time risk, since those instants are among the times; on the grid
of K points per step (:mod:`trajrisk.continuous.refine`, the bridge points are jointly Gaussian
with everything else) it is sharper than on the sampling instants alone:

* ``grid_frechet``, ``grid_dawson_sankoff``, ``grid_kuai_alajaji_takahara``:
  the registry's bounds on the refined grid (certified in 2D);
* ``step_frechet``: the largest P(S_t) (Brownian paths).
"""

from __future__ import annotations

import time

from .bounds import BOUNDS, is_certified, pairs_needed
from .continuous.refine import refined_distribution, require_intra_step
from .continuous.rice import rice_bound
from .continuous.steps import step_event_probabilities
from .events import DEFAULT_TOL, event_probabilities

__all__ = ["CONTINUOUS_BOUNDS", "GRID_POINTS", "continuous_bound_names", "continuous_bounds"]

#: Default K of the grid lower bounds. On the demo the best of them (Kuai-Alajaji-
#: Takahara on the grid) is 0.1738 at K = 2 and 0.1759 at K = 3 and 4, against a
#: continuous-time risk of 0.314; every continuous-time bound of the demo costs
#: 0.12 s at K = 2 and 0.25 s at K = 4 (benchmarks/bench_continuous.py).
GRID_POINTS = 2

#: name -> (kind, path it needs or None for any, the registry bound it evaluates)
CONTINUOUS_BOUNDS = {
    "step_boole": ("upper", "brownian", "boole"),
    "step_chain": ("upper", "brownian", "hunter_chain"),
    "rice": ("upper", "smooth", None),
    "step_frechet": ("lower", "brownian", "frechet"),
    "grid_frechet": ("lower", None, "frechet"),
    "grid_dawson_sankoff": ("lower", None, "dawson_sankoff"),
    "grid_kuai_alajaji_takahara": ("lower", None, "kuai_alajaji_takahara"),
}


def continuous_bound_names(distribution) -> list[str]:
    """The continuous-time bounds that apply to the distribution's intra-step path."""
    path = require_intra_step(distribution).law.path
    return [n for n, (_, p, _) in CONTINUOUS_BOUNDS.items() if p in (None, path)]


def continuous_bounds(distribution, environment, names=None, tol: float | None = None, points_per_step: int = GRID_POINTS,
                      step_method: str = "halfplane"):
    """Evaluate continuous-time bounds.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        With an intra-step law.
    environment : Environment
    names : iterable of str, optional
        Names from :data:`CONTINUOUS_BOUNDS` that apply (all of them by default).
    tol : float, optional
        Accuracy of the grid's event probabilities; screening of the step
        events (default: :data:`trajrisk.events.DEFAULT_TOL`).
    points_per_step : int
        K of the grid lower bounds.
    step_method : {'halfplane', 'hybrid', 'lattice'}
        How the step events are computed (:func:`trajrisk.continuous.step_event_probabilities`).

    Returns
    -------
    results : dict of str to (kind, value, seconds, certified)
        Each bound's seconds include the event probabilities it needs.
    events : EventProbabilities
        The step events S_t when computed, else the grid's events.
    """
    if tol is None:
        tol = DEFAULT_TOL
    available = continuous_bound_names(distribution)
    names = available if names is None else list(dict.fromkeys(names))
    for n in names:
        if n not in CONTINUOUS_BOUNDS:
            raise ValueError(f"bounds: unknown continuous-time bound {n!r} (expected some of {', '.join(available)})")
        if n not in available:
            raise ValueError(f"bounds: {n} does not apply to a {require_intra_step(distribution).law.path} path "
                             f"(expected some of {', '.join(available)})")
    cache: dict = {}

    def steps():
        if "steps" not in cache:
            t0 = time.perf_counter()
            cache["steps"] = (step_event_probabilities(distribution, environment, tol=tol, method=step_method), time.perf_counter() - t0)
        return cache["steps"]

    def grid(level):
        key = ("grid", level)
        if key not in cache:
            t0 = time.perf_counter()
            if "refined" not in cache:
                cache["refined"] = refined_distribution(distribution, points_per_step)
            ev = event_probabilities(cache["refined"], environment, pairs=level, tol=tol)
            cache[key] = (ev, time.perf_counter() - t0)
        return cache[key]

    results = {}
    events = None
    for n in names:
        kind, path, base = CONTINUOUS_BOUNDS[n]
        if n == "rice":
            t0 = time.perf_counter()
            value, _ = rice_bound(distribution, environment)
            results[n] = (kind, value, time.perf_counter() - t0, False)
            continue
        if n.startswith("step_"):
            ev, sec = steps()
            events = ev
        else:
            ev, sec = grid(pairs_needed([base]))
            events = events if events is not None else ev
        t0 = time.perf_counter()
        value = float(BOUNDS[base].func(ev))
        results[n] = (kind, value, sec + time.perf_counter() - t0, bool(is_certified(base, ev)))
    if events is None:
        events = grid("none")[0]
    return results, events
