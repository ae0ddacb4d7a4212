"""``trajrisk evaluate`` of one scenario, and ``trajrisk demo``."""

from __future__ import annotations

import json
from pathlib import Path

from ._batch import _cmd_evaluate_batch, _is_batch
from ._common import Progress, _bound_names, _output, _warn


def _report(scenario, args, label: str):
    from ..report import evaluate

    _warn(scenario.warnings)
    progress = Progress(label)  # the pair probabilities of long plans, then the estimators
    try:
        report = evaluate(
            scenario,
            bounds=_bound_names(args.bounds),
            samples=args.samples,
            rng=args.seed,
            tol=args.tol,
            progress=progress,
            importance=args.importance,
            time=args.time,
            step_method=args.step_method,
        )
    finally:
        progress.close()
    _warn(report.warnings)
    return report


def _write_figure(scenario, report, out: Path, title: str) -> None:
    from ..plotting import risk_figure, save_figure

    dist = scenario.distribution()
    bounds = [(b.name, b.kind, b.value) for b in report.bounds.values()]
    estimates = [(n, e.value, e.ci95[0], e.ci95[1]) for n, e in report.estimates.items()]
    save_figure(risk_figure(scenario.environment, dist.mean, dist.marginal_cov, title, bounds, estimates), out)


def _write_csv(report, out: Path) -> None:
    from ..plotting import write_csv

    rows = [[b.name, b.kind, repr(b.value), f"{b.seconds:.6f}", b.certified, "", "", ""] for b in report.bounds.values()]
    rows += [[n, "estimate", repr(e.value), f"{e.seconds:.6f}", "", repr(e.ci95[0]), repr(e.ci95[1]), e.samples]
             for n, e in report.estimates.items()]
    write_csv(out, ["name", "kind", "value", "seconds", "certified", "ci_low", "ci_high", "samples"], rows)


def _print_report(report, args, extra: dict | None = None) -> None:
    if args.json:
        print(json.dumps({**report.to_dict(), **(extra or {})}))
    else:
        print(report.table())
        for k, v in (extra or {}).items():
            print(f"{k}: {v}")


def _cmd_evaluate(args) -> int:
    from ..scenario import load_scenario

    if _is_batch(args):
        return _cmd_evaluate_batch(args)
    (path,) = args.scenario
    out = None if args.out is None else _output(args.out)
    csv = None if args.csv is None else _output(args.csv, "--csv")
    scenario = load_scenario(path)
    report = _report(scenario, args, "stdin" if path == "-" else Path(path).name)
    extra = {}
    if out is not None:
        _write_figure(scenario, report, out, f"{scenario.name or 'scenario'}: {report.steps - 1} steps, 2-sigma ellipses")
        extra["figure"] = str(out)
    if csv is not None:
        _write_csv(report, csv)
        extra["csv"] = str(csv)
    _print_report(report, args, extra)
    return 0


def _cmd_demo(args) -> int:
    from ..scenario import bundled_path, bundled_scenarios, load_scenario

    if args.list:
        for name in bundled_scenarios():
            first = bundled_path(name).read_text().splitlines()[0].lstrip("# ")
            print(f"{name:<20}{first}")
        return 0
    out = _output(args.out)
    scenario = load_scenario(bundled_path("demo"))
    report = _report(scenario, args, "demo")
    _write_figure(scenario, report, out, f"trajrisk demo: plan of {report.steps - 1} steps, 2-sigma ellipses")
    _print_report(report, args, {"figure": str(out)})
    return 0
