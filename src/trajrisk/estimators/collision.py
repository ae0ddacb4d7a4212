"""The fused collision test of simulated chain states against all obstacles."""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

__all__ = ["Collision"]


class Collision:
    """Fused collision test of chain states against all obstacles.

    For step t and deviation states x (k, N), the facet slacks are
    ``x @ G_t + c_t`` with G_t = P^T A^T and c_t = A m_t - b over the facets
    (rows of A) of the obstacles checked at step t; a state collides when
    every slack of some obstacle is >= 0 (the closed polytope, as in
    :meth:`Polytope.contains`).

    Screening: obstacle l is not checked at step t when a half-space containing
    it has probability below ``screen`` under N(m_t, X_t), i.e.
    min over its facets of Phi((a^T m_t - b) / sqrt(a^T X_t a)) < screen; the
    sum of these bounds, ``skipped``, bounds the probability that screening
    changes any trajectory's outcome.
    """

    def __init__(self, environment, position_map: np.ndarray, mean: np.ndarray, state_cov=None, screen: float = 0.0):
        obs = list(environment.obstacles)
        T1 = mean.shape[0]
        N = position_map.shape[1]
        self.L = len(obs)
        self.skipped = 0.0
        self.steps = []  # per step: None or (G_t (M_t, N), c_t (M_t,), starts, obstacle ids, equal-size m or 0)
        if self.L == 0:
            self.steps = [None] * T1
            return
        As = [np.asarray(o.A, float) for o in obs]
        bs = [np.asarray(o.b, float) for o in obs]
        A = np.vstack(As)  # (M, d)
        b = np.concatenate(bs)
        sizes = np.array([len(x) for x in bs])
        owner = np.repeat(np.arange(self.L), sizes)
        G = position_map.T @ A.T  # (N, M)
        c = mean @ A.T - b  # (T+1, M)
        active = np.ones((T1, self.L), bool)
        if screen > 0 and state_cov is not None:
            X = position_map @ np.asarray(state_cov, float) @ position_map.T  # (T+1, d, d)
            var = np.einsum("md,tde,me->tm", A, X, A)
            sd = np.sqrt(np.clip(var, 0.0, None))
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(sd > 0, c / sd, np.where(c >= 0, np.inf, -np.inf))
            facet_bound = ndtr(z)  # P(a^T x >= b), (T+1, M)
            ob_bound = np.full((T1, self.L), np.inf)
            np.minimum.at(ob_bound.T, owner, facet_bound.T)
            active = ob_bound >= screen
            self.skipped = float(np.where(active, 0.0, ob_bound).sum())
        for t in range(T1):
            ids = np.flatnonzero(active[t])
            if ids.size == 0:
                self.steps.append(None)
                continue
            cols = np.flatnonzero(np.isin(owner, ids))
            sz = sizes[ids]
            starts = np.concatenate([[0], np.cumsum(sz)[:-1]]).astype(np.intp)
            m = int(sz[0]) if np.all(sz == sz[0]) else 0
            self.steps.append((np.ascontiguousarray(G[:, cols].T), c[t, cols].copy(), starts, ids, m))
        self.N = N

    def per_obstacle(self, xT: np.ndarray, t: int) -> np.ndarray:
        """Bool (L, k): state k (column k of ``xT``, shape (N, k)) is in
        obstacle l at step t (screened obstacles report False)."""
        out = np.zeros((self.L, xT.shape[1]), bool)
        step = self.steps[t]
        if step is not None:
            G, c, starts, ids, m = step
            out[ids] = self._inside(xT, G, c, starts, ids, m)
        return out

    @staticmethod
    def _inside(xT, G, c, starts, ids, m):
        g = G @ xT  # (M_t, k), rows contiguous
        g += c[:, None]
        if m:
            return g.reshape(ids.size, m, g.shape[1]).min(axis=1) >= 0.0
        # (reduceat along axis 0 is slow: reduce each obstacle's rows)
        ends = np.append(starts[1:], g.shape[0])
        out = np.empty((ids.size, g.shape[1]), bool)
        for j, (a, b) in enumerate(zip(starts, ends)):
            np.greater_equal(g[a:b].min(axis=0), 0.0, out=out[j])
        return out

    def any(self, xT: np.ndarray, t: int, out: np.ndarray | None = None) -> np.ndarray:
        """Bool (k,): state k (column k of ``xT``, shape (N, k)) is in some
        obstacle at step t; or'ed into ``out`` when given."""
        if out is None:
            out = np.zeros(xT.shape[1], bool)
        step = self.steps[t]
        if step is not None:
            out |= self._inside(xT, *step).any(axis=0)
        return out
