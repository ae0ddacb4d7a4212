"""What the all-pairs bounds read from the pair probabilities, without the (T+1)^2 matrix.

Kwerel, Bonferroni and Dawson-Sankoff read S2 (the sum of p_st over s < t),
Kounias, de Caen and Kuai-Alajaji-Takahara the per-step sums of p_st, and
Hunter the weight of a maximum spanning tree of p_st: all at the safe ends of
each value's interval (:mod:`trajrisk.bounds.safe`). For long plans (10,000
steps: 5e7 pairs) the pairs are visited in blocks of rows and only these
summaries are kept, so memory grows like T, not T^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

__all__ = ["PairSummary", "PairAccumulator", "max_spanning_tree_weight"]


def max_spanning_tree_weight(n: int, s: np.ndarray, t: np.ndarray, w: np.ndarray) -> float:
    """Weight of a maximum-weight spanning forest of the graph on n vertices
    with edges (s[k], t[k]) of weight w[k] >= 0 (Kruskal on negated weights).

    The edges go in as a sparse matrix: a dense input is masked by
    ``scipy.sparse.csgraph`` with np.ma.masked_values (atol 1e-8), which would
    silently drop every edge lighter than 1e-8, the rare-event regime.
    Zero-weight edges are absent, which changes no weight.
    """
    keep = w > 0
    if n < 2 or not keep.any():
        return 0.0
    a, b = np.minimum(s[keep], t[keep]), np.maximum(s[keep], t[keep])
    graph = coo_matrix((-w[keep], (a, b)), shape=(n, n)).tocsr()  # duplicates summed: give each edge once
    return float(-minimum_spanning_tree(graph).sum())


@dataclass(frozen=True, eq=False)
class PairSummary:
    """The summaries of every p_st that the all-pairs bounds read.

    Attributes
    ----------
    s2_lower, s2_upper : float
        Sum over s < t of the lower (upper) ends of the p_st intervals.
    row_lower, row_upper : ndarray, shape (T+1,)
        Per step s, the sum over t != s of the lower (upper) ends.
    tree_lower : float
        The weight, at the lower ends, of a maximum spanning tree of the
        graph of the ``candidates`` heaviest pairs at each step (over the
        pairs it belongs to, with earlier and with later steps) and every
        consecutive pair: a spanning tree, so Hunter's bound on it is valid;
        it is the maximum spanning tree of all pairs whenever each edge of
        that tree is among the heaviest ``candidates`` of one of its two
        steps (Boruvka: each step's heaviest pair always is), which the tests
        find on the chains of LQG plans.
    candidates : int
        Pairs kept per step for the tree.
    max_error : float
        The largest error bound of a p_st.
    """

    s2_lower: float
    s2_upper: float
    row_lower: np.ndarray
    row_upper: np.ndarray
    tree_lower: float
    candidates: int
    max_error: float


class PairAccumulator:
    """Builds a :class:`PairSummary` from blocks of pair values.

    Parameters
    ----------
    p_hi : ndarray, shape (T+1,)
        Upper ends of the p_t (the true p_st is at most min(p_s, p_t)).
    candidates : int
        Heaviest pairs kept per step for the spanning tree.
    """

    def __init__(self, p_hi: np.ndarray, candidates: int = 24):
        n = p_hi.shape[0]
        self.p_hi = p_hi
        self.candidates = candidates
        self.s2 = [0.0, 0.0]
        self.rows = [np.zeros(n), np.zeros(n)]
        self.max_error = 0.0
        # per step, the heaviest pairs seen so far: weight and other step
        self.top_w = np.zeros((n, candidates))
        self.top_j = np.full((n, candidates), -1, dtype=np.intp)
        self.chain = [np.zeros(0, dtype=np.intp), np.zeros(0)]

    def add(self, s: np.ndarray, t: np.ndarray, value: np.ndarray, err: np.ndarray, block: tuple[int, int]) -> None:
        """The values of the pairs (s[k], t[k]), s < t, of the rows ``block`` = (s0, s1)."""
        lo = np.clip(value - err, 0.0, 1.0)
        hi = np.minimum(np.clip(value + err, 0.0, 1.0), np.minimum(self.p_hi[s], self.p_hi[t]))
        for i, x in enumerate((lo, hi)):
            self.s2[i] += float(x.sum())
            self.rows[i] += np.bincount(s, weights=x, minlength=self.p_hi.size) + np.bincount(t, weights=x, minlength=self.p_hi.size)
        self.max_error = max(self.max_error, float(err.max(initial=0.0)))
        # per step, the heaviest pairs seen so far: this block's rows (pairs
        # with later steps) and its columns (pairs with the block's steps)
        s0, s1 = block
        W = np.zeros((s1 - s0, self.p_hi.size))
        W[s - s0, t] = lo
        self._merge(np.arange(s0, s1), W, np.arange(self.p_hi.size))
        cols = np.unique(t)
        self._merge(cols, W[:, cols].T, np.arange(s0, s1))
        chain = t == s + 1
        self.chain = [np.concatenate([self.chain[0], s[chain]]), np.concatenate([self.chain[1], lo[chain]])]

    def _merge(self, steps: np.ndarray, W: np.ndarray, others: np.ndarray) -> None:
        """Merge the weights W (len(steps), len(others)) of the pairs (steps[i],
        others[j]) into the heaviest-pairs lists of ``steps``."""
        k = self.candidates
        if W.shape[1] > k:
            pick = np.argpartition(-W, k - 1, axis=1)[:, :k]
            W, J = np.take_along_axis(W, pick, axis=1), others[pick]
        else:
            J = np.broadcast_to(others, W.shape)
        allw = np.concatenate([self.top_w[steps], W], axis=1)
        allj = np.concatenate([self.top_j[steps], J], axis=1)
        best = np.argpartition(-allw, k - 1, axis=1)[:, :k]
        self.top_w[steps] = np.take_along_axis(allw, best, axis=1)
        self.top_j[steps] = np.take_along_axis(allj, best, axis=1)

    def summary(self) -> PairSummary:
        n = self.p_hi.size
        keep = self.top_j >= 0
        s = np.concatenate([np.repeat(np.arange(n), self.candidates)[keep.ravel()], self.chain[0]])
        t = np.concatenate([self.top_j[keep], self.chain[0] + 1])
        w = np.concatenate([self.top_w[keep], self.chain[1]])
        # an edge may come from both its steps and as a consecutive pair: once each
        a, b = np.minimum(s, t), np.maximum(s, t)
        _, first = np.unique(np.stack([a, b], axis=1), axis=0, return_index=True)
        tree = max_spanning_tree_weight(n, a[first], b[first], w[first])
        return PairSummary(self.s2[0], self.s2[1], self.rows[0], self.rows[1], tree, self.candidates, self.max_error)
