"""Upper bounds on P(union_t E_t) from p_t and p_st (paper, Sec. II).

Notation: n = T + 1 events, S1 = sum_t p_t, S2 = sum_{s<t} p_st. Each bound
is evaluated at the safe ends of its inputs (:mod:`trajrisk.bounds.safe`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING


from ._registry import register
from .safe import clip01, consecutive_lower, p_upper, require_all, rows_lower, s2_lower, tree_lower

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["boole", "kwerel", "kounias", "hunter", "hunter_chain"]


@register("boole", "upper", "p", "Boole's inequality; paper Sec. II, Bonferroni's first-order bound")
def boole(events: EventProbabilities) -> float:
    """Boole's bound ``min(1, S1)``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_err`` : ndarray, shape (T+1,).

    Returns
    -------
    float
        Evaluated at ``p + p_err``.
    """
    return clip01(p_upper(events).sum())


@register("kwerel", "upper", "all", "Kwerel (1975); Sathe, Pradhan and Shah (1980); paper eq. (Kwerel)")
def kwerel(events: EventProbabilities) -> float:
    """Kwerel's bound ``min(1, S1 - 2 S2 / (T+1))``, the best upper bound
    given S1 and S2 only.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    require_all(events, "kwerel")
    n = events.p.shape[0]
    return clip01(p_upper(events).sum() - 2.0 / n * s2_lower(events))


@register("kounias", "upper", "all", "Kounias (1968); paper eq. (Kounias)")
def kounias(events: EventProbabilities) -> float:
    """Kounias' bound ``min(1, S1 - max_s sum_{t != s} p_st)``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    require_all(events, "kounias")
    return clip01(p_upper(events).sum() - rows_lower(events).max(initial=0.0))


@register("hunter", "upper", "all", "Hunter (1976), Worsley (1982); paper eq. (Hunter, tight)")
def hunter(events: EventProbabilities) -> float:
    """Hunter's bound ``min(1, S1 - max_tau sum_{(s,t) in tau} p_st)`` over
    spanning trees tau (Kruskal on negated weights).

    Any acyclic edge set gives a valid bound, so the tree is chosen to be
    optimal for the safe (lower) pair values it is evaluated at; zero-weight
    edges are absent in ``scipy.sparse.csgraph`` and the tree may be a forest,
    which has the same weight.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    require_all(events, "hunter")
    return clip01(p_upper(events).sum() - tree_lower(events))


@register("hunter_chain", "upper", "consecutive", "Hunter (1976) with the chain tree; paper eq. (Hunter, chain)")
def hunter_chain(events: EventProbabilities) -> float:
    """Hunter's bound on the chain tree ``min(1, S1 - sum_t p_{t-1,t})``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_consecutive`` : ndarray, shape (T,), and errors
        (and the super-diagonal of ``p_pair`` when given).
    """
    return clip01(p_upper(events).sum() - consecutive_lower(events, "hunter_chain").sum())
