"""The result of a stochastic estimator, and binomial confidence intervals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import betaincinv, ndtri

__all__ = ["Estimate", "wilson_interval", "clopper_pearson_interval"]


@dataclass(frozen=True)
class Estimate:
    """A stochastic estimate of P(union_t E_t).

    Attributes
    ----------
    value : float
        The point estimate.
    ci95 : tuple of float
        A 95 % confidence interval (low, high), within [0, 1].
    samples : int
        Number of trajectories simulated.
    hits : int
        Trajectories that collided (for importance sampling: samples with a
        non-zero weight).
    seconds : float
        Wall time.
    std_error : float
        Estimated standard error of ``value``.
    method : str
        ``'monte_carlo'`` or the name of the estimator.
    """

    value: float
    ci95: tuple[float, float]
    samples: int
    hits: int
    seconds: float
    std_error: float
    method: str = "monte_carlo"

    def to_dict(self) -> dict:
        """Plain-JSON form."""
        return {
            "value": self.value,
            "ci95": [self.ci95[0], self.ci95[1]],
            "samples": self.samples,
            "hits": self.hits,
            "seconds": self.seconds,
            "std_error": self.std_error,
            "method": self.method,
        }


def wilson_interval(hits, n, level: float = 0.95):
    """Wilson score interval for a binomial proportion (Wilson 1927).

    Parameters
    ----------
    hits : int or ndarray of int
    n : int or ndarray of int
        Number of trials (> 0).
    level : float
        Confidence level.

    Returns
    -------
    low, high : float or ndarray
        Same shape as the broadcast of ``hits`` and ``n``.
    """
    k = np.asarray(hits, float)
    n = np.asarray(n, float)
    z = float(ndtri(0.5 + level / 2))
    ph = k / n
    z2n = z * z / n
    denom = 1.0 + z2n
    center = (ph + z2n / 2) / denom
    half = z / denom * np.sqrt(ph * (1 - ph) / n + z2n / (4 * n))
    low = np.where(k <= 0, 0.0, np.clip(center - half, 0.0, 1.0))
    high = np.where(k >= n, 1.0, np.clip(center + half, 0.0, 1.0))
    if low.ndim == 0:
        return float(low), float(high)
    return low, high


def clopper_pearson_interval(hits, n, level: float = 0.95):
    """Exact (conservative) Clopper-Pearson interval (Clopper and Pearson 1934).

    Parameters
    ----------
    hits : int or ndarray of int
    n : int or ndarray of int
    level : float

    Returns
    -------
    low, high : float or ndarray
    """
    k = np.asarray(hits, float)
    n = np.asarray(n, float)
    a = (1 - level) / 2
    with np.errstate(invalid="ignore"):
        # beta quantiles by the inverse regularized incomplete beta function
        # (scipy.stats.beta.ppf computes the same; scipy.stats costs 0.3 s to import)
        low = np.where(k <= 0, 0.0, betaincinv(k, n - k + 1, a))
        high = np.where(k >= n, 1.0, betaincinv(k + 1, n - k, 1 - a))
    if low.ndim == 0:
        return float(low), float(high)
    return low, high
