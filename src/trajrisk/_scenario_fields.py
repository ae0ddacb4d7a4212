"""Reading one key of a scenario mapping: numbers, integers, mappings, with
the key path in every error (``obstacles[2].vertices: not convex``)."""

from __future__ import annotations

import re

import numpy as np

__all__ = ["ScenarioError"]


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message starts with the key path."""


def _err(path: str, msg: str) -> ScenarioError:
    return ScenarioError(f"{path}: {msg}" if path else msg)


def _mapping(x, path: str, allowed: set[str], required: set[str] = frozenset()) -> dict:
    if not isinstance(x, dict):
        raise _err(path, f"expected a mapping, got {_typename(x)}")
    for k in x:
        if not isinstance(k, str) or k not in allowed:
            raise _err(f"{path}.{k}" if path else str(k), f"unknown key (expected one of {', '.join(sorted(allowed))})")
    for k in sorted(required):
        if k not in x:
            raise _err(f"{path}.{k}" if path else k, "missing")
    return x


def _typename(x) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", type(None): "nothing"}.get(type(x), type(x).__name__)


# A float literal: YAML 1.1 reads 1e-3 or 2E5 (no dot, or no sign in the
# exponent) as a string, which a user means as a number.
_FLOAT = re.compile(r"[-+]?(\d[\d_]*(\.\d*)?|\.\d+)([eE][-+]?\d+)?")


def _number(v):
    """A number from a YAML scalar: int or float (not bool), or a string that
    is a float literal; None otherwise."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return v
    if isinstance(v, str) and _FLOAT.fullmatch(v.strip()):
        return float(v.strip().replace("_", ""))
    return None


def _numbers(x, path: str, ndim: int | None = None, shape: tuple | None = None) -> np.ndarray:
    """Nested lists of numbers (not bools; strings only if float literals) as a finite float array."""

    def conv(v):
        if isinstance(v, list):
            return [conv(u) for u in v]
        num = _number(v)
        if num is None:
            raise ValueError
        return num

    try:
        x = conv(x)
    except ValueError:
        raise _err(path, f"expected numbers, got {_typename(x) if not isinstance(x, list) else 'a list with non-numbers'}") from None
    try:
        arr = np.array(x, dtype=float)
    except ValueError:
        raise _err(path, "rows have different lengths") from None
    if ndim is not None and arr.ndim != ndim:
        what = {0: "a number", 1: "a list of numbers", 2: "a list of rows"}.get(ndim, f"{ndim}-d array")
        raise _err(path, f"expected {what}, got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise _err(path, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise _err(path, "contains NaN or inf")
    return arr


def _matrix_or_scalar(x, path: str, dim: int):
    if _number(x) is not None:
        return float(_numbers(x, path, ndim=0))
    return _numbers(x, path, ndim=2, shape=(dim, dim))


def _integer(x, path: str, minimum: int, what: str):
    """An integer >= minimum from a YAML scalar (an integral float literal such
    as 1e5 counts), else ScenarioError."""
    num = _number(x)
    if num is not None and float(num).is_integer() and num >= minimum:
        return int(num)
    raise _err(path, f"expected {what}, got {x!r}")


def _wrap(path: str, f, *args, **kwargs):
    """Call a model constructor, prefixing its ValueError with the key path."""
    try:
        return f(*args, **kwargs)
    except ScenarioError:
        raise
    except ValueError as e:
        raise _err(path, str(e)) from None


def _strip(path: str, f, *args):
    """Geometry errors start with their own field name ('vertices: ...'): keep
    only the message after it, under the scenario's key path."""
    *pos, name = args
    try:
        return f(*pos, name=name)
    except ValueError as e:
        msg = str(e)
        head, sep, tail = msg.partition(": ")
        if sep and head in {"vertices", "halfspaces", "box", "low", "high", "A", "b"}:
            msg = tail
        raise _err(path, msg) from None
