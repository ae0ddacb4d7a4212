"""Upper and lower bounds on P(union_t E_t) from p_t and p_st.

One pure function per bound, each registered in :data:`BOUNDS` with its kind
('upper' or 'lower') and the pair probabilities it needs ('p': none,
'consecutive': p_{t,t+1} only, 'all': every p_st). Adding a bound is adding
one decorated function.

Notation (paper, Sec. II): n = T + 1 events, S1 = sum_t p_t,
S2 = sum_{s<t} p_st.

Validity under numerical error
------------------------------
Each input value of :class:`~trajrisk.events.EventProbabilities` is only known
to within its error bound. Every bound here is evaluated at the *safe* end of
its inputs' intervals, so that it stays a valid bound for every set of true
values consistent with the inputs:

* upper bounds are increasing in each p_t and decreasing in each p_st; they
  use ``p_hi = min(1, p + p_err)`` and ``pst_lo = max(0, p_st - err)``;
* lower bounds are decreasing in each p_st and increasing in each p_t; they
  use ``p_lo = max(0, p - p_err)`` and
  ``pst_hi = min(1, p_st + err, p_hi_s, p_hi_t)`` (the true p_st never exceeds
  min(p_s, p_t));
* on the super-diagonal, when both ``p_consecutive`` and ``p_pair`` are
  given, the tighter of the two valid intervals' ends is used.

For the bounds that are a maximum over a family of valid inequalities
(Hunter over spanning trees, Dawson-Sankoff over the integer k), each member
of the family is monotone in the inputs, hence valid at the safe inputs, and
so is the best member chosen *at the safe inputs* (which is what we do).
All results are clipped to [0, 1].

Beyond the paper
----------------
Lower: de Caen (1997) and Kuai-Alajaji-Takahara (2000), which is never below
de Caen's; both use all p_st and are often well above Dawson-Sankoff.
Upper: none. Hunter's bound is the best *tree* bound from p_t and p_st
(Hunter 1976; Worsley 1982); the sharpest bound from these numbers is the
value of an exponential-size linear program (Boole's problem, Prekopa 1988),
and the sharper polynomial bounds we know of need third-order terms
(Bukszar and Prekopa 2001, cherry trees), so none is cheap here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable, Literal

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

if TYPE_CHECKING:  # bounds only read the dataclass's fields
    from trajrisk.events import EventProbabilities

Pairs = Literal["none", "consecutive", "all"]  # as trajrisk.events.Pairs

__all__ = [
    "Bound",
    "BOUNDS",
    "register",
    "compute_bounds",
    "pairs_needed",
    "available_bounds",
    "boole",
    "kwerel",
    "kounias",
    "hunter",
    "hunter_chain",
    "frechet",
    "bonferroni",
    "dawson_sankoff",
    "de_caen",
    "kuai_alajaji_takahara",
]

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
        Registry key, e.g. ``'hunter'``.
    kind : {'upper', 'lower'}
    needs : {'p', 'consecutive', 'all'}
        Which pair probabilities the bound reads.
    func : callable
        ``func(events: EventProbabilities) -> float``, pure.
    reference : str
        Where the formula comes from.
    """

    name: str
    kind: Kind
    needs: Needs
    func: Callable[[EventProbabilities], float]
    reference: str = ""

    def __call__(self, events: EventProbabilities) -> float:
        return self.func(events)


BOUNDS: dict[str, Bound] = {}


def register(name: str, kind: Kind, needs: Needs, reference: str = ""):
    """Decorator registering ``func(events) -> float`` as ``BOUNDS[name]``."""
    if kind not in ("upper", "lower"):
        raise ValueError(f"kind: expected 'upper' or 'lower', got {kind!r}")
    if needs not in _NEEDS_ORDER:
        raise ValueError(f"needs: expected 'p', 'consecutive' or 'all', got {needs!r}")

    def deco(func):
        BOUNDS[name] = Bound(name=name, kind=kind, needs=needs, func=func, reference=reference)
        return func

    return deco


# --------------------------------------------------------------------------- safe inputs
def _clip01(x: float) -> float:
    return float(min(1.0, max(0.0, x)))


def _p_hi(ev: EventProbabilities) -> np.ndarray:
    """Upper ends of the p_t intervals, shape (T+1,)."""
    return np.clip(np.asarray(ev.p, float) + np.asarray(ev.p_err, float), 0.0, 1.0)


def _p_lo(ev: EventProbabilities) -> np.ndarray:
    """Lower ends of the p_t intervals, shape (T+1,)."""
    return np.clip(np.asarray(ev.p, float) - np.asarray(ev.p_err, float), 0.0, 1.0)


def _consecutive_given(ev: EventProbabilities) -> bool:
    pc = np.asarray(ev.p_consecutive, float)
    return pc.size == ev.p.shape[0] - 1 and bool(np.all(np.isfinite(pc)))


def _require_all(ev: EventProbabilities, name: str) -> None:
    if ev.p_pair is None:
        raise ValueError(f"{name}: needs all pair probabilities p_st (event_probabilities(..., pairs='all'))")


def _pair_lo(ev: EventProbabilities) -> np.ndarray:
    """Lower ends of the p_st intervals, shape (T+1, T+1), symmetric, zero
    diagonal."""
    P = np.asarray(ev.p_pair, float)
    E = np.zeros_like(P) if ev.p_pair_err is None else np.asarray(ev.p_pair_err, float)
    lo = np.clip(P - E, 0.0, 1.0)
    n = P.shape[0]
    if _consecutive_given(ev):
        i = np.arange(n - 1)
        c = _consecutive_lo(ev, use_pairs=False)
        lo[i, i + 1] = np.maximum(lo[i, i + 1], c)
        lo[i + 1, i] = np.maximum(lo[i + 1, i], c)
    lo = np.maximum(lo, lo.T)  # both triangles are valid lower ends
    np.fill_diagonal(lo, 0.0)
    return lo


def _pair_hi(ev: EventProbabilities) -> np.ndarray:
    """Upper ends of the p_st intervals, shape (T+1, T+1), symmetric, zero
    diagonal; never above min(p_hi_s, p_hi_t)."""
    P = np.asarray(ev.p_pair, float)
    E = np.zeros_like(P) if ev.p_pair_err is None else np.asarray(ev.p_pair_err, float)
    ph = _p_hi(ev)
    hi = np.minimum(np.clip(P + E, 0.0, 1.0), np.minimum(ph[:, None], ph[None, :]))
    n = P.shape[0]
    if _consecutive_given(ev):
        i = np.arange(n - 1)
        c = np.clip(np.asarray(ev.p_consecutive, float) + np.asarray(ev.p_consecutive_err, float), 0.0, 1.0)
        hi[i, i + 1] = np.minimum(hi[i, i + 1], c)
        hi[i + 1, i] = np.minimum(hi[i + 1, i], c)
    hi = np.minimum(hi, hi.T)
    np.fill_diagonal(hi, 0.0)
    return hi


def _consecutive_lo(ev: EventProbabilities, use_pairs: bool = True) -> np.ndarray:
    """Lower ends of p_{t,t+1}, shape (T,), from p_consecutive and, when
    given, the super-diagonal of p_pair (the larger valid end)."""
    n = ev.p.shape[0]
    lo = None
    if _consecutive_given(ev):
        lo = np.clip(np.asarray(ev.p_consecutive, float) - np.asarray(ev.p_consecutive_err, float), 0.0, 1.0)
    if use_pairs and ev.p_pair is not None:
        i = np.arange(n - 1)
        P = np.asarray(ev.p_pair, float)
        E = np.zeros_like(P) if ev.p_pair_err is None else np.asarray(ev.p_pair_err, float)
        from_pairs = np.clip(np.maximum(P[i, i + 1] - E[i, i + 1], P[i + 1, i] - E[i + 1, i]), 0.0, 1.0)
        lo = from_pairs if lo is None else np.maximum(lo, from_pairs)
    if lo is None:
        raise ValueError("hunter_chain: needs the consecutive pair probabilities p_{t,t+1}")
    return lo


def _s2(pairs: np.ndarray) -> float:
    """Sum over s < t of a symmetric matrix with zero diagonal."""
    return float(np.triu(pairs, 1).sum())


# --------------------------------------------------------------------------- upper bounds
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
    return _clip01(_p_hi(events).sum())


@register("kwerel", "upper", "all", "Kwerel (1975); Sathe, Pradhan and Shah (1980); paper eq. (Kwerel)")
def kwerel(events: EventProbabilities) -> float:
    """Kwerel's bound ``min(1, S1 - 2 S2 / (T+1))``, the best upper bound
    given S1 and S2 only.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "kwerel")
    n = events.p.shape[0]
    return _clip01(_p_hi(events).sum() - 2.0 / n * _s2(_pair_lo(events)))


@register("kounias", "upper", "all", "Kounias (1968); paper eq. (Kounias)")
def kounias(events: EventProbabilities) -> float:
    """Kounias' bound ``min(1, S1 - max_s sum_{t != s} p_st)``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "kounias")
    lo = _pair_lo(events)
    return _clip01(_p_hi(events).sum() - lo.sum(axis=1).max(initial=0.0))


def _max_spanning_forest_weight(W: np.ndarray) -> float:
    """Weight of a maximum-weight spanning forest of the graph with weights
    ``W`` (symmetric, >= 0, shape (n, n)); zero entries are absent edges,
    which changes nothing since they would add 0."""
    if W.shape[0] < 2 or not np.any(W > 0):
        return 0.0
    # Pass the edges as a sparse matrix: a *dense* input is masked with
    # np.ma.masked_values (atol 1e-8), which would silently drop every edge
    # lighter than 1e-8, exactly the rare-event regime. Negated positive
    # weights are stored explicitly and stay edges.
    s, t = np.nonzero(np.triu(W, 1) > 0)
    n = W.shape[0]
    graph = coo_matrix((-W[s, t], (s, t)), shape=(n, n)).tocsr()
    tree = minimum_spanning_tree(graph)
    return float(-tree.sum())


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
    _require_all(events, "hunter")
    return _clip01(_p_hi(events).sum() - _max_spanning_forest_weight(_pair_lo(events)))


@register("hunter_chain", "upper", "consecutive", "Hunter (1976) with the chain tree; paper eq. (Hunter, chain)")
def hunter_chain(events: EventProbabilities) -> float:
    """Hunter's bound on the chain tree ``min(1, S1 - sum_t p_{t-1,t})``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_consecutive`` : ndarray, shape (T,), and errors
        (and the super-diagonal of ``p_pair`` when given).
    """
    n = events.p.shape[0]
    c = _consecutive_lo(events) if n > 1 else np.zeros(0)
    return _clip01(_p_hi(events).sum() - c.sum())


# --------------------------------------------------------------------------- lower bounds
@register("frechet", "lower", "p", "Frechet; paper Sec. II")
def frechet(events: EventProbabilities) -> float:
    """Fréchet's bound ``max_t p_t``, evaluated at ``p - p_err``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_err`` : ndarray, shape (T+1,).
    """
    return _clip01(_p_lo(events).max(initial=0.0))


@register("bonferroni", "lower", "all", "Bonferroni second order; Prekopa (1988); paper eq. (Bonferroni)")
def bonferroni(events: EventProbabilities) -> float:
    """Bonferroni's second-order bound ``max(0, S1 - S2)``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "bonferroni")
    return _clip01(_p_lo(events).sum() - _s2(_pair_hi(events)))


def _dawson_sankoff_value(S1: float, S2: float) -> float:
    """max over integers k >= 1 of 2 S1/(k+1) - 2 S2/(k(k+1)).

    Each member is a valid lower bound: for integer nu >= 0,
    (nu - k)(nu - k - 1) >= 0 gives 1{nu >= 1} >= 2 nu/(k+1) -
    nu(nu-1)/(k(k+1)), and E nu = S1, E nu(nu-1)/2 = S2. The maximum is at
    k = floor(2 S2 / S1) + 1; the neighbours are tried too, against rounding.
    """
    if S1 <= 0.0:
        return 0.0
    k0 = np.floor(2.0 * S2 / S1) + 1.0
    ks = np.array([k0 - 1.0, k0, k0 + 1.0])
    ks = ks[ks >= 1.0]
    vals = 2.0 / (ks + 1.0) * S1 - 2.0 / (ks * (ks + 1.0)) * S2
    return _clip01(vals.max())


@register("dawson_sankoff", "lower", "all", "Dawson and Sankoff (1967); Galambos (1977); paper eq. (Dawson-Sankoff)")
def dawson_sankoff(events: EventProbabilities) -> float:
    """Dawson and Sankoff's bound ``2 S1/(k+1) - 2 S2/(k(k+1))`` with
    ``k - 1 = floor(2 S2 / S1)``, the best lower bound given S1 and S2.

    For each fixed k it is increasing in S1 and decreasing in S2, so it is
    evaluated at ``S1`` from ``p - p_err`` and ``S2`` from ``p_st + err``
    with k chosen there.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "dawson_sankoff")
    return _dawson_sankoff_value(float(_p_lo(events).sum()), _s2(_pair_hi(events)))


def _conditional_counts(events: EventProbabilities):
    """Safe ``p_lo`` (T+1,) and ``alpha_i = p_lo_i + sum_{j != i} pst_hi_ij``
    (T+1,) = P(E_i) E[number of events | E_i] at the safe ends."""
    p = _p_lo(events)
    return p, p + _pair_hi(events).sum(axis=1)


@register("de_caen", "lower", "all", "D. de Caen, 'A lower bound on the probability of a union', Discrete Math. 169 (1997) 217-220")
def de_caen(events: EventProbabilities) -> float:
    """De Caen's bound ``sum_i p_i^2 / sum_j p_ij`` (with p_ii = p_i).

    From P(E) = sum_i p_i E[1/nu | E_i] and Jensen, nu = number of events
    occurring. Each term ``x^2 / (x + c)`` is increasing in x = p_i and
    decreasing in c = sum_{j != i} p_ij, so p_lo and pst_hi are used.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "de_caen")
    p, alpha = _conditional_counts(events)
    pos = p > 0
    return _clip01(np.sum(p[pos] * (p[pos] / alpha[pos])))  # no underflow of p**2


@register(
    "kuai_alajaji_takahara",
    "lower",
    "all",
    "H. Kuai, F. Alajaji, G. Takahara, 'A lower bound on the probability of a finite union of events', "
    "Discrete Math. 215 (2000) 147-158",
)
def kuai_alajaji_takahara(events: EventProbabilities) -> float:
    """Kuai-Alajaji-Takahara (KAT) bound, at least as good as de Caen's:

    ``sum_i [theta_i p_i^2 / (alpha_i + (1 - theta_i) p_i)
    + (1 - theta_i) p_i^2 / (alpha_i - theta_i p_i)]``,
    ``alpha_i = sum_j p_ij``, ``theta_i = alpha_i/p_i - floor(alpha_i/p_i)``.

    Equivalently p_i g(m_i) with m_i = alpha_i / p_i = E[nu | E_i] and g the
    piecewise-linear interpolation of 1/x at the integers (the smallest
    E[1/nu] over integer nu >= 1 with mean m), g >= 1/x. Each term is
    increasing in p_i and decreasing in sum_{j != i} p_ij, so p_lo and pst_hi
    are used. Terms with m_i >= 2**52 (where floor is meaningless) fall back
    to de Caen's term, which is smaller and valid.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    _require_all(events, "kuai_alajaji_takahara")
    p, alpha = _conditional_counts(events)
    pos = p > 0
    p, alpha = p[pos], alpha[pos]
    with np.errstate(over="ignore"):
        m = alpha / p
    big = ~(m < 2.0**52)
    m = np.where(big, 1.0, m)
    k = np.floor(m)
    theta = m - k
    terms = p * ((1.0 - theta) / k + theta / (k + 1.0))
    terms = np.where(big, p * (p / alpha), terms)
    return _clip01(terms.sum())


# --------------------------------------------------------------------------- drivers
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
    level = 0
    for name in names:
        if name not in BOUNDS:
            raise KeyError(f"unknown bound {name!r}; known: {', '.join(BOUNDS)}")
        level = max(level, _NEEDS_ORDER[BOUNDS[name].needs])
    needs = {v: k for k, v in _NEEDS_ORDER.items()}[level]
    return _PAIRS_OF_NEEDS[needs]


def available_bounds(events: EventProbabilities) -> list[str]:
    """Names of the registered bounds computable from ``events``."""
    have = "all" if events.p_pair is not None else ("consecutive" if (_consecutive_given(events) or events.p.shape[0] == 1) else "none")
    level = _NEEDS_ORDER[_NEEDS_OF_PAIRS[have]]
    return [n for n, b in BOUNDS.items() if _NEEDS_ORDER[b.needs] <= level]


def compute_bounds(events: EventProbabilities, names: Iterable[str] | None = None) -> dict[str, float]:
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
    out = {}
    for name in names:
        if name not in BOUNDS:
            raise KeyError(f"unknown bound {name!r}; known: {', '.join(BOUNDS)}")
        out[name] = BOUNDS[name](events)
    return out
