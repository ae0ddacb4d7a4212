"""The risk report of a scenario: every bound, the estimates, and their timings.

``evaluate(scenario)`` runs the pipeline distribution -> event probabilities
-> bounds (-> estimators) and returns a :class:`RiskReport`, whose
``to_dict()`` is the JSON object of ``trajrisk evaluate --json``
(``docs/design.md``, "Contracts").
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from .bounds import BOUNDS, default_bounds, is_certified, pairs_needed
from .distribution import TrajectoryDistribution
from .estimators import ESTIMATORS, Estimate
from .events import EventProbabilities, event_probabilities
from .geometry import Environment
from .triples import triple_probabilities, unique_triples

__all__ = ["BoundResult", "RiskReport", "evaluate", "evaluate_distribution"]


@dataclass(frozen=True)
class BoundResult:
    """One bound's value and what it costs alone.

    Attributes
    ----------
    name : str
    kind : {'upper', 'lower'}
    value : float
    seconds : float
        Wall time of this bound alone from the distribution: the event
        probabilities it needs plus the bound itself (as in the paper's Table I).
    certified : bool
        Whether the value is proven valid: every error bound of the inputs it
        reads is proven, none an a-posteriori estimate.
    """

    name: str
    kind: str
    value: float
    seconds: float
    certified: bool = True


@dataclass(frozen=True, eq=False)
class RiskReport:
    """Bounds and estimates of the end-to-end collision probability.

    Attributes
    ----------
    steps : int
        Number of positions T+1.
    seconds : float
        Wall time of everything but the estimates.
    events : EventProbabilities
        The most complete event probabilities computed.
    bounds : dict of str to BoundResult
    estimates : dict of str to Estimate
    warnings : tuple of str
        What the user should know about the numbers (one line each): a
        bound whose numerical error exceeds a tenth of its value, a
        tolerance raised to what double precision can deliver.
    time : {'discrete', 'continuous'}
        Collision at the sampling instants (events E_t) or at any time
        (bounds of :mod:`trajrisk.continuous`; ``events`` are then the step
        events S_t, or the refined grid's for smooth paths).
    step_method : {'halfplane', 'hybrid', 'lattice'} or None
        How the step events were bounded (continuous time, Brownian paths;
        None otherwise); in the JSON and the table's time line then.
    """

    steps: int
    seconds: float
    events: EventProbabilities
    bounds: dict = field(default_factory=dict)
    estimates: dict = field(default_factory=dict)
    warnings: tuple = ()
    time: str = "discrete"
    step_method: str | None = None

    def best(self, kind: str) -> tuple[float, str] | None:
        """The smallest upper (``kind='upper'``) or largest lower bound
        computed, and the name of the bound attaining it; None if none."""
        found = [(b.value, b.name) for b in self.bounds.values() if b.kind == kind]
        if not found:
            return None
        pick = min if kind == "upper" else max
        return pick(found, key=lambda x: x[0])  # the first computed wins a tie

    @property
    def best_upper(self) -> tuple[float, str] | None:
        """(value, name) of the smallest upper bound computed."""
        return self.best("upper")

    @property
    def best_lower(self) -> tuple[float, str] | None:
        """(value, name) of the largest lower bound computed."""
        return self.best("lower")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``trajrisk evaluate --json`` (plain Python types)."""
        return {
            "steps": self.steps,
            "time": self.time,
            **({"step_method": self.step_method} if self.step_method is not None else {}),
            "seconds": round(self.seconds, 6),
            "event_probabilities": {
                "p": [float(x) for x in self.events.p],
                "max_abs_error": float(self.events.max_abs_error),
                "certified": bool(self.events.certified),
            },
            "bounds": {
                b.name: {"kind": b.kind, "value": float(b.value), "seconds": round(b.seconds, 6), "certified": b.certified}
                for b in self.bounds.values()
            },
            "estimates": {name: e.to_dict() for name, e in self.estimates.items()},
            "warnings": list(self.warnings),
            **{f"best_{k}": (None if self.best(k) is None else {"value": float(self.best(k)[0]), "bound": self.best(k)[1]})
               for k in ("upper", "lower")},
        }

    def table(self) -> str:
        """A plain-text table: one row per bound, then the estimates."""
        names = [*self.bounds, *self.estimates]
        w = max([24, *(len(n) + 2 for n in names)])  # a name column that every name fits in
        rows = [f"{'bound':<{w}}{'kind':<8}{'value':>14}{'seconds':>11}"]
        rows.append("-" * len(rows[0]))
        for kind in ("upper", "lower"):
            for b in self.bounds.values():
                if b.kind == kind:
                    rows.append(f"{b.name:<{w}}{b.kind:<8}{_fmt(b.value):>14}{b.seconds:>11.4f}")
        for kind in ("upper", "lower"):
            b = self.best(kind)
            if b is not None:
                rows.append(f"{'best_' + kind:<{w}}{kind:<8}{_fmt(b[0]):>14}{'':>11}  ({b[1]})")
        for name, e in self.estimates.items():
            ci = f"[{_fmt(e.ci95[0])}, {_fmt(e.ci95[1])}]"
            rows.append(f"{name:<{w}}{'estimate':<8}{_fmt(e.value):>14}{e.seconds:>11.4f}  95% CI {ci}, {e.samples} samples")
        T = self.steps - 1
        rows.append(
            f"{self.steps} positions ({T} step{'s' if T != 1 else ''}); event probabilities within "
            f"{self.events.max_abs_error:.1e}; bounds in {self.seconds:.3f} s"
        )
        how = f"; step events by {self.step_method}" if self.step_method is not None else ""
        rows.append(f"time: continuous (collision at any time in [0, T]{how})" if self.time == "continuous"
                    else "time: discrete (collision at the sampling instants)")
        estimated = [b.name for b in self.bounds.values() if not b.certified]
        if not estimated:
            rows.append("certified: every error bound is proven")
        else:
            rows.append(f"certified: {'no' if len(estimated) == len(self.bounds) else 'partly'}; the error bounds of "
                        f"{', '.join(estimated)} include a-posteriori or statistical error estimates")
        return "\n".join(rows)


def _fmt(x: float) -> str:
    return f"{x:.6f}" if (x == 0 or x >= 1e-3) else f"{x:.3e}"


def evaluate_distribution(
    distribution: TrajectoryDistribution,
    environment: Environment,
    bounds: Iterable[str] | None = None,
    samples: int = 0,
    rng=None,
    tol: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    setup_seconds: float = 0.0,
    importance: int = 0,
    time: str = "discrete",
    points_per_step: int | None = None,
    step_method: str | None = None,
) -> RiskReport:
    """Bounds (and optionally Monte Carlo) for a trajectory distribution.

    Parameters
    ----------
    distribution : TrajectoryDistribution
    environment : Environment
    bounds : iterable of str, optional
        Names from :data:`trajrisk.bounds.BOUNDS`; by default all but the
        third-order ones (:func:`trajrisk.bounds.default_bounds`). Only the
        pair (and triple) probabilities the chosen bounds need are computed.
    samples : int
        Monte Carlo samples; 0 skips Monte Carlo.
    rng : None, int or numpy.random.Generator
        Seed of the Monte Carlo estimate.
    tol : float, optional
        Requested absolute accuracy of each event probability; by default
        min(1e-10, 1e-3 x Boole's bound) (:func:`trajrisk.events.resolve_tol`).
    progress : callable(done, total), optional
        Called by the pair probabilities of long plans and by the
        estimators as they go.
    setup_seconds : float
        Time already spent building the distribution, added to ``seconds``.
    importance : int
        Samples of the mixture importance sampler for rare collisions (Owen,
        Maximov and Chertkov 2019); 0 skips it. Seeded from ``rng`` too.
    time : {'discrete', 'continuous'}
        'continuous': the bounds of :data:`trajrisk.continuous_bounds.CONTINUOUS_BOUNDS`
        (all that apply by default) and the continuous-time Monte Carlo
        (``estimates['continuous_monte_carlo']``); needs a model with an
        intra-step law.
    points_per_step : int, optional
        Grid of the continuous-time lower bounds (default
        :data:`trajrisk.continuous_bounds.GRID_POINTS`, 2).
    step_method : {'halfplane', 'hybrid', 'lattice'}, optional
        How the step events of ``time='continuous'`` are bounded
        (:func:`trajrisk.continuous.step_event_probabilities`): half-plane
        integrals (deterministic, fast; loose at obstacle corners), the
        randomized lattice rule on the vertices' tangent cones (tight at
        corners, a statistical error, about 100 times the cost), or the
        lattice only where the half-planes leave a gap. Default
        'halfplane'; an error with ``time='discrete'``.

    Examples
    --------
    >>> s = trajrisk.bundled_scenario("demo")                                  # doctest: +SKIP
    >>> r = evaluate_distribution(s.distribution(), s.environment, time="continuous", samples=20_000)  # doctest: +SKIP
    >>> r.bounds["step_chain"].value, r.estimates["continuous_monte_carlo"].value  # doctest: +SKIP
    """
    if time not in ("discrete", "continuous"):
        raise ValueError(f"time: expected 'discrete' or 'continuous', got {time!r}")
    if step_method is not None and step_method not in ("halfplane", "hybrid", "lattice"):
        raise ValueError(f"step_method: expected 'halfplane', 'hybrid' or 'lattice', got {step_method!r}")
    if step_method is not None and time != "continuous":
        raise ValueError("step_method: only with time 'continuous' (it says how the step events are bounded)")
    if isinstance(bounds, str):
        bounds = [bounds]
    if time == "continuous":
        return _evaluate_continuous(distribution, environment, bounds, samples, rng, tol, progress, setup_seconds,
                                    importance, points_per_step, step_method or "halfplane")
    names = default_bounds() if bounds is None else list(dict.fromkeys(bounds))
    unknown = [n for n in names if n not in BOUNDS]
    if unknown:
        raise ValueError(f"bounds: unknown bound {unknown[0]!r} (expected some of {', '.join(BOUNDS)})")
    for name, v in (("samples", samples), ("importance", importance)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name}: expected a non-negative integer, got {v!r}")
    if importance == 1:
        raise ValueError("importance: needs at least 2 samples for its interval (0 skips it)")
    try:
        gen = np.random.default_rng(rng)
    except (TypeError, ValueError):
        raise ValueError(f"rng: expected None, a non-negative integer or a numpy Generator, got {rng!r}") from None
    t_start = _time.perf_counter()
    # one computation at the richest level the bounds need (it holds the
    # poorer ones); each bound is timed as the stage it reads plus its own work
    events = event_probabilities(distribution, environment, pairs=pairs_needed(names) if names else "none", tol=tol,
                                 progress=progress)
    # the triples the third-order bounds among names ask for, computed once
    events, tri_seconds = _with_triples(distribution, environment, events, names)
    results: dict[str, BoundResult] = {}
    for name in names:
        bound = BOUNDS[name]
        t0 = _time.perf_counter()
        value = float(bound.func(events))
        stage = events.seconds_for(pairs_needed([name])) + (tri_seconds if bound.triples is not None else 0.0)
        results[name] = BoundResult(name, bound.kind, value, stage + _time.perf_counter() - t0,
                                    is_certified(name, events))
    seconds = setup_seconds + _time.perf_counter() - t_start
    estimates: dict[str, Estimate] = {}
    # Monte Carlo draws from rng itself, every other estimator from a child
    # stream of its own: a result does not depend on which others ran
    names = list(ESTIMATORS)
    streams = dict(zip(names, [gen, *gen.spawn(len(names) - 1)]))
    for name, n in (("monte_carlo", samples), ("importance_sampling", importance)):
        if n:
            estimates[name] = ESTIMATORS[name](distribution, environment, n, rng=streams[name], progress=progress, events=events)
    warnings = _warnings(tol, events, results)
    return RiskReport(steps=distribution.steps, seconds=seconds, events=events, bounds=results, estimates=estimates,
                      warnings=warnings)


def _evaluate_continuous(distribution, environment, bounds, samples, rng, tol, progress, setup_seconds, importance,
                         points_per_step, step_method) -> RiskReport:
    """:func:`evaluate_distribution` with ``time='continuous'``."""
    from .continuous_bounds import continuous_bounds

    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 0:
        raise ValueError(f"samples: expected a non-negative integer, got {samples!r}")
    if importance:
        raise ValueError("importance: the importance sampler checks the instants only; not with time: continuous")
    try:
        gen = np.random.default_rng(rng)
    except (TypeError, ValueError):
        raise ValueError(f"rng: expected None, a non-negative integer or a numpy Generator, got {rng!r}") from None
    t0 = _time.perf_counter()
    found, events = continuous_bounds(distribution, environment, bounds, tol=tol, step_method=step_method,
                                      **({} if points_per_step is None else {"points_per_step": points_per_step}))
    results = {n: BoundResult(n, k, v, s, c) for n, (k, v, s, c) in found.items()}
    seconds = setup_seconds + _time.perf_counter() - t0
    estimates = {}
    if samples:
        estimates["continuous_monte_carlo"] = ESTIMATORS["continuous_monte_carlo"](distribution, environment, samples,
                                                                                  rng=gen, progress=progress)
    used = step_method if any(n.startswith("step_") for n in results) else None  # None: no step events computed
    return RiskReport(steps=distribution.steps, seconds=seconds, events=events, bounds=results, estimates=estimates,
                      time="continuous", step_method=used)


def _warnings(tol, events, results) -> tuple:
    """The numerical caveats of a report (see :attr:`RiskReport.warnings`)."""
    out = []
    used = events.tol
    nominal = _nominal(events)
    if tol is not None and used > tol:
        out.append(f"tol: {tol:g} is below what double precision can deliver here; the event probabilities "
                   f"were computed to {used:.3g} (8 ulps of the largest p_t)")
    for name, b in results.items():
        width = abs(b.value - float(BOUNDS[name].func(nominal)))
        if width > 0.1 * b.value and width > 0:
            out.append(f"{name}: its numerical error ({width:.2g}) exceeds a tenth of its value ({b.value:.3g}); "
                       f"ask for a smaller tol")
    return tuple(out)


def _nominal(ev: EventProbabilities) -> EventProbabilities:
    """The same values with every error bound zero (what a bound would be
    without its widening)."""
    zero = lambda a: None if a is None else np.where(np.isnan(a), np.nan, 0.0)  # noqa: E731  (NaN: not computed)
    tri = ev.triples if ev.triples is None else dataclasses.replace(ev.triples, err=zero(ev.triples.err))
    return dataclasses.replace(ev, p_err=zero(ev.p_err), p_consecutive_err=zero(ev.p_consecutive_err),
                               p_pair_err=zero(ev.p_pair_err), triples=tri)


def _with_triples(distribution, environment, ev, names):
    """The event probabilities with the triples that the third-order bounds
    among ``names`` read (their union, computed once), and the seconds of
    the triples. Without dense pairs or in 3D there are none (the bounds
    then fall back to their safe ends)."""
    third = [n for n in names if BOUNDS[n].triples is not None]
    if not third or ev.p_pair is None or distribution.dim != 2 or ev.pairs != "all":
        return ev, 0.0
    wanted = unique_triples(*[BOUNDS[n].triples(ev) for n in third])
    tri = triple_probabilities(distribution, environment, ev, wanted)
    return dataclasses.replace(ev, triples=tri), tri.seconds


def evaluate(
    scenario,
    bounds: Iterable[str] | None = None,
    samples: int | None = None,
    rng=None,
    tol: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    importance: int = 0,
    time: str | None = None,
    step_method: str | None = None,
) -> RiskReport:
    """Evaluate a :class:`~trajrisk.scenario.Scenario`: every bound, and Monte Carlo.

    Parameters
    ----------
    scenario : Scenario
        From :func:`trajrisk.load_scenario`.
    bounds : iterable of str, optional
        Bound names; all by default.
    samples : int, optional
        Monte Carlo samples; the scenario's ``monte_carlo.samples`` by default,
        0 skips Monte Carlo.
    rng : None, int or numpy.random.Generator
        Monte Carlo seed; the scenario's ``monte_carlo.seed`` by default.
    tol : float, optional
        Requested absolute accuracy of each event probability (default:
        min(1e-10, 1e-3 x Boole's bound)).
    progress : callable(done, total), optional
        Called by the 3D pair probabilities and by Monte Carlo as they go.
    importance : int
        Importance-sampling samples (0 skips it).
    time : {'discrete', 'continuous'}, optional
        The scenario's ``time`` by default.
    step_method : {'halfplane', 'hybrid', 'lattice'}, optional
        With ``time='continuous'``: how the step events are bounded
        (:func:`evaluate_distribution`).
    """
    if not (hasattr(scenario, "distribution") and hasattr(scenario, "environment") and hasattr(scenario, "monte_carlo")):
        raise ValueError(
            f"scenario: expected a Scenario (trajrisk.load_scenario(path)), got {type(scenario).__name__}"
        )
    if samples is None:
        samples = scenario.monte_carlo.samples
    if rng is None:
        rng = scenario.monte_carlo.seed
    if time is None:
        time = getattr(scenario, "time", "discrete")
    t0 = _time.perf_counter()
    distribution = scenario.distribution()
    return evaluate_distribution(
        distribution,
        scenario.environment,
        bounds=bounds,
        samples=samples,
        rng=rng,
        tol=tol,
        progress=progress,
        setup_seconds=_time.perf_counter() - t0,
        importance=importance,
        time=time,
        step_method=step_method,
    )
