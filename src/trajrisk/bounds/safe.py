"""Safe inputs: the ends of the input intervals at which a bound stays valid.

Each value of :class:`~trajrisk.events.EventProbabilities` is only known to
within its error bound. A bound evaluated at the *safe* end of each input's
interval stays a valid bound for every set of true values consistent with
the inputs:

* an upper bound increasing in each p_t and decreasing in each p_st is
  valid at :func:`p_upper` and :func:`pair_lower` (:func:`consecutive_lower`);
* a lower bound decreasing in each p_st and increasing in each p_t is
  valid at :func:`p_lower` and :func:`pair_upper` (:func:`consecutive_upper`);
  the true p_st never exceeds min(p_s, p_t), so the upper ends are capped there;
* on the super-diagonal, when both ``p_consecutive`` and ``p_pair`` are
  given, the tighter of the two valid intervals' ends is used.

For a bound that is a maximum over a family of valid inequalities (Hunter
over spanning trees, Dawson-Sankoff over the integer k), each member is
monotone in the inputs, hence valid at the safe inputs, and so is the best
member chosen at the safe inputs. A user-registered bound
(:func:`trajrisk.bounds.register`) that reads its inputs through these
helpers inherits this validity.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..pair_summary import max_spanning_tree_weight

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = [
    "p_upper",
    "p_lower",
    "pair_lower",
    "pair_upper",
    "consecutive_lower",
    "consecutive_upper",
    "s2_lower",
    "s2_upper",
    "rows_lower",
    "rows_upper",
    "tree_lower",
    "require_all",
    "clip01",
    "s2",
]


def clip01(x: float) -> float:
    """``x`` clipped to [0, 1], as a float."""
    return float(min(1.0, max(0.0, x)))


def p_upper(ev: "EventProbabilities") -> np.ndarray:
    """Upper ends of the p_t intervals, shape (T+1,)."""
    return np.clip(ev.p + ev.p_err, 0.0, 1.0)


def p_lower(ev: "EventProbabilities") -> np.ndarray:
    """Lower ends of the p_t intervals, shape (T+1,)."""
    return np.clip(ev.p - ev.p_err, 0.0, 1.0)


def require_all(ev: "EventProbabilities", name: str) -> None:
    """Raise ValueError naming bound ``name`` unless every p_st is given
    (as matrices, or as the summary of a long plan)."""
    if ev.p_pair is None and ev.pair_summary is None:
        raise ValueError(f"{name}: needs all pair probabilities p_st (event_probabilities(..., pairs='all'))")


def _dense(ev: "EventProbabilities", name: str) -> None:
    require_all(ev, name)
    if ev.p_pair is None:
        raise ValueError(f"{name}: a plan of {ev.steps} positions keeps only the summaries of its pairs "
                         "(EventProbabilities.pair_summary); use s2_lower, rows_lower, tree_lower and their upper twins")


def _require_consecutive(ev: "EventProbabilities", name: str) -> None:
    if ev.pairs == "none":
        raise ValueError(f"{name}: needs the consecutive pair probabilities p_{{t,t+1}}")


def _given_consecutive(ev: "EventProbabilities"):
    """(lo, hi) of p_{t,t+1} from ``p_consecutive`` alone, or the trivial
    [0, 1] where it was not computed."""
    c, ce = ev.p_consecutive, ev.p_consecutive_err
    if np.all(np.isfinite(c)):
        return np.clip(c - ce, 0.0, 1.0), np.clip(c + ce, 0.0, 1.0)
    return np.zeros(c.shape), np.ones(c.shape)


def consecutive_lower(ev: "EventProbabilities", name: str = "bound") -> np.ndarray:
    """Lower ends of p_{t,t+1}, shape (T,): the larger of the valid ends of
    ``p_consecutive`` and of the super-diagonal of ``p_pair`` (when given)."""
    _require_consecutive(ev, name)
    lo, _ = _given_consecutive(ev)
    if ev.p_pair is not None:
        i = np.arange(ev.steps - 1)
        P, E = ev.p_pair, ev.p_pair_err
        lo = np.maximum(lo, np.clip(np.maximum(P[i, i + 1] - E[i, i + 1], P[i + 1, i] - E[i + 1, i]), 0.0, 1.0))
    return lo


def consecutive_upper(ev: "EventProbabilities", name: str = "bound") -> np.ndarray:
    """Upper ends of p_{t,t+1}, shape (T,), never above min(p_upper_t, p_upper_{t+1})."""
    _require_consecutive(ev, name)
    _, hi = _given_consecutive(ev)
    if ev.p_pair is not None:
        i = np.arange(ev.steps - 1)
        P, E = ev.p_pair, ev.p_pair_err
        hi = np.minimum(hi, np.minimum(P[i, i + 1] + E[i, i + 1], P[i + 1, i] + E[i + 1, i]))
    ph = p_upper(ev)
    return np.minimum(hi, np.minimum(ph[:-1], ph[1:]))


def pair_lower(ev: "EventProbabilities") -> np.ndarray:
    """Lower ends of the p_st intervals, shape (T+1, T+1), symmetric, zero diagonal."""
    _dense(ev, "pair_lower")
    lo = np.clip(ev.p_pair - ev.p_pair_err, 0.0, 1.0)
    i = np.arange(ev.steps - 1)
    c, _ = _given_consecutive(ev)
    lo[i, i + 1] = np.maximum(lo[i, i + 1], c)
    lo[i + 1, i] = np.maximum(lo[i + 1, i], c)
    lo = np.maximum(lo, lo.T)  # both triangles are valid lower ends
    np.fill_diagonal(lo, 0.0)
    return lo


def pair_upper(ev: "EventProbabilities") -> np.ndarray:
    """Upper ends of the p_st intervals, shape (T+1, T+1), symmetric, zero
    diagonal; never above min(p_upper_s, p_upper_t)."""
    _dense(ev, "pair_upper")
    ph = p_upper(ev)
    hi = np.minimum(np.clip(ev.p_pair + ev.p_pair_err, 0.0, 1.0), np.minimum(ph[:, None], ph[None, :]))
    i = np.arange(ev.steps - 1)
    _, c = _given_consecutive(ev)
    hi[i, i + 1] = np.minimum(hi[i, i + 1], c)
    hi[i + 1, i] = np.minimum(hi[i + 1, i], c)
    hi = np.minimum(hi, hi.T)
    np.fill_diagonal(hi, 0.0)
    return hi


def s2(pairs: np.ndarray) -> float:
    """S2 = sum over s < t of a symmetric matrix with zero diagonal."""
    return float(np.triu(pairs, 1).sum())


# The sums the all-pairs bounds read, from the matrices or from the summary of
# a long plan (trajrisk.pair_summary): the same values either way.
def s2_lower(ev: "EventProbabilities") -> float:
    """S2 = sum over s < t of the lower ends of p_st."""
    require_all(ev, "s2_lower")
    return ev.pair_summary.s2_lower if ev.p_pair is None else s2(pair_lower(ev))


def s2_upper(ev: "EventProbabilities") -> float:
    """S2 = sum over s < t of the upper ends of p_st."""
    require_all(ev, "s2_upper")
    return ev.pair_summary.s2_upper if ev.p_pair is None else s2(pair_upper(ev))


def rows_lower(ev: "EventProbabilities") -> np.ndarray:
    """Per step s, the sum over t != s of the lower ends of p_st, shape (T+1,)."""
    require_all(ev, "rows_lower")
    return ev.pair_summary.row_lower if ev.p_pair is None else pair_lower(ev).sum(axis=1)


def rows_upper(ev: "EventProbabilities") -> np.ndarray:
    """Per step s, the sum over t != s of the upper ends of p_st, shape (T+1,)."""
    require_all(ev, "rows_upper")
    return ev.pair_summary.row_upper if ev.p_pair is None else pair_upper(ev).sum(axis=1)


def tree_lower(ev: "EventProbabilities") -> float:
    """The weight, at the lower ends of p_st, of a maximum spanning tree of
    the steps (of the summary's candidate pairs for a long plan)."""
    require_all(ev, "tree_lower")
    if ev.p_pair is None:
        return ev.pair_summary.tree_lower
    W = pair_lower(ev)
    s, t = np.nonzero(np.triu(W, 1) > 0)
    return max_spanning_tree_weight(W.shape[0], s, t, W[s, t])
