"""Screening and the error budget: what need not be computed, and who gets which share of ``tol``.

Every bound of :mod:`trajrisk.bounds` stays valid whatever the error of its
inputs, as long as each input's error is bounded. So work that cannot
matter at the requested accuracy is skipped, and what it could have
contributed is counted in the error instead. The rules, all rigorous:

* **Obstacle masses** p_{t,l} whose upper bound (one edge line separating
  the polygon from the mean) is at most ``FLOOR`` times ``tol`` are not
  integrated: value and error are both half the bound.
* **Step pairs**: p_st <= min(p_s, p_t); a pair whose bound (from p + err)
  is at most ``PAIR_SHARE`` of ``tol`` is skipped (value 0, error the bound).
* **Obstacle pairs** of a live step pair: p_{st,lm} <= min(p_{s,l}, p_{t,m});
  the smallest such bounds are skipped, in increasing order, while their
  sum stays within ``PAIR_SHARE`` of ``tol`` (:func:`greedy_skip`).
* **Separated obstacles** at consecutive steps: for disjoint obstacles l
  != m a facet normal n puts P_l in {n.x >= a} and P_m in {n.x <= c}
  (:attr:`~trajrisk.geometry.Environment.separating_axes`), so
  p_{st,lm} <= P(n.x_s >= a, n.x_t <= c), a bivariate normal probability
  (:func:`separation_bounds`); a live obstacle
  pair whose smallest such bound is within its equal part of ``SEP_SHARE``
  of ``tol`` is skipped (value 0, error the bound). On the demo with its
  noise tripled this skips 146 of the 262 obstacle pairs the consecutive
  pairs leave to the kernels, all of them below 1e-12.
* **Kernel tolerance**: the ``n`` live obstacle pairs of a step pair are
  each asked for an absolute error of ``KERNEL_SHARE * tol / n``.

So every p_st is within its error, and its error is at most ``tol`` (the
shares add up to 0.95) unless a kernel could not meet its share. Inside the
kernels the same greedy rule skips edge pairs and quadrature nodes whose
contribution is provably negligible (see :mod:`trajrisk.gaussian`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._ck._bvn2d import bvn_upper_array
from ._ck._events2d import screen_obstacle_pairs

__all__ = ["FLOOR", "PAIR_SHARE", "KERNEL_SHARE", "SEP_SHARE", "greedy_skip", "screen_pairs", "PairWork",
           "separation_bounds"]

FLOOR = 1e-20
PAIR_SHARE = 0.25
KERNEL_SHARE = 0.5
SEP_SHARE = 0.2


def greedy_skip(bounds: np.ndarray, budget) -> np.ndarray:
    """Which entries of each row to skip: the smallest upper bounds, in
    increasing order, while their running sum stays <= ``budget`` (per row).

    Parameters
    ----------
    bounds : ndarray, shape (N, M)
        Upper bounds of the contributions (>= 0).
    budget : ndarray, shape (N,) or (N, 1), or float

    Returns
    -------
    skip : ndarray of bool, shape (N, M)
    """
    order = np.argsort(bounds, axis=1, kind="stable")
    csum = np.cumsum(np.take_along_axis(bounds, order, axis=1), axis=1)
    skip = np.empty(bounds.shape, dtype=bool)
    np.put_along_axis(skip, order, csum <= np.reshape(budget, (-1, 1)), axis=1)
    return skip


@dataclass(frozen=True)
class PairWork:
    """The obstacle pairs left to integrate after screening.

    Attributes
    ----------
    err : ndarray, shape (npairs,)
        Error already committed per step pair (screened mass).
    pair : ndarray of int, shape (n,)
        Index of the step pair of each live obstacle pair.
    obstacle_s, obstacle_t : ndarray of int, shape (n,)
        Obstacle of step s and of step t.
    tol : ndarray, shape (n,)
        The absolute error each kernel call is asked for.
    """

    err: np.ndarray
    pair: np.ndarray
    obstacle_s: np.ndarray
    obstacle_t: np.ndarray
    tol: np.ndarray


def screen_pairs(p_hi: np.ndarray, obstacle_hi: np.ndarray, s_idx: np.ndarray, t_idx: np.ndarray, tol: float) -> PairWork:
    """Screen the step pairs (s_idx[k], t_idx[k]) and their obstacle pairs.

    Parameters
    ----------
    p_hi : ndarray, shape (T+1,)
        Upper bounds of the true p_t.
    obstacle_hi : ndarray, shape (T+1, L)
        Upper bounds of the true p_{t,l}.
    s_idx, t_idx : ndarray of int, shape (npairs,)
    tol : float
        Target absolute error of each p_st.

    Returns
    -------
    PairWork
    """
    npairs = s_idx.size
    L = obstacle_hi.shape[1]
    err = np.zeros(npairs)
    none = np.zeros(0, dtype=np.intp)
    if npairs == 0 or L == 0:
        return PairWork(err, none, none, none, np.zeros(0))
    u_pair = np.minimum(p_hi[s_idx], p_hi[t_idx])
    skip_pair = u_pair <= PAIR_SHARE * tol
    err[skip_pair] = u_pair[skip_pair]
    live = np.flatnonzero(~skip_pair)
    if live.size == 0:
        return PairWork(err, none, none, none, np.zeros(0))
    # the greedy rule on the (L, L) bounds min(p_{s,l}, p_{t,m}) of each live
    # step pair, compiled (a (pairs, L * L) argsort in numpy was the driver's
    # largest cost on long plans); the same as greedy_skip, entry by entry
    kk, ll, mm, skipped, nlive = screen_obstacle_pairs(obstacle_hi, s_idx[live], t_idx[live], PAIR_SHARE * tol)
    err[live] += skipped
    return PairWork(err, live[kk], ll, mm, KERNEL_SHARE * tol / np.maximum(nlive[kk], 1))


#: absolute error allowed for one bivariate normal probability of :func:`separation_bounds`
BVN_ERR = 2e-15


def separation_bounds(axes, ll, mm, mean_s, cov_s, mean_t, cov_t, cross) -> np.ndarray:
    """Rigorous upper bounds on P(x_s in P_l, x_t in P_m) from half-planes.

    P(x_s in P_l, x_t in P_m) <= P(n.x_s >= low, n.x_t <= high) for every
    pair of :attr:`~trajrisk.geometry.Environment.separating_axes`: a
    bivariate normal probability of the two projections (the compiled
    ``_ck._bvn2d``, with its absolute error ``BVN_ERR`` added).
    Where l and m are far apart along the motion (two obstacles at
    consecutive steps) it is orders below min(p_{s,l}, p_{t,m}), the bound
    of :func:`screen_pairs`. The smallest over the axes; 1 where a
    projection has no variance (those are left to the kernels).

    Parameters
    ----------
    axes : tuple
        :attr:`trajrisk.geometry.Environment.separating_axes`.
    ll, mm : ndarray of int, shape (n,)
    mean_s, mean_t : ndarray, shape (n, 2)
    cov_s, cov_t, cross : ndarray, shape (n, 2, 2)
        Covariances of x_s and x_t and E[(x_s - m_s)(x_t - m_t)^T].

    Returns
    -------
    bound : ndarray, shape (n,)
    """
    normals, low, high = axes
    N = normals[ll, mm]  # (n, F, 2)
    mu_u = np.einsum("nfi,ni->nf", N, mean_s)
    mu_w = np.einsum("nfi,ni->nf", N, mean_t)
    su = np.sqrt(np.maximum(np.einsum("nfi,nij,nfj->nf", N, cov_s, N), 0.0))
    sw = np.sqrt(np.maximum(np.einsum("nfi,nij,nfj->nf", N, cov_t, N), 0.0))
    c = np.einsum("nfi,nij,nfj->nf", N, cross, N)
    ok = (su > 0) & (sw > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(ok, (low[ll, mm] - mu_u) / np.where(ok, su, 1.0), 0.0)
        k = np.where(ok, (high[ll, mm] - mu_w) / np.where(ok, sw, 1.0), 0.0)
        r = np.where(ok, np.clip(c / np.where(ok, su * sw, 1.0), -1.0, 1.0), 0.0)
    # P(u >= low, w <= high) = P(u >= low, -w >= -high): correlation -r
    b = bvn_upper_array(h.ravel(), -k.ravel(), -r.ravel()).reshape(h.shape) + BVN_ERR
    b = np.where(ok, np.minimum(b, 1.0), 1.0)
    return b.min(axis=1)
