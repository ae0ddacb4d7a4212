"""Risk-bounded planning against its baselines, over random environments and budgets.

Four planners, each asked for a plan from start to goal whose end-to-end
collision probability is at most the budget:

* ``risk_bounded``: :func:`trajrisk.planning.plan_risk_bounded` (the chain
  bound inside the search, certified by ``evaluate``);
* ``safety_bisection`` (a): the instantaneous safety criterion, bisecting the
  level until the certified chain bound meets the budget;
* ``boole_budget`` (b): the same search as ``risk_bounded`` budgeted and
  certified with Boole's bound (as CC-RRT and risk allocation budget);
* ``mcmp`` (c): a uniform obstacle inflation bisected until a Monte Carlo
  estimate (1e4 samples) of the exact loop meets the budget.

For every plan returned: its length, planning time, certified bounds
(``hunter_chain`` and ``boole``) and a Monte Carlo estimate of the exact
loop (1e5 samples). Environment i is ``random_environment(seed * 100003 +
i)``, as in the random-environments experiment; each environment's record is
handed to ``on_result`` as soon as it is done and ``done`` records are not
recomputed (checkpoint and resume). One more unit plans in the demo
environment at every budget, for the figure.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from .. import plotting
from ..parallel import SerialExecutor
from ..planning import PlanningError, plan_risk_bounded, random_environment
from ..planning.risk_baselines import plan_inflation_mc, plan_safety_bisection
from ..planning.roadmap import path_length
from .common import PLANNER_TIME_LIMIT, as_list, evaluate_rows, paper_environment

__all__ = ["Config", "configure", "run", "run_one", "summarize", "render", "METHODS"]

METHODS = ("risk_bounded", "safety_bisection", "boole_budget", "mcmp")
LABELS = {
    "risk_bounded": "the chain bound summed inside the search, the plan certified by evaluate",
    "safety_bisection": "the instantaneous criterion (RRT*), its level bisected until evaluate's chain bound certifies",
    "boole_budget": "the same search as risk-bounded, budgeted and certified with Boole's bound (as CC-RRT)",
    "mcmp": "a uniform obstacle inflation (RRT*) bisected until a 1e4-sample Monte Carlo meets the "
            "budget; certifies nothing",
}
SHORT = {"risk_bounded": "risk-bounded", "safety_bisection": "(a) safety bisection",
         "boole_budget": "(b) Boole budget", "mcmp": "(c) MCMP"}


@dataclass(frozen=True)
class Config:
    """What the experiment runs.

    Attributes
    ----------
    environments : int
        Random environments.
    budgets : tuple of float
        Risk budgets.
    samples : int
        Monte Carlo samples of the check of every returned plan.
    step : float
        Step length of the plans.
    seed : int
        Environment i is ``random_environment(seed * 100003 + i)``; its
        planners and Monte Carlo are seeded from the same number.
    roadmap : int
        Roadmap samples of ``risk_bounded`` and ``boole_budget``.
    iterations : int
        RRT* iterations of each run of the baselines (a) and (c).
    bisections : int
        Bisection steps of (a) and (c) after the two ends.
    mcmp_samples : int
        Monte Carlo samples of each setting (c) tries.
    tol : float
        Accuracy of the event probabilities.
    demo : bool
        Also plan in the demo environment (the figure of plans).
    """

    environments: int = 100
    budgets: tuple = (0.01, 0.05, 0.10)
    samples: int = 100_000
    step: float = 0.02
    seed: int = 0
    roadmap: int = 1000
    iterations: int = 2000
    bisections: int = 5
    mcmp_samples: int = 10_000
    tol: float = 1e-10
    demo: bool = True

    @classmethod
    def full(cls, seed: int = 0) -> "Config":
        return cls(seed=seed)

    @classmethod
    def quick(cls, seed: int = 0) -> "Config":
        return cls(seed=seed, environments=2, budgets=(0.1,), samples=1_000, step=0.05, roadmap=150, iterations=150,
                   bisections=1, mcmp_samples=500, tol=1e-7, demo=False)


def configure(quick: bool, seed: int) -> Config:
    return Config.quick(seed) if quick else Config.full(seed)


def _env_seed(config: Config, i: int) -> int:
    return config.seed * 100_003 + i


def _check(dist, env, config: Config, seed: int) -> dict:
    rows = evaluate_rows(dist, env, bounds=["hunter_chain", "boole"], samples=config.samples, seed=seed, tol=config.tol)
    return {"certified": {k: v["value"] for k, v in rows["bounds"].items()}, "monte_carlo": rows["monte_carlo"]}


def _plans(config: Config, env, start, goal, seed: int, keep_states: bool) -> dict:
    """Every method at every budget in one environment: {method: {budget: entry}}."""
    out = {m: {} for m in METHODS}
    caches = {"safety_bisection": {}, "mcmp": {}}
    checked: dict = {}
    for b_index, budget in enumerate(config.budgets):
        for method in METHODS:
            entry: dict = {"ok": False}
            try:
                if method in ("risk_bounded", "boole_budget"):
                    res = plan_risk_bounded(env, start, goal, budget, bound="hunter_chain" if method == "risk_bounded" else "boole",
                                            step=config.step, seed=seed, samples=config.roadmap, tol=config.tol)
                    plan, dist, seconds = res.plan, res.distribution, res.seconds
                    entry.update(parameter=None, value=res.certified)
                elif method == "safety_bisection":
                    res = plan_safety_bisection(env, start, goal, budget, step=config.step, seed=seed, iterations=config.iterations,
                                                bisections=config.bisections, tol=config.tol, cache=caches[method],
                                                time_limit=PLANNER_TIME_LIMIT)
                    plan, dist, seconds = res.result.plan, res.result.distribution, res.seconds
                    entry.update(parameter=res.parameter, value=res.value, tries=len(res.tries))
                else:
                    res = plan_inflation_mc(env, start, goal, budget, step=config.step, seed=seed, iterations=config.iterations,
                                            bisections=config.bisections, samples=config.mcmp_samples, cache=caches[method],
                                            time_limit=PLANNER_TIME_LIMIT)
                    plan, dist, seconds = res.result.plan, res.result.distribution, res.seconds
                    entry.update(parameter=res.parameter, value=res.value, tries=len(res.tries))
            except PlanningError as e:
                entry["error"] = str(e)
                out[method][str(budget)] = entry
                continue
            except (ValueError, RuntimeError, np.linalg.LinAlgError) as e:  # recorded, not fatal to a long run
                entry["error"] = f"{type(e).__name__}: {e}"
                entry["crash"] = True
                out[method][str(budget)] = entry
                continue
            key = plan.states.tobytes()
            if key not in checked:  # the same plan at several budgets: checked once
                checked[key] = _check(dist, env, config, seed + 7919 * (b_index + 1))
            entry.update(ok=True, length=path_length(plan.states), seconds=float(seconds), steps=int(plan.T), **checked[key])
            if keep_states:
                entry["states"] = as_list(plan.states)
            out[method][str(budget)] = entry
    return out


def run_one(config: Config, i: int) -> dict:
    """Environment ``i`` (``i == config.environments``: the demo), every method and budget. Plain data."""
    if i == config.environments:
        env, start, goal = paper_environment()
        seed, demo = config.seed, True
    else:
        seed = _env_seed(config, i)
        env, start, goal = random_environment(seed)
        demo = False
    return {"index": i, "env_seed": seed, "demo": demo, "obstacles": len(env.obstacles),
            "start": as_list(start), "goal": as_list(goal), "methods": _plans(config, env, start, goal, seed, demo)}


def run(config: Config, progress=None, done: dict | None = None, on_result=None, executor=None) -> dict:
    """Every environment (and the demo), skipping those in ``done``.

    Parameters
    ----------
    config : Config
    progress : callable(done, total), optional
    done : dict of int to dict, optional
        Records already computed (from a checkpoint), by index.
    on_result : callable(record), optional
        Called in this process with each new record as soon as it is finished.
    executor : trajrisk.parallel executor, optional
        Where the environments run (default: here, one after another). The
        values do not depend on it: environment ``i`` is seeded from
        ``config.seed`` and ``i`` alone.

    Returns
    -------
    dict
        ``records`` (random environments, in order), ``demo`` (the demo's
        record or None), ``table`` (:func:`summarize`) and ``config``.
    """
    order = ([config.environments] if config.demo else []) + list(range(config.environments))  # the demo first
    by_index = {i: rec for i, rec in (done or {}).items() if i in order}
    todo = [i for i in order if i not in by_index]
    ex = executor if executor is not None else SerialExecutor()
    if by_index and progress:
        progress(len(by_index), len(order))
    for k, rec in ex.imap(partial(run_one, config), todo):
        by_index[todo[k]] = rec
        if on_result is not None:
            on_result(rec)
        if progress:
            progress(len(by_index), len(order))
    records = [by_index[i] for i in range(config.environments)]
    demo = by_index.get(config.environments) if config.demo else None
    cfg = dict(config.__dict__) | {"budgets": list(config.budgets)}
    return {"config": cfg, "records": records, "demo": demo, "table": summarize(records, config.budgets)}


def _quartiles(x) -> dict:
    x = np.asarray(x, dtype=float)
    if not x.size:
        return {"median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(x, [25, 50, 75])
    return {"median": float(med), "q1": float(q1), "q3": float(q3)}


def summarize(records: list[dict], budgets) -> list[dict]:
    """Per method and budget: success rate, lengths, length ratios against
    ``risk_bounded`` (per environment where both succeeded), times, and the
    checks of every returned plan.

    ``certified_ok`` counts plans whose certified bound (Boole's for
    ``boole_budget``, the chain bound otherwise) is within the budget;
    ``mc_ok`` those whose 1e5-sample Monte Carlo is at most the budget plus 4
    standard errors (with at least one hit in the standard error), and
    ``mc_over`` those whose estimate is above the budget.
    """
    table = []
    n = len(records)
    for budget in budgets:
        key = str(budget)
        ours = {r["index"]: r["methods"]["risk_bounded"][key] for r in records}
        for method in METHODS:
            entries = {r["index"]: r["methods"][method][key] for r in records}
            ok = {i: e for i, e in entries.items() if e["ok"]}
            both = [i for i in ok if ours[i]["ok"]]
            lengths = [e["length"] for e in ok.values()]
            ratios = [ours[i]["length"] / ok[i]["length"] for i in both]
            cert_name = "boole" if method == "boole_budget" else "hunter_chain"
            cert_ok = sum(1 for e in ok.values() if e["certified"][cert_name] <= budget)
            mc_ok = mc_over = 0
            for e in ok.values():
                m = e["monte_carlo"]
                se = np.sqrt(max(m["value"], 1.0 / m["samples"]) * (1.0 - m["value"]) / m["samples"])
                mc_ok += m["value"] <= budget + 4 * se
                mc_over += m["value"] > budget
            secs = [e["seconds"] for e in ok.values()]
            table.append({
                "method": method,
                "budget": float(budget),
                "environments": n,
                "success": len(ok),
                "mean_length": float(np.mean(lengths)) if lengths else None,
                "mean_length_common": float(np.mean([ok[i]["length"] for i in both])) if both else None,
                "ours_mean_length_common": float(np.mean([ours[i]["length"] for i in both])) if both else None,
                "common": len(both),
                "ratio": _quartiles(ratios),
                "median_seconds": float(np.median(secs)) if secs else None,
                "mean_seconds": float(np.mean(secs)) if secs else None,
                "certified_ok": int(cert_ok),
                "mc_ok": int(mc_ok),
                "mc_over": int(mc_over),
                "crashes": int(sum(1 for e in entries.values() if e.get("crash"))),
            })
    return table


def _f(x, fmt):
    return "" if x is None else format(x, fmt)


def markdown_table(data: dict) -> str:
    """The comparison table and what it shows."""
    cfg = data["config"]
    lines = [
        f"Risk-bounded planning against its baselines over {len(data['records'])} random environments "
        f"(step {cfg['step']:g}; Monte Carlo check of every returned plan with {cfg['samples']:,} samples). "
        "Ratio: the risk-bounded plan's length over the method's, per environment where both returned a plan "
        "(median [quartiles]); mean lengths over those environments.",
        "",
        "| budget | method | success | mean length | ratio ours/method | median time [s] | mean time [s] "
        "| certified <= budget | MC <= budget + 4 SE | MC > budget |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in data["table"]:
        q = row["ratio"]
        ratio = "" if row["method"] == "risk_bounded" or q["median"] is None else \
            f"{q['median']:.4f} [{q['q1']:.4f}, {q['q3']:.4f}]"
        mean = _f(row["mean_length_common"], ".4f")
        if row["method"] != "risk_bounded" and row["ours_mean_length_common"] is not None:
            mean += f" (ours {row['ours_mean_length_common']:.4f})"
        lines.append(
            f"| {row['budget']:g} | {SHORT[row['method']]} | {row['success']}/{row['environments']} | {mean} | {ratio} "
            f"| {_f(row['median_seconds'], '.2f')} | {_f(row['mean_seconds'], '.2f')} | {row['certified_ok']}/{row['success']} "
            f"| {row['mc_ok']}/{row['success']} | {row['mc_over']} |"
        )
    lines += ["", "Certified: the method's own certificate (Boole's bound for (b), the chain bound of evaluate "
              "otherwise; for (c), which certifies nothing, the chain bound of its plan for comparison). MC: the "
              "Monte Carlo estimate of the exact loop, its standard error from at least one hit.",
              "", "Methods:"] + [f"- {SHORT[m]}: {LABELS[m]}." for m in METHODS]
    return "\n".join(lines) + "\n"


def render(data: dict, out_dir) -> list[Path]:
    """``risk-bounded.csv`` (the table), ``risk-bounded.md``, ``risk-bounded-records.csv``
    (every plan), ``risk-bounded-lengths.png`` (path length against the budget) and,
    with the demo, ``risk-bounded-demo.png`` (its plans for every method and budget)."""
    out_dir = Path(out_dir)
    budgets = data["config"]["budgets"]
    p_csv = out_dir / "risk-bounded.csv"
    head = ["budget", "method", "environments", "success", "mean_length", "mean_length_common", "ours_mean_length_common",
            "ratio_median", "ratio_q1", "ratio_q3", "median_seconds", "mean_seconds", "certified_ok", "mc_ok", "mc_over"]
    rows = [[r["budget"], r["method"], r["environments"], r["success"], r["mean_length"], r["mean_length_common"],
             r["ours_mean_length_common"], r["ratio"]["median"], r["ratio"]["q1"], r["ratio"]["q3"], r["median_seconds"],
             r["mean_seconds"], r["certified_ok"], r["mc_ok"], r["mc_over"]] for r in data["table"]]
    plotting.write_csv(p_csv, head, [["" if v is None else v for v in row] for row in rows])
    p_md = out_dir / "risk-bounded.md"
    plotting.write_text(p_md, markdown_table(data))
    rec_rows = []
    for r in data["records"] + ([data["demo"]] if data.get("demo") else []):
        for method, per in r["methods"].items():
            for b, e in per.items():
                if not e["ok"]:
                    rec_rows.append([r["index"], r["env_seed"], method, b, "", "", "", "", "", "", "", e.get("error", "")])
                    continue
                m = e["monte_carlo"]
                rec_rows.append([r["index"], r["env_seed"], method, b, repr(e["length"]), f"{e['seconds']:.3f}", e["steps"],
                                 repr(e["certified"]["hunter_chain"]), repr(e["certified"]["boole"]), repr(m["value"]),
                                 repr(m["std_error"]), "demo" if r.get("demo") else ""])
    p_rec = out_dir / "risk-bounded-records.csv"
    plotting.write_csv(p_rec, ["environment", "env_seed", "method", "budget", "length", "seconds", "steps", "hunter_chain",
                               "boole", "monte_carlo", "mc_std_error", "note"], rec_rows)
    written = [p_csv, p_md, p_rec]
    # path length against the budget, over the environments where every method returned a plan
    common = [r for r in data["records"] if all(r["methods"][m][str(b)]["ok"] for m in METHODS for b in budgets)]
    if common:
        series = [{"label": f"{SHORT[m]}", "kind": "upper" if m == "risk_bounded" else "lower",
                   "y": [float(np.mean([r["methods"][m][str(b)]["length"] for r in common])) for b in budgets]}
                  for m in METHODS]
        fig = plotting.lines_figure(list(budgets), series,
                                    f"Mean path length ({len(common)} environments where every method planned)",
                                    "risk budget", "mean path length", xticks=list(budgets))
        p_len = out_dir / "risk-bounded-lengths.png"
        plotting.save_figure(fig, p_len)
        written.append(p_len)
    demo = data.get("demo")
    if demo:
        env, _, _ = paper_environment()
        panels = []
        for m in METHODS:
            for b in budgets:
                e = demo["methods"][m][str(b)]
                if not e["ok"]:
                    continue
                st = np.array(e["states"])
                panels.append({"mean": st, "covs": None, "radius": 2.0,
                               "title": f"{SHORT[m]}, budget {b:g}: length {e['length']:.3f},\n"
                                        f"chain {e['certified']['hunter_chain']:.3g}, MC {e['monte_carlo']['value']:.3g}"})
        fig = plotting.plan_panels(env, panels, "Plans in the demo environment at each risk budget", ncols=len(budgets))
        p_demo = out_dir / "risk-bounded-demo.png"
        plotting.save_figure(fig, p_demo)
        written.append(p_demo)
    return written
