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
* **Bounded obstacle pairs** at consecutive steps (l != m): on the
  whitened pair (z = x_s whitened, y = K z + u for x_t) two rigorous upper
  bounds of the compiled kernel (:func:`pair_bounds`): one mass times the
  other polygon's largest conditional half-plane probability, and the
  bivariate normal probability of the two polygons' edge lines of smallest
  offset. A pair whose bound is within its equal part of ``SEP_SHARE`` of
  ``tol`` (shared by the step pair's l != m pairs) is skipped (value 0,
  error the bound). On the demo with its noise tripled this skips 150 of
  the 262 obstacle pairs the consecutive pairs leave to the kernels.
  (Beyond consecutive steps the kernel tries the same bounds itself,
  within its own tolerance, where the pair would cost more than them.)
* **Kernel tolerance**: the ``n`` live obstacle pairs of a step pair are
  each asked for an equal part of what the screens above left of its
  ``(PAIR_SHARE + SEP_SHARE + KERNEL_SHARE) tol`` (at least
  ``KERNEL_SHARE * tol / n``; :func:`kernel_tolerances`).

So every p_st is within its error, and its error is at most ``tol`` (the
shares add up to 0.95) unless a kernel could not meet its share. Inside the
kernels the same greedy rule skips edge pairs and quadrature nodes whose
contribution is provably negligible (see :mod:`trajrisk.gaussian`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._ck._screen2d import pair_bounds as _pair_bounds
from ._ck._events2d import screen_obstacle_pairs

__all__ = ["FLOOR", "PAIR_SHARE", "KERNEL_SHARE", "SEP_SHARE", "greedy_skip", "screen_pairs", "PairWork",
           "pair_bounds", "kernel_tolerances"]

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
    return PairWork(err, live[kk], ll, mm, kernel_tolerances(tol, err, live[kk]))


def kernel_tolerances(tol: float, err: np.ndarray, pair: np.ndarray) -> np.ndarray:
    """The absolute error each kernel call is asked for: what the screens
    left of its step pair's ``(PAIR_SHARE + SEP_SHARE + KERNEL_SHARE) tol``,
    in equal parts over the step pair's live obstacle pairs (at least
    ``KERNEL_SHARE * tol`` in all: the screens spend at most their shares).

    Parameters
    ----------
    tol : float
    err : ndarray, shape (npairs,)
        The error the screens have put on each step pair.
    pair : ndarray of int, shape (n,)
        The step pair of each live obstacle pair.

    Returns
    -------
    ktol : ndarray, shape (n,)
    """
    left = np.maximum((PAIR_SHARE + SEP_SHARE + KERNEL_SHARE) * tol - err, KERNEL_SHARE * tol)
    return left[pair] / np.bincount(pair, minlength=err.size)[pair]


def pair_bounds(zs: np.ndarray, wt: np.ndarray, K: np.ndarray, ps_hi: np.ndarray, pt_hi: np.ndarray,
                share: np.ndarray | float = 0.0) -> np.ndarray:
    """Rigorous upper bounds on P(z in zs, K z + u in wt), z, u ~ N(0, I_2).

    The smaller of the compiled kernel's two screening bounds
    (``_ck/_screen2d.pyx``): p_A times max over z in A of P(m.u <= e - m.K z)
    for the edge lines {m.y <= e} of B (and the same from B's side, with
    the conditional law of z given y), and P(n.z <= d, m.y <= e) for the
    edge lines of smallest offset of A and B, a bivariate normal
    probability, this one only where the first exceeds ``share``. Each is
    padded for its rounding.

    Parameters
    ----------
    zs : ndarray, shape (n, VA, 2)
    wt : ndarray, shape (n, VB, 2)
        Whitened ccw convex polygons (:func:`trajrisk._ck._events2d.whiten_pairs`).
    K : ndarray, shape (n, 2, 2)
    ps_hi, pt_hi : ndarray, shape (n,)
        Upper bounds of the two polygons' masses.
    share : float or ndarray, shape (n,)
        Where the first bound is within it, the second is not computed.

    Returns
    -------
    bound : ndarray, shape (n,)
    """
    return _pair_bounds(zs, wt, K, ps_hi, pt_hi, share)
