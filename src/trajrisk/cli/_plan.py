"""``trajrisk plan``: a plan in a random environment (or a scenario's), written as a scenario file."""

from __future__ import annotations

from ._common import Progress, _fail, _output


def _cmd_plan(args) -> int:
    import numpy as np

    from ..planning import PlanningError, plan_nominal, plan_safe, random_environment, scenario_dict
    from ..scenario import load_scenario, save_scenario

    if args.risk is not None and (args.safety is not None or args.nominal):
        return _fail(f"argument --risk: not allowed with argument {'--nominal' if args.nominal else '--safety'}")
    if args.time is not None and args.risk is None:
        return _fail("argument --time: only with --risk")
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
    from ..planning import plan_risk_bounded, scenario_dict
    from ..scenario import save_scenario

    progress = Progress("planning")
    try:
        kw = {} if args.iterations is None else {"samples": args.iterations}
        result = plan_risk_bounded(env, start, goal, args.risk, bound=args.bound, step=args.step, execution=execution,
                                   seed=args.seed, progress=progress, time=args.time or "discrete", **kw)
    finally:
        progress.close()
    data = scenario_dict(env, result.plan, execution=execution, monte_carlo={"samples": 100_000, "seed": args.seed})
    if base is not None:
        data = {**base.data, "plan": data["plan"]}
    if result.time == "continuous":  # evaluate reads the file in the time it was certified in
        data["time"] = "continuous"
    elif base is not None:
        data.pop("time", None)
    path = save_scenario(data, out)
    when = ", collision at any time" if result.time == "continuous" else ""
    print(f"wrote {path}: a plan of {result.plan.T} steps, length {result.length:.4f}, "
          f"{result.bound} {result.certified:.4g} <= {result.risk:g} (certified{when}), planned in {result.seconds:.2f} s")
    return 0
