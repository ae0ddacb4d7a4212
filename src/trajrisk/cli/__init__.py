"""The ``trajrisk`` command: orchestration only (argument parsing, files, terminal)."""

from __future__ import annotations

import argparse
import sys

from ._common import EXIT_INTERRUPTED, Progress, _fail, _level, _nonneg_int, _point, _positive_float, _positive_int
from ._evaluate import _cmd_demo, _cmd_evaluate
from ._plan import _cmd_plan
from ._reproduce import CheckpointStore, _cmd_reproduce

__all__ = ["main", "Progress", "CheckpointStore"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="trajrisk",
        description="Upper and lower bounds on the end-to-end collision probability of an LQG-tracked plan.",
    )
    from .. import __version__

    ap.add_argument("--version", action="version", version=f"trajrisk {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    from ..bounds import BOUNDS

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
        p.add_argument("--step-method", choices=("halfplane", "hybrid", "lattice"), default=None,
                       help="with --time continuous: how the step events are bounded: half-plane integrals (default; "
                            "fast, loose at obstacle corners), the lattice rule on the corners' tangent cones (tight, "
                            "statistical error, about 100x the cost), or the lattice only near corners")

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
    p.add_argument("--time", choices=("discrete", "continuous"), default=None,
                   help="with --risk: certify collision at the sampling instants (default) or at any time "
                        "(the bound's step-event version: step_chain, step_boole)")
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
