"""Experiment 2 (paper, Sec. IV, Table I): 100 random environments.

For each environment (random convex polygons, random start and goal), a
nominally safe RRT* plan (only the planned positions and segments
collision-free), every bound and Monte Carlo (1e5 samples). The table gives,
for each bound, its mean absolute error against Monte Carlo in percentage
points and its average time (what the bound costs alone from the
distribution, event probabilities included), and Monte Carlo's time.

Each environment's result is handed to ``on_result`` as soon as it is
finished, and ``done`` results are not recomputed, so a run can be
checkpointed and resumed; every environment is seeded from the command-line
seed alone, so a resumed run gives the same values as an uninterrupted one.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import plotting
from ..closed_loop import Execution
from ..models import MODELS, ModelSpec
from ..parallel import SerialExecutor
from ..planning import PlanningError, plan_nominal, random_environment
from .common import PAPER_BOUNDS, PLANNER_TIME_LIMIT, evaluate_rows, label

if TYPE_CHECKING:
    from ..geometry import Environment
    from ..planning import PlanResult

#: The bounds of the table: the paper's, two more second-order lower bounds,
#: and the third-order ones (which read triple probabilities).
TABLE_BOUNDS = (*PAPER_BOUNDS, "de_caen", "kuai_alajaji_takahara", "cherry", "tree4", "window2", "window_lower1",
                "kat_entries")

__all__ = ["Config", "configure", "run", "run_one", "plan_one", "summarize", "render"]


@dataclass(frozen=True)
class Config:
    """What the experiment runs.

    Attributes
    ----------
    environments : int
        Number of random environments (paper: 100).
    samples : int
        Monte Carlo samples per plan (paper: 1e5).
    step : float
        Step length of the plans.
    seed : int
        Environment i is ``random_environment(seed * 100003 + i)``; its
        planner and Monte Carlo seeds derive from the same number.
    iterations : int
        RRT* iterations per planner run.
    tol : float
        Accuracy of each event probability (the bounds stay valid at any
        tolerance; the quick versions use a coarser one).
    noise_scale : float
        Process and measurement noise of the ground robot, both times this
        factor (Z = V = 1e-3 K; 1 is the default model).
    bounds : tuple of str
        The bounds of the table: the paper's eight, de Caen's and
        Kuai-Alajaji-Takahara's, and the third-order ones.
    """

    environments: int = 100
    samples: int = 100_000
    step: float = 0.02
    seed: int = 0
    iterations: int = 2000
    tol: float = 1e-10
    noise_scale: float = 1.0
    bounds: tuple = TABLE_BOUNDS

    @classmethod
    def full(cls, seed: int = 0, noise_scale: float = 1.0) -> "Config":
        return cls(seed=seed, noise_scale=noise_scale)

    @classmethod
    def quick(cls, seed: int = 0, noise_scale: float = 1.0) -> "Config":
        return cls(seed=seed, environments=3, samples=4_000, iterations=400, step=0.04, tol=1e-7, noise_scale=noise_scale)


def configure(quick: bool, seed: int, noise_scale: float = 1.0) -> Config:
    if not (isinstance(noise_scale, (int, float)) and noise_scale > 0 and np.isfinite(noise_scale)):
        raise ValueError(f"noise_scale: must be a positive number, got {noise_scale!r}")
    return Config.quick(seed, noise_scale) if quick else Config.full(seed, noise_scale)


def _execution(config: Config) -> Execution:
    """The paper's ground robot with its noise scaled by ``config.noise_scale``."""
    defaults = MODELS["ground_robot"].defaults
    K = float(config.noise_scale)
    return Execution(ModelSpec("ground_robot", {"Z": K * defaults["Z"], "V": K * defaults["V"]}))


def _env_seed(config: Config, i: int) -> int:
    return config.seed * 100_003 + i


def plan_one(config: Config, i: int) -> tuple["Environment", "PlanResult", int]:
    """Environment ``i`` and its plan, as the experiment makes them.

    Returns
    -------
    environment : Environment
    result : PlanResult
        ``result.distribution`` is the closed-loop distribution of the table.
    env_seed : int
        The seed of the environment, its planner and its Monte Carlo.

    Raises
    ------
    PlanningError
        Where no plan is found.
    """
    env_seed = _env_seed(config, i)
    env, start, goal = random_environment(env_seed)
    res = plan_nominal(env, start, goal, step=config.step, seed=env_seed, iterations=config.iterations,
                       time_limit=PLANNER_TIME_LIMIT, fresh_process=True, execution=_execution(config))
    return env, res, env_seed


def run_one(config: Config, i: int) -> dict:
    """Environment ``i``: plan, bounds, Monte Carlo. Plain data (JSON-able).

    An environment where no plan is found gives a record with ``"error"``.
    """
    try:
        env, res, env_seed = plan_one(config, i)
    except PlanningError as e:
        return {"index": i, "env_seed": _env_seed(config, i), "error": str(e)}
    rows = evaluate_rows(res.distribution, env, bounds=list(config.bounds), samples=config.samples, seed=env_seed,
                         tol=config.tol)
    return {
        "index": i,
        "env_seed": env_seed,
        "steps": int(res.distribution.T),  # T, as in Plan.from_waypoints(steps=T)
        "obstacles": len(env.obstacles),
        **rows,
    }


def _accepts_failed(fn) -> bool:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):  # a builtin without a signature
        return False
    return any(p.name == "failed" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def run(config: Config, progress=None, done: dict | None = None, on_result=None, executor=None) -> dict:
    """All environments, skipping those in ``done``.

    Parameters
    ----------
    config : Config
    progress : callable(done, total[, failed=0]), optional
        Called as environments finish; with ``failed`` (those without a
        plan) when it takes that keyword.
    done : dict of int to dict, optional
        Results already computed (from a checkpoint), by environment index.
    on_result : callable(record), optional
        Called in this process with each new record, once, as soon as its
        environment is finished (to checkpoint it), in the order they finish.
    executor : trajrisk.parallel executor, optional
        Where the environments run (default: here, one after another). The
        values do not depend on it: environment ``i`` is seeded from
        ``config.seed`` and ``i`` alone.

    Returns
    -------
    dict
        ``records`` (one per environment, in order), ``table`` (see
        :func:`summarize`) and ``config``.
    """
    records = {i: rec for i, rec in (done or {}).items() if 0 <= i < config.environments}
    todo = [i for i in range(config.environments) if i not in records]
    ex = executor if executor is not None else SerialExecutor()

    # a (done, total) callback, as every other progress callback of the package, keeps working
    takes_failed = progress is not None and _accepts_failed(progress)

    def tick():
        if progress:
            failed = sum("error" in r for r in records.values())
            if takes_failed:
                progress(len(records), config.environments, failed=failed)
            else:
                progress(len(records), config.environments)

    if records:
        tick()
    for k, rec in ex.imap(partial(run_one, config), todo):
        records[todo[k]] = rec
        if on_result is not None:
            on_result(rec)
        tick()
    ordered = [records[i] for i in range(config.environments)]
    return {"config": dict(config.__dict__), "records": ordered, "table": summarize(ordered)}


def summarize(records: list[dict]) -> list[dict]:
    """Table I: per bound its kind, mean absolute error against Monte Carlo
    [percentage points] and average seconds; and Monte Carlo's own row.

    Also counts, for each bound, the environments where it falls on the wrong
    side of Monte Carlo by more than 4 standard errors (``violations``, with
    the standard error of at least one hit; a real violation) and outside its 95 % interval (``outside_ci95``; expected
    by chance for about 2.5 % of the environments when a bound is nearly exact).
    """
    ok = [r for r in records if "error" not in r and r.get("monte_carlo")]
    table = []
    if not ok:
        return table
    mc = np.array([r["monte_carlo"]["value"] for r in ok])
    n = np.array([r["monte_carlo"]["samples"] for r in ok], dtype=float)
    # the standard error with at least one hit: with none, the plain one is 0
    # and any positive lower bound would count as a violation
    se = np.sqrt(np.maximum(mc, 1.0 / n) * (1.0 - mc) / n)
    lo = np.array([r["monte_carlo"]["low"] for r in ok])
    hi = np.array([r["monte_carlo"]["high"] for r in ok])
    for name in ok[0]["bounds"]:
        kind = ok[0]["bounds"][name]["kind"]
        v = np.array([r["bounds"][name]["value"] for r in ok])
        secs = np.array([r["bounds"][name]["seconds"] for r in ok])
        wrong = (v < mc - 4 * se) if kind == "upper" else (v > mc + 4 * se)
        outside = (v < lo) if kind == "upper" else (v > hi)
        table.append(
            {
                "bound": name,
                "kind": kind,
                "mae_pp": float(100 * np.mean(np.abs(v - mc))),
                "seconds": float(np.mean(secs)),
                "violations": int(np.count_nonzero(wrong)),
                "outside_ci95": int(np.count_nonzero(outside)),
                "environments": len(ok),
            }
        )
    # the best of each kind per environment, and the bound attaining it most often
    for kind, pick in (("upper", np.argmin), ("lower", np.argmax)):
        names = [n for n in ok[0]["bounds"] if ok[0]["bounds"][n]["kind"] == kind]
        if not names:
            continue
        V = np.array([[r["bounds"][n]["value"] for n in names] for r in ok])
        S = np.array([[r["bounds"][n]["seconds"] for n in names] for r in ok])
        j = pick(V, axis=1)
        v = V[np.arange(len(ok)), j]
        wrong = (v < mc - 4 * se) if kind == "upper" else (v > mc + 4 * se)
        outside = (v < lo) if kind == "upper" else (v > hi)
        counts = np.bincount(j, minlength=len(names))
        table.append({"bound": f"best_{kind}", "kind": kind, "mae_pp": float(100 * np.mean(np.abs(v - mc))),
                      "seconds": float(np.mean(S.max(axis=1))), "violations": int(np.count_nonzero(wrong)),
                      "outside_ci95": int(np.count_nonzero(outside)), "environments": len(ok),
                      "attained_by": {names[q]: int(counts[q]) for q in np.flatnonzero(counts)}})
    table.append(
        {
            "bound": "monte_carlo",
            "kind": "estimate",
            "mae_pp": 0.0,
            "seconds": float(np.mean([r["monte_carlo"]["seconds"] for r in ok])),
            "violations": 0,
            "outside_ci95": 0,
            "environments": len(ok),
        }
    )
    return table




def markdown_table(data: dict) -> str:
    """The table in the paper's layout (Table I)."""
    table = {row["bound"]: row for row in data["table"]}
    recs = data["records"]
    n_ok = sum(1 for r in recs if "error" not in r)
    mc = table.get("monte_carlo")
    lines = [
        f"Comparison of bounds over {n_ok} trajectories (of {len(recs)} random environments) in terms of mean "
        f"absolute error with respect to Monte Carlo ({data['config']['samples']:,} samples) and computation time"
        f"{_noise_note(data['config'])}.",
        "",
        "| Estimates | Mean Absolute Error [%] | Avg. Time [s] |",
        "|---|---:|---:|",
    ]
    if mc:
        lines.append(f"| Monte Carlo | (reference) | {mc['seconds']:.4f} |")
    for kind, title in (("upper", "*Upper bounds*"), ("lower", "*Lower bounds*")):
        lines.append(f"| {title} | | |")
        for name, row in table.items():
            if row["kind"] == kind:
                lines.append(f"| {label(name)} | {row['mae_pp']:.3f} | {row['seconds']:.5f} |")
    rows = [r for r in data["table"] if r["kind"] != "estimate"]
    lines.append("")
    for r in rows:
        if "attained_by" in r:
            who = ", ".join(f"{label(n)} {c}" for n, c in sorted(r["attained_by"].items(), key=lambda x: -x[1]))
            lines.append(f"{label(r['bound'])} is the best of each environment's {r['kind']} bounds (attained by: {who}); "
                         f"its time is that of the slowest of them.")
    bad = [f"{r['bound']} ({r['violations']})" for r in rows if r["violations"]]
    lines.append(
        "No bound is on the wrong side of Monte Carlo by more than 4 standard errors in any environment."
        if not bad
        else "Bounds on the wrong side of Monte Carlo by more than 4 standard errors: " + ", ".join(bad) + "."
    )
    near = [f"{r['bound']} {r['outside_ci95']}" for r in rows if r["outside_ci95"]]
    if near:
        lines.append(
            "Outside the Monte Carlo 95% interval on the wrong side, by chance where a bound is nearly exact "
            "(environments): " + ", ".join(near) + "."
        )
    return "\n".join(lines) + "\n"


def _noise_note(config: dict) -> str:
    K = float(config.get("noise_scale", 1.0))
    return "" if K == 1.0 else f", process and measurement noise {K:g} times the default"


def render(data: dict, out_dir) -> list[Path]:
    """``random-environments.csv`` (bound,kind,mae_pp,seconds), ``random-environments.md``
    (the table) and ``random-environments-records.csv`` (every value)."""
    out_dir = Path(out_dir)
    p_csv = out_dir / "random-environments.csv"
    plotting.write_csv(
        p_csv,
        ["bound", "kind", "mae_pp", "seconds"],
        [[r["bound"], r["kind"], f"{r['mae_pp']:.6f}", f"{r['seconds']:.6f}"] for r in data["table"]],
    )
    p_md = out_dir / "random-environments.md"
    plotting.write_text(p_md, markdown_table(data))
    rows = []
    for r in data["records"]:
        if "error" in r:
            rows.append([r["index"], r["env_seed"], "", "error", "", "", r["error"]])
            continue
        for name, b in r["bounds"].items():
            rows.append([r["index"], r["env_seed"], r["steps"], name, repr(b["value"]), f"{b['seconds']:.6f}", ""])
        m = r["monte_carlo"]
        rows.append([r["index"], r["env_seed"], r["steps"], "monte_carlo", repr(m["value"]), f"{m['seconds']:.6f}", f"{m['low']!r} {m['high']!r}"])
    p_rec = out_dir / "random-environments-records.csv"
    plotting.write_csv(p_rec, ["environment", "env_seed", "steps", "bound", "value", "seconds", "note"], rows)
    return [p_csv, p_md, p_rec]
