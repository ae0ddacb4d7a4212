"""Pieces the experiments share: the paper's environment and bound evaluation."""

from __future__ import annotations

import numpy as np

from ..estimators import ESTIMATORS
from ..report import evaluate_distribution
from ..scenario import bundled_scenario

__all__ = ["paper_environment", "evaluate_rows", "PAPER_BOUNDS", "LABELS", "label", "PLANNER_TIME_LIMIT"]

# The eight bounds of the paper's Table I, in its order (upper, then lower).
PAPER_BOUNDS = ("boole", "kwerel", "kounias", "hunter", "hunter_chain", "bonferroni", "frechet", "dawson_sankoff")


# Display names, as in the paper's Table I.
LABELS = {
    "boole": "Boole",
    "kwerel": "Kwerel",
    "kounias": "Kounias",
    "hunter": "Hunter",
    "hunter_chain": "Hunter suboptimal (chain)",
    "bonferroni": "Bonferroni",
    "frechet": "Fr\u00e9chet",
    "dawson_sankoff": "Dawson",
    "de_caen": "de Caen",
    "kuai_alajaji_takahara": "Kuai-Alajaji-Takahara",
    "cherry": "Cherry tree (Bukszar-Prekopa)",
    "tree4": "Four-event tree (triples)",
    "window2": "Window U_2",
    "window_lower1": "Window lower L_1",
    "kat_entries": "Kuai-Alajaji-Takahara on the entries",
    "best_upper": "Best upper",
    "best_lower": "Best lower",
}


def label(name: str) -> str:
    """Display name of a bound."""
    return LABELS.get(name, name)


def paper_environment():
    """The demo scenario's environment and its start and goal (unit square,
    seven polygons, from (0.05, 0.05) to (0.95, 0.95))."""
    s = bundled_scenario("demo")
    return s.environment, s.plan.states[0].copy(), s.plan.states[-1].copy()


#: RRT*'s wall-time cap in the experiments [s]: far above what their iteration
#: budgets take even on a loaded machine (the planner's own default is 60 s),
#: so that the iteration count alone ends every planner run and a plan depends
#: on its seed only (parallel workers share the cores; a run cut by the cap
#: returns a different path).
PLANNER_TIME_LIMIT = 600.0

#: Below this risk (the smallest upper bound), Monte Carlo of the experiments'
#: sizes sees too few collisions: the reference is importance sampling.
RARE = 1e-2


def _estimate_row(e) -> dict:
    return {"value": float(e.value), "low": float(e.ci95[0]), "high": float(e.ci95[1]), "std_error": float(e.std_error),
            "seconds": float(e.seconds), "samples": int(e.samples)}


def evaluate_rows(distribution, environment, bounds=None, samples: int = 0, seed=None, tol: float = 1e-10,
                  rare_reference: bool = False) -> dict:
    """Every bound (value, kind, seconds) and Monte Carlo, as plain data.

    With ``rare_reference``, a plan whose smallest upper bound is below
    :data:`RARE` also gets an importance-sampling estimate of as many
    samples, and that is its ``reference`` (4000 Monte Carlo samples see
    about 8 collisions at a risk of 0.002: chance, not the risk).

    Returns
    -------
    dict
        ``{"bounds": {name: {"kind", "value", "seconds"}}, "monte_carlo":
        {"value", "low", "high", "std_error", "seconds", "samples"} or None,
        "importance_sampling": the same or None, "reference": the name of the
        estimate to compare the bounds with or None, "max_abs_error": float}``
    """
    rep = evaluate_distribution(distribution, environment, bounds=bounds, samples=samples, rng=seed, tol=tol)
    out = {
        "bounds": {b.name: {"kind": b.kind, "value": b.value, "seconds": b.seconds} for b in rep.bounds.values()},
        "monte_carlo": None,
        "importance_sampling": None,
        "reference": None,
        "max_abs_error": float(rep.events.max_abs_error),
    }
    if samples:
        out["monte_carlo"] = _estimate_row(rep.estimates["monte_carlo"])
        out["reference"] = "monte_carlo"
        upper = [b.value for b in rep.bounds.values() if b.kind == "upper"]
        if rare_reference and upper and min(upper) < RARE:
            est = ESTIMATORS["importance_sampling"](distribution, environment, samples, rng=np.random.default_rng(seed).spawn(1)[0],
                                                    events=rep.events)
            out["importance_sampling"] = _estimate_row(est)
            out["reference"] = "importance_sampling"
    return out


def as_list(x) -> list:
    return np.asarray(x).tolist()
