"""The ``trajrisk`` command: orchestration only (argument parsing, files, terminal)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main", "Progress"]

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


class Progress:
    """A progress bar on stderr for long work (tqdm): drawn only on a terminal
    and only once the work has taken more than ``delay`` seconds.

    Call it as ``progress(done, total)``, or ``progress(done, total,
    failed=k)`` over a batch (the failures are shown beside the count); a new
    ``total`` starts a new bar (the next phase of the work); ``close()`` ends it.
    """

    def __init__(self, label: str, stream=None, delay: float = 1.0):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.bar = None
        self.failed = 0

    def __call__(self, done: int, total: int, failed: int = 0) -> None:
        from tqdm import tqdm

        if self.bar is not None and self.bar.total != total:
            self.close()
        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.label, file=self.stream, delay=self.delay, leave=True,
                            disable=None, dynamic_ncols=True)
            self.failed = 0
        if failed != self.failed:
            self.failed = failed
            self.bar.set_postfix_str(f"{failed} failed", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _fail(msg: str) -> int:
    print(f"trajrisk: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _warn(lines) -> None:
    for line in lines:
        print(f"trajrisk: warning: {line}", file=sys.stderr)


def _output(path: str, flag: str = "--out") -> Path:
    """An output file path, checked before any work: its folder must exist
    (none is created behind the user's back) and it must not be a folder."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{flag}: {p} is a directory (give a file name, e.g. {p / 'out.png'})")
    if not p.parent.is_dir():
        raise ValueError(f"{flag}: no such directory {str(p.parent)!r}")
    return p


def _bound_names(text: str | None):
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("--bounds: give a comma-separated list of bound names")
    if names == ["all"]:
        from .bounds import BOUNDS

        return list(BOUNDS)
    return names


def _report(scenario, args, label: str):
    from .report import evaluate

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
        )
    finally:
        progress.close()
    _warn(report.warnings)
    return report


def _write_figure(scenario, report, out: Path, title: str) -> None:
    from .plotting import risk_figure, save_figure

    dist = scenario.distribution()
    bounds = [(b.name, b.kind, b.value) for b in report.bounds.values()]
    estimates = [(n, e.value, e.ci95[0], e.ci95[1]) for n, e in report.estimates.items()]
    save_figure(risk_figure(scenario.environment, dist.mean, dist.marginal_cov, title, bounds, estimates), out)


def _write_csv(report, out: Path) -> None:
    from .plotting import write_csv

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
    from .scenario import load_scenario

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


# ------------------------------------------------------------------ batches
def _is_batch(args) -> bool:
    """Several scenarios, a folder, or a batch option: one JSON line per scenario."""
    return (len(args.scenario) > 1 or args.jobs is not None or args.scheduler is not None or args.ordered
            or any(a != "-" and Path(a).is_dir() for a in args.scenario))


def _open_executor(args):
    """The executor that ``--jobs``/``--scheduler`` ask for, entered on an
    ExitStack (closing it shuts the workers down); Dask's absence or an
    unreachable scheduler is a usage error naming the option."""
    from contextlib import ExitStack

    from .parallel import DaskUnavailable, executor

    stack = ExitStack()
    try:
        ex = stack.enter_context(executor(args.jobs or 1, args.scheduler))
    except DaskUnavailable as e:
        flag = f"--scheduler {args.scheduler}" if args.scheduler is not None else f"--jobs {args.jobs}"
        raise ValueError(f"{flag}: {e}") from None
    return stack, ex


def _scenario_files(names: list[str]) -> list[str]:
    """The scenarios of a batch in the order given, a folder standing for its
    .yaml and .yml files by name."""
    files = []
    for name in names:
        p = Path(name)
        if name != "-" and p.is_dir():
            found = sorted(str(q) for q in p.iterdir() if q.suffix in (".yaml", ".yml") and q.is_file())
            if not found:
                raise ValueError(f"{name}: no .yaml or .yml files in this directory")
            files += found
        else:
            files.append(name)
    return files


def _line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else e.__class__.__name__


def _evaluate_unit(options: dict, item: tuple) -> dict:
    """One scenario of a batch (run on a worker): the ``--json`` object with
    ``file`` first and the scenario's warnings before the report's, or
    ``{"file", "error"}`` with its one-line error."""
    name, text, source, error = item
    if error is None:
        from .report import evaluate
        from .scenario import read_scenario

        try:
            scenario = read_scenario(text, source=source)
            d = evaluate(scenario, **options).to_dict()
            return {"file": name, **d, "warnings": [*scenario.warnings, *d["warnings"]]}
        except (ValueError, OSError) as e:
            error = _line(e)
        except Exception as e:  # noqa: BLE001 - one file's bug must not stop the batch; its record says what
            error = f"internal error: {e.__class__.__name__}: {_line(e)}"
    return {"file": name, "error": error}


class _JsonLines:
    """JSON lines, each written whole by one write and flushed as it comes:
    a reader (or a killed run) sees whole lines and at most one truncated
    last line. To a file (created or truncated, 0666 minus the umask), or to
    standard output."""

    def __init__(self, path: Path | None):
        import os

        self.fd = None if path is None else os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o666)

    def write(self, record: dict) -> None:
        import os

        line = json.dumps(record) + "\n"
        if self.fd is None:
            sys.stdout.write(line)
            sys.stdout.flush()
            return
        data = line.encode()
        while data:
            data = data[os.write(self.fd, data):]

    def close(self) -> None:
        import os

        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _cmd_evaluate_batch(args) -> int:
    from functools import partial

    from .parallel import TaskFailed
    from .scenario import scenario_text

    if args.csv is not None:
        return _fail("--csv: only with a single scenario (a batch writes one JSON line per scenario)")
    out = None if args.out is None else _output(args.out)
    files = _scenario_files(args.scenario)
    items = []
    for name in files:  # read here: the workers need no access to the files
        try:
            items.append((name, *scenario_text(name), None))
        except ValueError as e:
            items.append((name, None, None, _line(e)))
    options = {"bounds": _bound_names(args.bounds), "samples": args.samples, "rng": args.seed, "tol": args.tol,
               "importance": args.importance, "time": args.time}
    stack, ex = _open_executor(args)
    sink = _JsonLines(out)
    progress = Progress("evaluate")
    done = failed = 0
    try:
        with stack:
            for k, rec in ex.imap(partial(_evaluate_unit, options), items, ordered=args.ordered, failures="return"):
                if isinstance(rec, TaskFailed):  # a worker died or the result could not come back
                    rec = {"file": items[k][0], "error": f"internal error: {rec.message}"}
                done += 1
                failed += "error" in rec
                sink.write(rec)
                progress(done, len(items), failed=failed)
    finally:
        progress.close()
        sink.close()
    if failed:
        where = f" in {out}" if out is not None else ""
        return _fail(f"{failed} of {len(items)} scenarios failed (the error is in each one's record{where})")
    return 0


def _cmd_demo(args) -> int:
    from .scenario import bundled_path, bundled_scenarios, load_scenario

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


def _point(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}") from None
    if len(vals) < 2:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}")
    return vals


def _cmd_plan(args) -> int:
    import numpy as np

    from .planning import PlanningError, plan_nominal, plan_safe, random_environment, scenario_dict
    from .scenario import load_scenario, save_scenario

    if args.risk is not None and (args.safety is not None or args.nominal):
        return _fail(f"argument --risk: not allowed with argument {'--nominal' if args.nominal else '--safety'}")
    safety = 0.99 if args.safety is None else args.safety
    out = _output(args.out)
    execution, base = None, None
    if args.scenario:
        base = load_scenario(args.scenario)
        model = base.execution.model
        if model.type.state_dim is None:
            return _fail(f"--scenario: planning needs a model whose state is the position; {args.scenario} has a "
                         f"{base.system.n}-state {model.kind!r} model")
        env, start, goal = base.environment, base.plan.states[0], base.plan.states[-1]
        execution = base.execution
    else:
        env, start, goal = random_environment(args.seed)
    start = np.asarray(args.start if args.start is not None else start, dtype=float)
    goal = np.asarray(args.goal if args.goal is not None else goal, dtype=float)
    if start.shape == goal.shape and args.step >= float(np.linalg.norm(goal - start)) > 0:
        return _fail(f"--step: {args.step:g} is not shorter than the start-goal distance {np.linalg.norm(goal - start):.4g}")
    try:
        if args.risk is not None:
            return _plan_risk(args, env, start, goal, execution, base, out)
        iterations = 2000 if args.iterations is None else args.iterations
        if args.nominal:
            result = plan_nominal(env, start, goal, step=args.step, seed=args.seed, execution=execution, iterations=iterations)
        else:
            result = plan_safe(env, start, goal, safety, step=args.step, execution=execution, seed=args.seed,
                               iterations=iterations)
    except PlanningError as e:
        return _fail(f"planning failed: {e}")
    data = scenario_dict(env, result, execution=execution, monte_carlo={"samples": 100_000, "seed": args.seed})
    if base is not None:
        # every key of the scenario that the plan does not replace
        data = {**base.data, "plan": data["plan"]}
    path = save_scenario(data, out)
    kind = "nominally safe" if args.nominal else f"safe at level {safety:g}"
    print(f"wrote {path}: a plan of {result.plan.T} step{'s' if result.plan.T != 1 else ''}, {kind}")
    return 0


def _plan_risk(args, env, start, goal, execution, base, out) -> int:
    """``trajrisk plan --risk``: the risk-bounded planner; the plan is written as its states."""
    from .planning import plan_risk_bounded, scenario_dict
    from .scenario import save_scenario

    progress = Progress("planning")
    try:
        kw = {} if args.iterations is None else {"samples": args.iterations}
        result = plan_risk_bounded(env, start, goal, args.risk, bound=args.bound, step=args.step, execution=execution,
                                   seed=args.seed, progress=progress, **kw)
    finally:
        progress.close()
    data = scenario_dict(env, result.plan, execution=execution, monte_carlo={"samples": 100_000, "seed": args.seed})
    if base is not None:
        data = {**base.data, "plan": data["plan"]}
    path = save_scenario(data, out)
    print(f"wrote {path}: a plan of {result.plan.T} steps, length {result.length:.4f}, "
          f"{result.bound} {result.certified:.4g} <= {result.risk:g} (certified), planned in {result.seconds:.2f} s")
    return 0


class CheckpointStore:
    """Results of finished work units, one JSON object per line, appended and
    flushed to disk as each finishes, so that a killed run loses at most the
    unit in progress. The file name carries a hash of the configuration: a
    different configuration never resumes from another's results."""

    def __init__(self, directory: Path, name: str, config: dict):
        import hashlib

        key = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode()).hexdigest()[:12]
        self.path = Path(directory) / f".{name}-{key}.checkpoint.jsonl"

    def load(self) -> dict:
        """Finished records by index; a truncated last line (killed mid-write) is ignored."""
        done = {}
        if not self.path.exists():
            return done
        for line in self.path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[int(rec["index"])] = rec
        return done

    def append(self, record: dict) -> None:
        import os

        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _cmd_reproduce(args) -> int:
    from .experiments import experiment
    from .plotting import write_text

    mod = experiment(args.name)
    if args.noise_scale is not None and args.name != "random-environments":
        raise ValueError("--noise-scale: only for random-environments")
    config = (mod.configure(args.quick, args.seed, args.noise_scale if args.noise_scale is not None else 1.0)
              if args.name == "random-environments" else mod.configure(args.quick, args.seed))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stack, ex = _open_executor(args)
    progress = Progress(args.name)
    try:
        with stack:
            if args.name in ("random-environments", "risk-bounded"):
                # the records are written here, in this process, once each, as their environments finish
                store = CheckpointStore(out, args.name, dict(config.__dict__))
                done = store.load()
                if done:
                    print(f"resuming: {len(done)} of {config.environments} environments already done ({store.path})",
                          file=sys.stderr)
                data = mod.run(config, progress=progress, done=done, on_result=store.append, executor=ex)
            else:
                data = mod.run(config, progress=progress, executor=ex)
    finally:
        progress.close()
    written = mod.render(data, out)
    data_path = out / f"{args.name}.json"
    write_text(data_path, json.dumps(data, indent=1, default=str))
    for p in [*written, data_path]:
        print(f"wrote {p}")
    return 0


def _nonneg_int(text: str) -> int:
    """A non-negative integer; an integral float literal such as 1e5 counts."""
    try:
        v = float(text) if any(c in text for c in ".eE") else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0 or not float(v).is_integer() or v > 2**62:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return int(v)


def _positive_int(text: str) -> int:
    try:
        v = _nonneg_int(text)
    except argparse.ArgumentTypeError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _level(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a level in (0, 1), got {text!r}") from None
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"expected a level in (0, 1), got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="trajrisk",
        description="Upper and lower bounds on the end-to-end collision probability of an LQG-tracked plan.",
    )
    from . import __version__

    ap.add_argument("--version", action="version", version=f"trajrisk {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    from .bounds import BOUNDS

    def eval_options(p, default_samples_help):
        p.add_argument("--json", action="store_true", help="print the report as one JSON object")
        p.add_argument("--bounds", metavar="NAMES",
                       help="comma-separated bounds to compute, or 'all' (default: all but the third-order "
                            f"ones, which read triple probabilities): {', '.join(BOUNDS)}")
        p.add_argument("--samples", type=_nonneg_int, metavar="N", help=f"Monte Carlo samples, 0 skips it ({default_samples_help})")
        p.add_argument("--seed", type=_nonneg_int, help="Monte Carlo seed (default: the scenario's monte_carlo.seed)")
        p.add_argument("--tol", type=_positive_float, default=None, metavar="TOL",
                       help="absolute accuracy of each event probability (default: min(1e-10, 1e-3 x Boole's bound), "
                            "relative to the risk for rare collisions)")
        p.add_argument("--importance", type=_nonneg_int, default=0, metavar="N",
                       help="also estimate by importance sampling with N samples, for rare collisions (default 0: off)")
        p.add_argument("--time", choices=("discrete", "continuous"), default=None,
                       help="collision at the sampling instants (the paper's) or at any time (default: the scenario's time, "
                            "else discrete)")

    def parallel_options(p, unit):
        g = p.add_mutually_exclusive_group()
        g.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                       help=f"{unit} on N worker processes of this machine (default 1: in this process; "
                            "N > 1 needs Dask: pip install 'trajrisk[dask]')")
        g.add_argument("--scheduler", metavar="ADDRESS",
                       help=f"{unit} on the workers of a running Dask scheduler (tcp://HOST:PORT; see the README)")

    p = sub.add_parser("evaluate", help="bounds and Monte Carlo for a scenario file, or a batch of them")
    p.add_argument("scenario", nargs="+",
                   help="scenario YAML file, '-' for standard input, or a bundled scenario's name (demo --list); several, "
                        "or a folder (its .yaml files), make a batch: one JSON line per scenario, as each finishes")
    eval_options(p, "default: the scenario's monte_carlo.samples")
    p.add_argument("--out", metavar="FILE",
                   help="one scenario: also draw the plan with its ellipses and the bounds (PNG); a batch: write the "
                        "JSON lines to FILE (default: standard output)")
    p.add_argument("--csv", metavar="FILE", help="also write the bounds and estimates as CSV (one scenario)")
    parallel_options(p, "evaluate the batch")
    p.add_argument("--ordered", action="store_true", help="a batch's lines in the order given (default: as they finish)")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("demo", help="evaluate the bundled example and draw it")
    eval_options(p, "default 100000")
    p.add_argument("--out", default="trajrisk-demo.png", help="figure path (default trajrisk-demo.png)")
    p.add_argument("--list", action="store_true", help="list the bundled scenarios (usable by name in evaluate)")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("plan", help="plan in a random environment and write a scenario file")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed of the environment and the planner (default 0)")
    p.add_argument("--safety", type=_level, help="instantaneous safety level in (0, 1) (default 0.99)")
    p.add_argument("--nominal", action="store_true", help="only the planned positions collision-free (ignores --safety)")
    p.add_argument("--risk", type=_level, metavar="BUDGET",
                   help="the shortest plan whose end-to-end collision probability is certified at most BUDGET, in (0, 1)")
    p.add_argument("--bound", choices=["hunter_chain", "hunter", "boole"], default="hunter_chain",
                   help="with --risk: the bound that certifies the plan (default hunter_chain)")
    p.add_argument("--step", type=_positive_float, default=0.02, help="step length (default 0.02)")
    p.add_argument("--scenario", help="plan in this scenario's environment, from its plan's start to its goal")
    p.add_argument("--start", type=_point, metavar="X,Y", help="start position (default: random, or the scenario's)")
    p.add_argument("--goal", type=_point, metavar="X,Y", help="goal position (default: random, or the scenario's)")
    p.add_argument("--iterations", type=_nonneg_int,
                   help="RRT* iterations per planner run (default 2000); with --risk, uniform roadmap samples (default 1000)")
    p.add_argument("--out", required=True, help="scenario file to write")
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("reproduce", help="reproduce an experiment of the paper")
    p.add_argument("name", help="safety-levels, random-environments, discretization or risk-bounded")
    p.add_argument("--out", default="out", help="output directory (default out/)")
    p.add_argument("--quick", action="store_true", help="a small version, for tests")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="seed of all randomness (default 0)")
    p.add_argument("--noise-scale", type=_positive_float, default=None, metavar="K",
                   help="random-environments: process and measurement noise both times K (default 1)")
    parallel_options(p, "run the environments (the levels, the step counts)")
    p.set_defaults(func=_cmd_reproduce)
    return ap


def main(argv=None) -> int:
    """Entry point; returns the exit code (2 for bad input, with one line on stderr)."""
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("trajrisk: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError) as e:
        return _fail(str(e).splitlines()[0] if str(e) else e.__class__.__name__)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
