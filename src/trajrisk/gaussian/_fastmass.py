"""The standard normal mass of convex polygons to absolute accuracy ~1e-15, fast.

The fan of Owen's T terms of :func:`trajrisk.gaussian.std_polygon_mass`
(Owen 1956) without the splitting that keeps relative accuracy far in the
tail: one ``owens_t`` call on the whole (N, V, 2) array, edges beyond
distance 9 bounded instead of integrated. For the inner masses of the
triple kernel, where only absolute accuracy matters (the same function is
the inner mass of the test oracle ``tests/oracles/cell_pairs.py``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr, owens_t

from ._frames import EPS, TWO_PI as _TWO_PI

__all__ = ["fast_std_polygon_mass"]

_H_SKIP = 9.0
_PHI_H_SKIP = float(ndtr(-_H_SKIP))  # 1.1e-19


def fast_std_polygon_mass(w: np.ndarray):
    """Standard normal mass of convex polygons to absolute accuracy ~1e-15.

    The same fan of Owen's T terms as :func:`std_polygon_mass` (Owen 1956), T(h, t2/h) - T(h, t1/h) per edge with |a| <= 1 via
    T(h, a) = (Phi(-h) + Phi(-a h))/2 - Phi(-h) Phi(-a h) - T(a h, 1/a), but
    without the splitting that keeps relative accuracy in the far tail: one
    owens_t call on the whole (N, V, 2) array. Used for the inner
    probabilities of pairs, where only absolute accuracy matters.
    """
    q = np.roll(w, -1, axis=1)
    e = q - w
    elen = np.hypot(e[..., 0], e[..., 1])
    valid = elen > 0
    safe = np.where(valid, elen, 1.0)
    tx, ty = e[..., 0] / safe, e[..., 1] / safe
    h = w[..., 0] * ty - w[..., 1] * tx
    use = valid & (h != 0)
    ha = np.where(use, np.abs(h), 1.0)
    # An edge at distance |h| from the origin contributes at most 2 Phi(-|h|)
    # (each T term below is at most Phi(-|h|)): beyond _H_SKIP it is dropped,
    # with that bound added to the error. Most edges of an inner polygon are
    # far from the conditional mean, so this saves most owens_t calls.
    near = use & (ha <= _H_SKIP)
    hn = ha[near]
    tn = np.stack([w[..., 0] * tx + w[..., 1] * ty, q[..., 0] * tx + q[..., 1] * ty], axis=-1)[near]  # (k, 2)
    at = np.abs(tn)
    small = at <= hn[:, None]
    hh = np.where(small, hn[:, None], at)
    aa = np.where(small, at / hn[:, None], hn[:, None] / np.where(at > 0, at, 1.0))
    Tv = owens_t(hh, aa)
    Ph = ndtr(-hn)[:, None]
    Pt = ndtr(-at)
    T = np.sign(tn) * np.where(small, Tv, 0.5 * (Ph + Pt) - Ph * Pt - Tv)
    terms = np.zeros(h.shape)
    terms[near] = np.sign(h[near]) * (T[:, 1] - T[:, 0])
    skipped = np.sum(use & ~near, axis=1)
    # a polygon with no edge of positive length (a point: e.g. a clip that emptied it) has no mass
    strict_in = np.all(np.where(valid, h > 0, True), axis=1) & valid.any(axis=1)
    outside = np.any(valid & (h < 0), axis=1)
    W = np.where(strict_in, 1.0, 0.0)
    boundary = ~strict_in & ~outside
    if boundary.any():
        wb, qb = w[boundary], q[boundary]
        ang = np.arctan2(wb[..., 0] * qb[..., 1] - wb[..., 1] * qb[..., 0], np.einsum("nvk,nvk->nv", wb, qb))
        W[boundary] = np.sum(np.where(use[boundary], ang, 0.0), axis=1) / _TWO_PI
    p = W - terms.sum(axis=1)
    return np.clip(p, 0.0, 1.0), 1e-15 + 64 * EPS + 2.0 * _PHI_H_SKIP * skipped
