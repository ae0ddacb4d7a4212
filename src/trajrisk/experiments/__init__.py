"""The paper's experiments (Patil and Tanaka, Sec. IV and V.A), one module each.

Each module has a frozen ``Config`` (``Config.full(seed)`` is the paper's
size, ``Config.quick(seed)`` a small version for the tests), a pure
``run(config, ...) -> data`` and a separate ``render(data, out_dir)`` that
writes figures and tables through :mod:`trajrisk.plotting` and returns the
paths written.
"""

from __future__ import annotations

import importlib

__all__ = ["EXPERIMENTS", "experiment"]

EXPERIMENTS = {
    "safety-levels": "safety_levels",
    "random-environments": "random_environments",
    "discretization": "discretization",
    "risk-bounded": "risk_bounded",
}


def experiment(name: str):
    """The module of experiment ``name`` (one of :data:`EXPERIMENTS`)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment: unknown name {name!r} (expected one of {', '.join(EXPERIMENTS)})")
    return importlib.import_module(f".{EXPERIMENTS[name]}", __name__)
