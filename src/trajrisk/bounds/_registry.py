"""The registry of bounds: each bound is one registered pure function of the event probabilities."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable, Literal

if TYPE_CHECKING:  # bounds only read the dataclass's fields
    from trajrisk.events import EventProbabilities

__all__ = ["Bound", "BOUNDS", "register", "pairs_needed", "available_bounds", "compute_bounds", "is_certified"]

Pairs = Literal["none", "consecutive", "all"]  # as trajrisk.events.Pairs
Kind = Literal["upper", "lower"]
Needs = Literal["p", "consecutive", "all"]

_NEEDS_ORDER = {"p": 0, "consecutive": 1, "all": 2}
_PAIRS_OF_NEEDS: dict[str, Pairs] = {"p": "none", "consecutive": "consecutive", "all": "all"}
_NEEDS_OF_PAIRS = {"none": "p", "consecutive": "consecutive", "all": "all"}


@dataclass(frozen=True)
class Bound:
    """A registered bound on the probability of the union.

    Attributes
    ----------
    name : str
    kind : {'upper', 'lower'}
    needs : {'p', 'consecutive', 'all'}
        The pair probabilities it reads: none, p_{t,t+1} only, or every p_st.
    func : callable(EventProbabilities) -> float
    reference : str
    """

    name: str
    kind: Kind
    needs: Needs
    func: Callable[["EventProbabilities"], float]
    reference: str = ""

    def __call__(self, events: "EventProbabilities") -> float:
        return self.func(events)


BOUNDS: dict[str, Bound] = {}


def register(name: str, kind: Kind, needs: Needs, reference: str = "", *, overwrite: bool = False):
    """Decorator registering ``func(events) -> float`` as ``BOUNDS[name]``.

    A registered bound must stay valid under the numerical error of its
    inputs: evaluate it at the safe ends of their intervals
    (:mod:`trajrisk.bounds.safe`).

    Parameters
    ----------
    name : str
    kind : {'upper', 'lower'}
    needs : {'p', 'consecutive', 'all'}
    reference : str
        Where the inequality comes from.
    overwrite : bool
        Replace a bound already registered under ``name`` (refused otherwise).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"name: expected a non-empty string, got {name!r}")
    if kind not in ("upper", "lower"):
        raise ValueError(f"kind: expected 'upper' or 'lower', got {kind!r}")
    if needs not in _NEEDS_ORDER:
        raise ValueError(f"needs: expected 'p', 'consecutive' or 'all', got {needs!r}")
    if name in BOUNDS and not overwrite:
        raise ValueError(f"name: a bound {name!r} is already registered (pass overwrite=True to replace it)")

    def deco(func):
        BOUNDS[name] = Bound(name=name, kind=kind, needs=needs, func=func, reference=reference)
        return func

    return deco


def _bound(name: str) -> Bound:
    if name not in BOUNDS:
        raise KeyError(f"unknown bound {name!r}; known: {', '.join(BOUNDS)}")
    return BOUNDS[name]


def pairs_needed(names: Iterable[str] | None = None) -> Pairs:
    """Which pair probabilities the bounds ``names`` need, as the ``pairs``
    argument of :func:`trajrisk.events.event_probabilities`.

    Parameters
    ----------
    names : iterable of str, optional
        Registered bound names; all of :data:`BOUNDS` if None.

    Returns
    -------
    {'none', 'consecutive', 'all'}
    """
    names = list(BOUNDS) if names is None else list(names)
    level = max((_NEEDS_ORDER[_bound(n).needs] for n in names), default=0)
    needs = {v: k for k, v in _NEEDS_ORDER.items()}[level]
    return _PAIRS_OF_NEEDS[needs]


def available_bounds(events: "EventProbabilities") -> list[str]:
    """Names of the registered bounds computable from ``events``."""
    level = _NEEDS_ORDER[_NEEDS_OF_PAIRS[events.pairs]]
    return [n for n, b in BOUNDS.items() if _NEEDS_ORDER[b.needs] <= level]


def is_certified(name: str, events: "EventProbabilities") -> bool:
    """Whether bound ``name`` evaluated on ``events`` is proven: every error
    bound of the inputs it reads is proven, none estimated."""
    needs = _bound(name).needs
    if needs == "p":
        return bool(events.certified_p)
    pairs = events.certified_pairs
    if needs == "consecutive" and events.certified_consecutive is not None:
        pairs = events.certified_consecutive
    return bool(events.certified_p and pairs)


def compute_bounds(events: "EventProbabilities", names: Iterable[str] | None = None) -> dict[str, float]:
    """Evaluate bounds on P(union_t E_t).

    Parameters
    ----------
    events : EventProbabilities
    names : iterable of str, optional
        Bounds to evaluate; by default every registered bound that ``events``
        has the pair probabilities for.

    Returns
    -------
    dict of str to float
        Bound name to value in [0, 1], in the order of ``names``.

    Raises
    ------
    KeyError
        For an unknown name.
    ValueError
        When a requested bound needs pair probabilities ``events`` lacks.
    """
    names = available_bounds(events) if names is None else list(names)
    return {name: _bound(name)(events) for name in names}
