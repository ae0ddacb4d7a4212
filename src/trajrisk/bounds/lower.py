"""Lower bounds on P(union_t E_t) from p_t and p_st.

The paper's (Frechet, Bonferroni, Dawson-Sankoff; Sec. II) and two beyond
it: de Caen (1997) and Kuai-Alajaji-Takahara (2000), which is never below
de Caen's; both use all p_st and are often well above Dawson-Sankoff.
Each bound is evaluated at the safe ends of its inputs
(:mod:`trajrisk.bounds.safe`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._registry import register
from .safe import clip01, p_lower, require_all, rows_upper, s2_upper

if TYPE_CHECKING:
    from trajrisk.events import EventProbabilities

__all__ = ["frechet", "bonferroni", "dawson_sankoff", "de_caen", "kuai_alajaji_takahara"]


@register("frechet", "lower", "p", "Frechet; paper Sec. II")
def frechet(events: EventProbabilities) -> float:
    """Fréchet's bound ``max_t p_t``, evaluated at ``p - p_err``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p``, ``p_err`` : ndarray, shape (T+1,).
    """
    return clip01(p_lower(events).max(initial=0.0))


@register("bonferroni", "lower", "all", "Bonferroni second order; Prekopa (1988); paper eq. (Bonferroni)")
def bonferroni(events: EventProbabilities) -> float:
    """Bonferroni's second-order bound ``max(0, S1 - S2)``.

    Parameters
    ----------
    events : EventProbabilities
        Uses ``p`` (T+1,), ``p_pair`` : ndarray, shape (T+1, T+1), and errors.
    """
    require_all(events, "bonferroni")
    return clip01(p_lower(events).sum() - s2_upper(events))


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
    return clip01(vals.max())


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
    require_all(events, "dawson_sankoff")
    return _dawson_sankoff_value(float(p_lower(events).sum()), s2_upper(events))


def _conditional_counts(events: EventProbabilities):
    """Safe ``p_lo`` (T+1,) and ``alpha_i = p_lo_i + sum_{j != i} pst_hi_ij``
    (T+1,) = P(E_i) E[number of events | E_i] at the safe ends."""
    p = p_lower(events)
    return p, p + rows_upper(events)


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
    require_all(events, "de_caen")
    p, alpha = _conditional_counts(events)
    pos = p > 0
    return clip01(np.sum(p[pos] * (p[pos] / alpha[pos])))  # no underflow of p**2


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
    require_all(events, "kuai_alajaji_takahara")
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
    return clip01(terms.sum())
