"""Triple probabilities p_rst = P(E_r and E_s and E_t) for the triples the bounds ask for.

Obstacles are disjoint, so p_rst is the sum over obstacle triples (a, b, c)
of the Gaussian masses P(x_r in O_a, x_s in O_b, x_t in O_c)
(:func:`trajrisk.gaussian._triple2d.triple_masses`, 2D). Only requested
triples are computed, after screening:

* a step triple whose bound min(p_rs, p_st, p_rt) (at the upper ends) is
  among the smallest whose sum stays within a quarter of the budget is not
  computed (a bound reading it falls back to its safe default: 0 from
  below, the smallest pair from above);
* within a live step triple, the obstacle triples with the smallest bounds
  min(p_{r,a}, p_{s,b}, p_{t,c}, p_{rs,ab}, p_{st,bc}) (the obstacle-pair
  masses from the pair kernel, where they can matter) are skipped while their sum stays within a
  quarter of the step triple's share (value and error half the bound);
* every remaining obstacle triple is asked for an equal share of half the
  budget.

The budget is the total absolute error allowed over all triples, by default
``TRIPLE_RELATIVE_TOL`` x S1 (at least the pairs' tolerance): the bounds
add or subtract sums of triples, so this is what the triples can move them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .gaussian._pair2d import _polygon_pair_mass
from .gaussian._triple2d import triple_masses

__all__ = ["TripleProbabilities", "triple_probabilities", "TRIPLE_RELATIVE_TOL"]

#: Default total error budget of the triples, relative to Boole's sum S1.
TRIPLE_RELATIVE_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class TripleProbabilities:
    """Triple probabilities p_rst with error bounds, for some triples r < s < t.

    Attributes
    ----------
    index : ndarray of int, shape (K, 3)
        The triples held, sorted rows (r < s < t), lexicographically ordered.
    value : ndarray, shape (K,)
    err : ndarray, shape (K,)
        Bound on the absolute error of each value.
    certified : bool
        Whether every error bound is proven (False: the outer quadrature's
        error is an a-posteriori estimate).
    seconds : float
        Wall time of their computation.
    screened : int
        Requested triples not computed (their bound was negligible).
    """

    index: np.ndarray
    value: np.ndarray
    err: np.ndarray
    certified: bool = False
    seconds: float = 0.0
    screened: int = 0

    def __post_init__(self):
        idx = np.asarray(self.index)
        if idx.ndim != 2 or idx.shape[1] != 3:
            raise ValueError(f"index: expected shape (K, 3), got {idx.shape}")
        K = idx.shape[0]
        for name in ("value", "err"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (K,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected {K} finite values")
        if np.any(np.asarray(self.err) < 0):
            raise ValueError("err: error bounds must be non-negative")
        if K and not (np.all(idx[:, 0] < idx[:, 1]) and np.all(idx[:, 1] < idx[:, 2])):
            raise ValueError("index: each row must be r < s < t")

    def lookup(self, r, s, t):
        """The held (lower, upper) ends of p_rst for triples given as three
        integer arrays of one shape (each row sorted, r < s < t).

        Returns
        -------
        lo, hi : ndarray
            ``max(0, value - err)`` and ``value + err`` where held, 0 and 1 elsewhere.
        """
        r, s, t = (np.asarray(x, dtype=np.int64) for x in (r, s, t))
        lo = np.zeros(r.shape)
        hi = np.ones(r.shape)
        if self.index.shape[0] == 0 or r.size == 0:
            return lo, hi
        n = int(max(self.index.max(), r.max(initial=0), s.max(initial=0), t.max(initial=0))) + 1
        keys = _keys(self.index[:, 0], self.index[:, 1], self.index[:, 2], n)
        order = np.argsort(keys)
        want = _keys(r, s, t, n)
        pos = np.clip(np.searchsorted(keys[order], want), 0, keys.size - 1)
        found = keys[order][pos] == want
        j = order[pos]
        lo = np.where(found, np.maximum(self.value[j] - self.err[j], 0.0), 0.0)
        hi = np.where(found, self.value[j] + self.err[j], 1.0)
        return lo, hi


def _keys(r, s, t, n):
    return (np.asarray(r, dtype=np.int64) * n + s) * n + t


def unique_triples(*lists) -> np.ndarray:
    """Union of triple lists (each (K, 3)), rows sorted, unique, shape (K, 3)."""
    arrs = [np.sort(np.asarray(x, dtype=np.int64).reshape(-1, 3), axis=1) for x in lists]
    allr = np.concatenate(arrs) if arrs else np.zeros((0, 3), dtype=np.int64)
    allr = allr[(allr[:, 0] < allr[:, 1]) & (allr[:, 1] < allr[:, 2])]
    return np.unique(allr, axis=0)


def _greedy_skip(bounds, budget):
    """Mask of the smallest entries whose cumulative sum stays within budget."""
    order = np.argsort(bounds, kind="stable")
    cum = np.cumsum(bounds[order])
    skip = np.zeros(bounds.size, dtype=bool)
    skip[order[cum <= budget]] = True
    return skip


def _obstacle_pair_bounds(distribution, verts, po, i, j, floor):
    """Upper ends of P(x_i in O_a, x_j in O_b), shape (K, L, L), for step
    pairs (i[k], j[k]): the pair kernel where the smaller mass exceeds
    ``floor`` (to an accuracy of ``floor``), the smaller mass elsewhere."""
    ub = np.minimum(po[i][:, :, None], po[j][:, None, :])
    pairs, inv = np.unique(np.stack([i, j], axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    pub = np.minimum(po[pairs[:, 0]][:, :, None], po[pairs[:, 1]][:, None, :])  # (P, L, L)
    q, la, lb = np.nonzero(pub > floor)
    if q.size:
        si, sj = pairs[q, 0], pairs[q, 1]
        m, S, X = distribution.mean, distribution.marginal_cov, distribution.pair_cov
        v, e, _ = _polygon_pair_mass(m[si], S[si], verts[la], m[sj], S[sj], verts[lb], X[si, sj], np.full(q.size, floor))
        pub[q, la, lb] = np.minimum(pub[q, la, lb], v + e)
    return np.minimum(ub, pub[inv])


def triple_probabilities(distribution, environment, events, triples, budget: float | None = None) -> TripleProbabilities:
    """p_rst for the requested step triples, after screening.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        2D; its ``pair_cov`` gives the joint covariances.
    environment : Environment
    events : EventProbabilities
        With all pairs as matrices (``pairs='all'``, at most
        :data:`trajrisk.events.DENSE_STEPS` positions) and ``p_obstacle``.
    triples : array_like of int, shape (K, 3)
        Step triples (any order within a row; duplicates are merged).
    budget : float, optional
        Total absolute error allowed over all triples; by default
        max(events.tol, TRIPLE_RELATIVE_TOL x S1).

    Returns
    -------
    TripleProbabilities
    """
    t0 = time.perf_counter()
    if environment.dim != 2:
        raise ValueError(f"environment: triple probabilities are 2D only, got dimension {environment.dim}")
    if events.p_pair is None or events.p_obstacle is None:
        raise ValueError("events: triple probabilities need every pair as a matrix and the per-obstacle masses")
    idx = unique_triples(triples)
    if idx.size and idx.max() >= events.steps:
        raise ValueError(f"triples: a step is beyond the last ({events.steps - 1})")
    ph = np.clip(events.p + events.p_err, 0.0, 1.0)
    if budget is None:
        budget = max(float(events.tol or 0.0), TRIPLE_RELATIVE_TOL * float(ph.sum()))
    if not (budget > 0 and np.isfinite(budget)):
        raise ValueError(f"budget: must be a positive number, got {budget}")
    r, s, t = idx.T
    PU = np.minimum(np.clip(events.p_pair + events.p_pair_err, 0.0, 1.0), np.minimum(ph[:, None], ph[None, :]))
    PU = np.minimum(PU, PU.T)
    ub = np.minimum(np.minimum(PU[r, s], PU[s, t]), PU[r, t])
    skip = _greedy_skip(ub, 0.25 * budget)
    live = np.flatnonzero(~skip)
    r, s, t, ub = r[live], s[live], t[live], ub[live]
    K = live.size
    empty = TripleProbabilities(np.zeros((0, 3), dtype=np.int64), np.zeros(0), np.zeros(0), False,
                                time.perf_counter() - t0, int(idx.shape[0]))
    if K == 0:
        return empty
    L = events.p_obstacle.shape[1]
    po = np.clip(events.p_obstacle + events.p_obstacle_err, 0.0, 1.0)
    # obstacle triples (a, b, c) of each live step triple, bounded by the smallest mass
    a, b, c = (x.ravel() for x in np.meshgrid(np.arange(L), np.arange(L), np.arange(L), indexing="ij"))
    obs_ub = np.minimum(np.minimum(po[r][:, a], po[s][:, b]), po[t][:, c])  # (K, L^3)
    share = 0.25 * (0.25 * budget / K)
    if L > 1:
        # tighter: the obstacle-pair masses of (r, s) and (s, t) (a robot in two
        # different obstacles at nearby steps is rare), where they can matter
        verts = environment.padded_vertices
        for i, j, u, v in ((r, s, a, b), (s, t, b, c)):
            obs_ub = np.minimum(obs_ub, _obstacle_pair_bounds(distribution, verts, po, i, j, 0.01 * share / L)[:, u, v])
    # per step triple: skip the smallest obstacle triples within its share
    order = np.argsort(obs_ub, axis=1, kind="stable")
    srt = np.take_along_axis(obs_ub, order, axis=1)
    keep_sorted = np.cumsum(srt, axis=1) > share
    keep = np.zeros_like(keep_sorted)
    np.put_along_axis(keep, order, keep_sorted, axis=1)
    skipped = np.where(keep, 0.0, obs_ub).sum(axis=1)
    k_i, o_i = np.nonzero(keep)
    n_obs = k_i.size
    value = 0.5 * skipped
    err = 0.5 * skipped
    if n_obs:
        verts = environment.padded_vertices
        steps = np.stack([r[k_i], s[k_i], t[k_i]], axis=1)  # (n, 3)
        mean3 = distribution.mean[steps]
        Pc = distribution.pair_cov
        cov6 = np.empty((n_obs, 6, 6))
        for i in range(3):
            for j in range(3):
                cov6[:, 2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = Pc[steps[:, i], steps[:, j]]
        cov6 = 0.5 * (cov6 + np.swapaxes(cov6, 1, 2))
        tol_each = np.full(n_obs, 0.5 * budget / n_obs)
        v, e = triple_masses(mean3, cov6, verts[a[o_i]], verts[b[o_i]], verts[c[o_i]], tol_each, obs_ub[k_i, o_i])
        value += np.bincount(k_i, weights=v, minlength=K)
        err += np.bincount(k_i, weights=e, minlength=K)
    value = np.minimum(value, ub)
    index = np.stack([r, s, t], axis=1)
    return TripleProbabilities(index, value, err, False, time.perf_counter() - t0, int(skip.sum()))
