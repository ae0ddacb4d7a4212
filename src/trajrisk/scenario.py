"""Scenario files: the one reader (and writer) of user files.

A scenario is a YAML mapping (the format of ``docs/design.md``, "Scenario files")::

    workspace: {low: [0, 0], high: [1, 1]}
    obstacles:
      - vertices: [[0.3, 0.3], [0.5, 0.3], [0.5, 0.5], [0.3, 0.5]]
      - box: {low: [0.6, 0.1], high: [0.8, 0.3]}
      - halfspaces: {A: [[1, 0], [-1, 0], [0, 1], [0, -1]], b: [0.1, -0.2, 0.6, -0.7]}
    plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.02}   # or steps: N, or states: [...]
    model: ground_robot
    noise: {Z: 1.0e-3, V: 1.0e-3}
    controller: {Q: 1.0, R: 1.0}
    monte_carlo: {samples: 100000, seed: 0}
    time: discrete                 # or continuous: collision at any time

or, instead of ``model`` and ``noise``, a time-invariant linear model
``system: {A, B, C, W, V, position}``. Every error is a :class:`ScenarioError`
whose message starts with the key path (``obstacles[2].vertices: not convex``).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .closed_loop import Execution, closed_loop
from .distribution import TrajectoryDistribution
from .geometry import Environment, Polytope
from .lqg import LQGTracker, lqg_tracker
from .models import MODELS, ModelSpec
from .plans import Plan
from .systems import LinearGaussianSystem
from ._scenario_fields import (  # noqa: F401  (ScenarioError is this module's public error)
    ScenarioError,
    _err,
    _integer,
    _mapping,
    _matrix_or_scalar,
    _number,
    _numbers,
    _strip,
    _typename,
    _wrap,
)

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "scenario_text",
    "parse_scenario",
    "save_scenario",
    "bundled_scenario",
    "bundled_scenarios",
    "bundled_path",
    "read_scenario",
    "write_atomic",
    "DEFAULTS",
]

DEFAULTS: dict[str, Any] = {
    "workspace": {"low": [0.0, 0.0], "high": [1.0, 1.0]},
    "obstacles": [],
    "model": "ground_robot",
    "noise": {"Z": 1.0e-3, "V": 1.0e-3},
    "controller": {"Q": 1.0, "R": 1.0},
    "monte_carlo": {"samples": 100_000, "seed": 0},
}
_TOP_KEYS = {"workspace", "obstacles", "plan", "model", "noise", "controller", "monte_carlo", "system", "name", "time"}
TIMES = ("discrete", "continuous")


@dataclass(frozen=True)
class MonteCarloSettings:
    """Monte Carlo defaults of a scenario."""

    samples: int = 100_000
    seed: int | None = 0


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: environment, plan, model and controller.

    Attributes
    ----------
    environment : Environment
    plan : Plan
    execution : Execution
        The robot model (with its noise) and the LQG weights.
    monte_carlo : MonteCarloSettings
    name : str
    data : dict
        The mapping the scenario was read from (for writing it back).
    warnings : tuple of str
        What is legal but probably not meant: an obstacle outside the
        workspace, a planned path through an obstacle (one line each,
        starting with the key).
    time : {'discrete', 'continuous'}
        Collision checked at the sampling instants (the paper's) or at any time.
    """

    environment: Environment
    plan: Plan
    execution: Execution = field(default_factory=Execution)
    monte_carlo: MonteCarloSettings = field(default_factory=MonteCarloSettings)
    name: str = ""
    data: dict = field(default_factory=dict, repr=False)
    warnings: tuple = ()
    time: str = "discrete"

    @property
    def Q(self):  # noqa: N802 (the paper's name)
        """State weight of the LQG tracker, as given."""
        return self.execution.Q

    @property
    def R(self):  # noqa: N802
        """Control weight of the LQG tracker, as given."""
        return self.execution.R

    @cached_property
    def system(self) -> LinearGaussianSystem:
        """The model's system along the plan."""
        return self.execution.system(self.plan)

    @cached_property
    def tracker(self) -> LQGTracker:
        """The LQG tracker of the scenario's system and weights."""
        return lqg_tracker(self.system, Q=self.Q, R=self.R)

    def distribution(self) -> TrajectoryDistribution:
        """The closed-loop TrajectoryDistribution of positions (cached)."""
        if "_distribution" not in self.__dict__:
            self.__dict__["_distribution"] = closed_loop(self.system, self.tracker, self.plan)
        return self.__dict__["_distribution"]


# ---------------------------------------------------------------- reading
def _polytope(item, path: str, dim: int) -> Polytope:
    if not isinstance(item, dict):
        raise _err(path, f"expected a mapping with one of vertices, box, halfspaces; got {_typename(item)}")
    _mapping(item, path, {"vertices", "box", "halfspaces", "name"})
    kinds = [k for k in ("vertices", "box", "halfspaces") if k in item]
    if len(kinds) != 1:
        raise _err(path, "give exactly one of vertices, box, halfspaces")
    kind = kinds[0]
    name = str(item.get("name", ""))
    sub = f"{path}.{kind}"
    if kind == "vertices":
        v = _numbers(item["vertices"], sub, ndim=2)
        if v.shape[1] != dim:
            raise _err(sub, f"points have {v.shape[1]} coordinates but the workspace has {dim}")
        return _strip(sub, Polytope.from_vertices, v, name)
    if kind == "box":
        b = _mapping(item["box"], sub, {"low", "high"}, {"low", "high"})
        lo = _numbers(b["low"], f"{sub}.low", ndim=1)
        hi = _numbers(b["high"], f"{sub}.high", ndim=1)
        if lo.size != dim or hi.size != dim:
            raise _err(sub, f"low and high need {dim} coordinates like the workspace")
        return _strip(sub, Polytope.box, lo, hi, name)
    h = _mapping(item["halfspaces"], sub, {"A", "b"}, {"A", "b"})
    A = _numbers(h["A"], f"{sub}.A", ndim=2)
    bb = _numbers(h["b"], f"{sub}.b", ndim=1)
    if A.shape[1] != dim:
        raise _err(f"{sub}.A", f"rows have {A.shape[1]} coordinates but the workspace has {dim}")
    return _strip(sub, Polytope.from_halfspaces, A, bb, name)


def parse_scenario(data: Any, source: str = "") -> Scenario:
    """Validate a scenario mapping (as read from YAML) and build its parts.

    Raises
    ------
    ScenarioError
        Naming the key path of the first problem found.
    """
    if data is None:
        raise _err("", "the scenario is empty")
    _mapping(data, "", _TOP_KEYS, {"plan"})
    # workspace
    ws = _mapping(data.get("workspace", DEFAULTS["workspace"]), "workspace", {"low", "high"}, {"low", "high"})
    lo = _numbers(ws["low"], "workspace.low", ndim=1)
    hi = _numbers(ws["high"], "workspace.high", ndim=1)
    if lo.size != hi.size:
        raise _err("workspace", f"low has {lo.size} coordinates but high has {hi.size}")
    if lo.size < 2:
        raise _err("workspace.low", f"needs at least 2 coordinates, got {lo.size}")
    if lo.size > 3:
        raise _err("workspace", f"has {lo.size} coordinates; trajrisk supports 2D and 3D workspaces")
    workspace = _strip("workspace", Polytope.box, lo, hi, "workspace")
    dim = lo.size
    # obstacles
    obs_data = data.get("obstacles", [])
    if obs_data is None:
        obs_data = []
    if not isinstance(obs_data, list):
        raise _err("obstacles", f"expected a list, got {_typename(obs_data)}")
    obstacles = [_polytope(item, f"obstacles[{i}]", dim) for i, item in enumerate(obs_data)]
    try:
        environment = Environment(workspace, tuple(obstacles))
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    # model
    if "system" in data and ("model" in data or "noise" in data):
        raise _err("system", "give either system or model/noise, not both")
    if "system" in data:
        parameters = _general_system(data["system"])
        kind, n = "linear", parameters["A"].shape[0]
    else:
        kind = data.get("model", DEFAULTS["model"])
        noise_models = [name for name, m in MODELS.items() if m.section == "noise"]
        if kind not in noise_models:
            raise _err("model", f"unknown model {kind!r} (expected one of {', '.join(noise_models)}, or give system)")
        defaults = MODELS[kind].defaults
        noise = _mapping(data.get("noise", {}), "noise", set(defaults))
        parameters = {k: _matrix_or_scalar(v, f"noise.{k}", dim) for k, v in noise.items()}
        n = MODELS[kind].state_dim(dim)
    plan = _plan(data["plan"], n, dim, general=kind == "linear" or n != dim)
    position = parameters["position"] if kind == "linear" else np.eye(dim, n)
    if position.shape[0] != dim:
        raise _err("system.position", f"maps to {position.shape[0]} coordinates but the workspace has {dim}")
    pos = plan.states @ position.T
    if environment.in_collision(pos[:1])[0]:
        i = next(i for i, ob in enumerate(environment.obstacles) if ob.contains(pos[0]))
        ob = environment.obstacles[i]
        interior = bool(np.all(ob.A @ pos[0] - ob.b > 1e-12 * max(1.0, float(np.abs(ob.b).max()))))
        where = f"inside obstacles[{i}]" if interior else f"on the boundary of obstacles[{i}]"
        closed = "" if interior else " (obstacles are closed: touching is a collision)"
        raise _err("plan", f"starts {where} at {np.round(pos[0], 6).tolist()}{closed}")
    outside = np.flatnonzero(~environment.in_workspace(pos))
    if outside.size:
        t = int(outside[0])
        raise _err("plan", f"leaves the workspace at step {t} ({np.round(pos[t], 6).tolist()})")
    section = MODELS[kind].section
    model = _wrap(section, ModelSpec, kind, parameters)
    system = _wrap(section, model.system, plan)
    m = system.B.shape[2]
    if "controls" in data["plan"] and plan.controls.shape[1] != m:
        raise _err("plan.controls", f"rows have {plan.controls.shape[1]} columns but the model has {m} inputs")
    ctl = _mapping(data.get("controller", DEFAULTS["controller"]), "controller", {"Q", "R"})
    Q = _matrix_or_scalar(ctl.get("Q", DEFAULTS["controller"]["Q"]), "controller.Q", n)
    R = _matrix_or_scalar(ctl.get("R", DEFAULTS["controller"]["R"]), "controller.R", m)
    mc = _mapping(data.get("monte_carlo", DEFAULTS["monte_carlo"]), "monte_carlo", {"samples", "seed"})
    samples = _integer(mc.get("samples", DEFAULTS["monte_carlo"]["samples"]), "monte_carlo.samples", 0, "a non-negative integer")
    seed = mc.get("seed", DEFAULTS["monte_carlo"]["seed"])
    if seed is not None:
        seed = _integer(seed, "monte_carlo.seed", 0, "a non-negative integer")
    time_ = data.get("time", "discrete")
    if time_ not in TIMES:
        raise _err("time", f"expected one of {', '.join(TIMES)}, got {time_!r}")
    scenario = Scenario(
        environment=environment,
        plan=plan,
        execution=Execution(model, Q, R),
        warnings=_warnings(environment, pos),
        monte_carlo=MonteCarloSettings(samples=samples, seed=seed),
        name=str(data.get("name", source)),
        data=data,
        time=time_,
    )
    scenario.__dict__["system"] = system  # built above, checked: keep it
    _wrap("controller", lambda: scenario.tracker)
    return scenario


MAX_STEPS = 100_000  # default plan.max_steps: the largest plan read without asking


def _ranges(idx) -> str:
    """'3-5, 9' for the sorted integers [3, 4, 5, 9]."""
    out, start = [], None
    for a, b in zip(idx, list(idx[1:]) + [None]):
        start = a if start is None else start
        if b != a + 1:
            out.append(str(start) if start == a else f"{start}-{a}")
            start = None
    return ", ".join(out)


def _warnings(environment: Environment, pos: np.ndarray) -> tuple:
    """Obstacles that cannot meet the workspace, and obstacles the planned
    path itself runs through (its positions or the segments between them)."""
    out = []
    ws = environment.workspace
    for i, ob in enumerate(environment.obstacles):
        # disjoint convex sets: one facet of either separates them
        apart = any(np.all(ob.vertices @ a < b) for a, b in zip(ws.A, ws.b)) or any(
            np.all(ws.vertices @ a < b) for a, b in zip(ob.A, ob.b)
        )
        if apart:
            out.append(f"obstacles[{i}]: lies outside the workspace (the robot can reach it only by leaving the workspace)")
    for i, ob in enumerate(environment.obstacles):
        inside = ob.contains(pos)
        # segments that meet the obstacle between two planned positions outside it
        cut = np.flatnonzero(ob.meets_segments(pos[:-1], pos[1:]) & ~inside[:-1] & ~inside[1:])
        where = []
        if inside.any():
            where.append(f"at steps {_ranges(np.flatnonzero(inside).tolist())}")
        if cut.size:
            where.append("between steps " + ", ".join(f"{t} and {t + 1}" for t in cut[:5]) + (", ..." if cut.size > 5 else ""))
        if where:
            out.append(f"plan: passes through obstacles[{i}] ({'; '.join(where)}): the plan itself, not the noise, carries this risk")
    return tuple(out)


def _plan(p, n: int, dim: int, general: bool) -> Plan:
    _mapping(p, "plan", {"waypoints", "step", "steps", "states", "controls", "max_steps"})
    limit = _integer(p.get("max_steps", MAX_STEPS), "plan.max_steps", 1, "a positive integer")
    raise_it = "(raise it with plan.max_steps)"
    if ("waypoints" in p) == ("states" in p):
        raise _err("plan", "give exactly one of waypoints or states")
    if "states" in p:
        for k in ("step", "steps"):
            if k in p:
                raise _err(f"plan.{k}", "only with waypoints")
        states = _numbers(p["states"], "plan.states", ndim=2)
        if states.shape[0] - 1 > limit:
            raise _err("plan.states", f"{states.shape[0] - 1} steps is more than the limit of {limit} {raise_it}")
        if states.shape[1] != n:
            raise _err("plan.states", f"rows have {states.shape[1]} coordinates but the state has {n}")
        if states.shape[0] < 2:
            raise _err("plan.states", f"a plan needs at least two states, got {states.shape[0]}")
        if "controls" in p:
            controls = _numbers(p["controls"], "plan.controls", ndim=2)
            return _wrap("plan", Plan, states, controls)
        if general:
            return _wrap("plan", Plan, states, np.zeros((states.shape[0] - 1, 0)))
        return _wrap("plan", Plan.from_states, states)
    if "controls" in p:
        raise _err("plan.controls", "only with states")
    if general and n != dim:
        raise _err("plan.waypoints", "waypoints are positions: give plan.states for a system whose state is not its position")
    pts = _numbers(p["waypoints"], "plan.waypoints", ndim=2)
    if pts.shape[1] != dim:
        raise _err("plan.waypoints", f"points have {pts.shape[1]} coordinates but the workspace has {dim}")
    if "step" in p and "steps" in p:
        raise _err("plan", "give only one of step or steps")
    if "steps" in p:
        steps = _integer(p["steps"], "plan.steps", 1, "a positive integer")
        if steps > limit:
            raise _err("plan.steps", f"{steps} steps is more than the limit of {limit} {raise_it}")
        return _strip_plan(lambda: Plan.from_waypoints(pts, steps=steps), "plan.steps")
    step = _number(p.get("step", 0.02))
    if step is None:
        raise _err("plan.step", f"expected a positive number, got {p.get('step')!r}")
    if step > 0 and np.isfinite(step):
        # estimate the work before allocating it: ceil(length / step) steps
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        count = math.ceil(length / step - 1e-9) if length > 0 else 1
        if count > limit:
            raise _err("plan.step", f"{step:g} gives {count} steps, more than the limit of {limit} {raise_it}")
    return _strip_plan(lambda: Plan.from_waypoints(pts, step=float(step)), "plan.step")


def _strip_plan(f, path: str) -> Plan:
    try:
        return f()
    except ValueError as e:
        head, sep, tail = str(e).partition(": ")
        if head == "waypoints":
            raise _err("plan.waypoints", tail) from None
        raise _err(path, tail if sep and head in {"step", "steps"} else str(e)) from None


def _general_system(s) -> dict:
    _mapping(s, "system", {"A", "B", "C", "W", "V", "position"}, {"A", "B", "W", "V", "position"})
    A = _numbers(s["A"], "system.A", ndim=2)
    if A.shape[0] != A.shape[1]:
        raise _err("system.A", f"must be square, got shape {A.shape}")
    n = A.shape[0]
    B = _numbers(s["B"], "system.B", ndim=2)
    if B.shape[0] != n:
        raise _err("system.B", f"expected {n} rows, got shape {B.shape}")
    C = _numbers(s["C"], "system.C", ndim=2) if "C" in s else np.eye(n)
    if C.shape[1] != n:
        raise _err("system.C", f"expected {n} columns, got shape {C.shape}")
    W = _matrix_or_scalar(s["W"], "system.W", n)
    V = _matrix_or_scalar(s["V"], "system.V", C.shape[0])
    position = _numbers(s["position"], "system.position", ndim=2)
    if position.shape[1] != n:
        raise _err("system.position", f"expected {n} columns, got shape {position.shape}")
    return dict(A=A, B=B, C=C, W=W, V=V, position=position)


def _check_unique_keys(node, path: str = "") -> None:
    """Refuse a mapping that gives a key twice (YAML keeps the last, silently)."""
    if isinstance(node, yaml.MappingNode):
        seen: dict = {}
        for key, value in node.value:
            k = key.value if isinstance(key, yaml.ScalarNode) else str(key)
            sub = f"{path}.{k}" if path else str(k)
            line = key.start_mark.line + 1
            if k in seen:
                raise ScenarioError(f"{sub}: given twice (at lines {seen[k]} and {line}); YAML would keep only the last")
            seen[k] = line
            _check_unique_keys(value, sub)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _check_unique_keys(item, f"{path}[{i}]")


def read_scenario(text: str, source: str = "") -> Scenario:
    """Validate a scenario given as YAML text.

    Raises
    ------
    ScenarioError
        For malformed YAML (with its line and column), a key given twice, and
        any invalid key, naming it.
    """
    label = f"{source}: " if source else ""
    try:
        _check_unique_keys(yaml.compose(text, Loader=yaml.SafeLoader))
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or "invalid YAML"
        raise ScenarioError(f"{label}malformed YAML{where}: {problem}") from None
    return parse_scenario(data, source=Path(source).stem if source else "")


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        A YAML file (the format of ``docs/design.md``, "Scenario files"),
        ``"-"`` for standard input, or the name of a bundled scenario
        (:func:`bundled_scenarios`) when no such file exists.

    Raises
    ------
    ScenarioError
        For an unreadable or malformed file and for any invalid key, naming it.
    """
    return read_scenario(*scenario_text(path))


def scenario_text(path) -> tuple[str, str]:
    """The text of a scenario (what :func:`load_scenario` reads) and its
    source name, without parsing it: what a batch ships to its workers,
    which then need no access to the files.

    Parameters
    ----------
    path : str or Path
        As for :func:`load_scenario`.

    Returns
    -------
    (text, source) : tuple of str
        ``source`` is ``"stdin"`` or the file's path.

    Raises
    ------
    ScenarioError
        For a missing, unreadable or undecodable file, naming it.
    """
    if str(path) == "-":
        import sys

        return sys.stdin.read(), "stdin"
    p = Path(path)
    if not p.exists() and str(path) in bundled_scenarios():
        p = bundled_path(str(path))
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a scenario file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{p}: cannot read ({e.__class__.__name__})") from None
    return text, str(p)


_DATA = Path(__file__).resolve().parent / "data"


def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (the demo and the examples)."""
    return sorted(p.stem for p in _DATA.glob("*.yaml"))


def bundled_scenario(name: str = "demo") -> Scenario:
    """One of the scenarios shipped with the package (:func:`bundled_scenarios`)."""
    return load_scenario(bundled_path(name))


def bundled_path(name: str = "demo") -> Path:
    """Path of a bundled scenario file."""
    path = _DATA / f"{name}.yaml"
    if not path.exists():
        raise ScenarioError(f"{name}: no bundled scenario of that name (known: {', '.join(bundled_scenarios())})")
    return path


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def write_atomic(path, write) -> Path:
    """Write a file atomically: ``write(tmp_path)`` fills a temporary file
    beside ``path``, which is then renamed into place, so that a reader (or
    a run killed mid-write) never sees a half-written file.

    The file gets the permissions of a newly created file (0666 minus the
    umask); the folder must exist.

    Returns the path written.
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise OSError(f"{path}: no such directory {str(path.parent)!r}")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def save_scenario(data: dict, path) -> Path:
    """Validate ``data`` and write it as YAML atomically (nothing half-written).

    Returns the path written.
    """
    data = _plain(data)
    parse_scenario(data)

    def write(tmp):
        with open(tmp, "w") as f:
            yaml.safe_dump(data, f, sort_keys=False, default_flow_style=None)

    return write_atomic(path, write)
