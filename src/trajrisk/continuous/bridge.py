"""Brownian-bridge crossing probabilities: the exact half-plane formula and bounds for polytopes.

A Brownian bridge from a to b with covariance tau (1 - tau) W touches the
closed half-space {x : n^T x >= h} (n a unit vector) with probability

    1                                  if d0 <= 0 or d1 <= 0,
    exp(-2 d0 d1 / sigma^2)            otherwise,

with d0 = h - n^T a, d1 = h - n^T b its ends' distances and sigma^2 = n^T W n
(the reflection principle; e.g. Borodin and Salminen, *Handbook of Brownian
motion*, 2nd ed., 2002, part II, 1.1.8).

For a convex polygon O the probability q that the bridge touches O is
bounded, after whitening by W^{-1/2} (lines stay lines, O stays a convex
polygon, the bridge becomes standard), by

* above: the smallest P(touch H) over all supporting half-planes H of O
  (each contains O): at vertex v they are the lines through v with inward
  normal n in the arc between the two facets' normals, and
  (n^T (v - a)) (n^T (v - b)) = A + B cos 2 theta + C sin 2 theta is
  maximized over the sub-arc where both ends are outside in closed form;
  and the probability of touching the vertex's tangent cone (which contains
  O), for the best vertex;
* below: max over facets j of P(touch H_j) - sum_{k != j} P(leave H_k) (the
  bridge touches O if it touches H_j and never leaves another H_k;
  Bonferroni; leaving H_k is touching its closed complement), and
  P(touch the tangent cone at v) - sum over the facets k not at v of
  P(leave H_k) (touching the cone at a point of O's other half-planes is
  touching O);

both are 1 when an end lies in O. The cone's probability is exact: a
Brownian bridge from a to b over unit time in the plane avoids a wedge-shaped
complement of angle alpha (polar coordinates (r, theta), (rho, phi) from
the apex, z = r rho) with probability

    (4 pi / alpha) exp(z (1 - cos(theta - phi))) sum_{n >= 1} ive(nu_n, z) sin(nu_n theta) sin(nu_n phi),

nu_n = n pi / alpha: the wedge's killed heat kernel (Carslaw and Jaeger,
*Conduction of heat in solids*, 2nd ed., 1959, Sec. 14.11) over the free one;
for alpha = pi it is the half-plane formula above. It is used where the
line bounds leave a gap, with enough terms for the series to converge and
not where the exponential factor would amplify the sum's rounding above 1e-7
(there the line bounds stand).

The conditional expectation of the half-plane formula over one Gaussian end
is in closed form (:func:`expected_crossing`).
"""

from __future__ import annotations

import numpy as np
from scipy.special import erfcx, ive, ndtr

__all__ = ["crossing", "expected_crossing", "Polygons", "touch_bounds", "wedge_avoidance"]

_SQRT1_2 = np.sqrt(0.5)
_TINY = 1e-150


def crossing(d0, d1, sigma2):
    """P(a Brownian bridge touches a closed half-space), broadcast.

    Parameters
    ----------
    d0, d1 : array_like
        Distances of the ends outside the half-space (<= 0: inside).
    sigma2 : array_like
        n^T W n, the bridge's variance per unit tau (1 - tau) along the normal.

    Returns
    -------
    ndarray
        1 where an end is inside, else exp(-2 d0 d1 / sigma2) (0 when sigma2 = 0).
    """
    d0, d1, s2 = np.broadcast_arrays(*(np.asarray(x, float) for x in (d0, d1, sigma2)))
    inside = (d0 <= 0) | (d1 <= 0)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        e = np.exp(-2.0 * np.maximum(d0, 0.0) * np.maximum(d1, 0.0) / s2)
    e = np.where(s2 > 0, e, 0.0)
    return np.where(inside, 1.0, e)


def expected_crossing(d0, mu, s, sigma2):
    """E[crossing(d0, D, sigma2)] for D ~ N(mu, s^2), in closed form.

    With c = 2 d0 / sigma^2 (d0 > 0):
    P(D <= 0) + E[exp(-c D); D > 0] = Phi(-mu/s) + exp(-c mu + c^2 s^2 / 2) Phi(mu/s - c s),
    the second term evaluated as erfcx(-z/sqrt 2) exp(-mu^2 / (2 s^2)) / 2
    where z = mu/s - c s < 0 (no overflow). d0 <= 0 gives 1.

    Parameters
    ----------
    d0 : array_like
        Distance of the fixed end outside the half-space.
    mu, s : array_like
        Mean and standard deviation of the other end's distance.
    sigma2 : array_like
        The bridge's variance along the normal.
    """
    d0, mu, s, s2 = np.broadcast_arrays(*(np.asarray(x, float) for x in (d0, mu, s, sigma2)))
    s = np.maximum(s, _TINY)
    s2 = np.maximum(s2, _TINY * _TINY)
    c = 2.0 * np.maximum(d0, 0.0) / s2
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        z = mu / s - c * s
        neg = z < 0
        t_neg = 0.5 * erfcx(-np.where(neg, z, -1.0) * _SQRT1_2) * np.exp(-0.5 * (mu / s) ** 2)
        t_pos = np.exp(np.where(neg, 0.0, -c * mu + 0.5 * (c * s) ** 2)) * ndtr(np.where(neg, 0.0, z))
        out = ndtr(-mu / s) + np.where(neg, t_neg, t_pos)
    return np.where(d0 <= 0, 1.0, np.clip(out, 0.0, 1.0))


class Polygons:
    """Obstacles prepared for :func:`touch_bounds`: CCW vertices, inward unit
    normals and offsets, whitened by W^{-1/2} for one bridge covariance W.

    Parameters
    ----------
    obstacles : sequence of Polytope
        2D convex polygons.
    W : ndarray, shape (2, 2)
        Positive definite.
    """

    def __init__(self, obstacles, W):
        W = np.asarray(W, float)
        lam, U = np.linalg.eigh(W)
        if not lam.min() > 0:
            raise ValueError("W: the bridge covariance must be positive definite in continuous time")
        self.M = (U / np.sqrt(lam)) @ U.T  # W^{-1/2}
        self.items = []
        self.halfspaces = []  # unwhitened (A, b): inside tests as Polytope.contains
        self.discs = []  # (center, radius) of a disc containing each whitened polygon
        for ob in obstacles:
            V = np.asarray(ob.vertices, float) @ self.M.T
            E = np.roll(V, -1, axis=0) - V
            e = E / np.linalg.norm(E, axis=1)[:, None]
            n = np.stack([-e[:, 1], e[:, 0]], axis=1)  # inward for CCW
            h = np.einsum("vd,vd->v", n, V)
            ang = np.arctan2(n[:, 1], n[:, 0])
            start = np.roll(ang, 1)  # vertex i joins facets i-1 and i
            width = (ang - start) % (2 * np.pi)
            back = np.arctan2(-np.roll(e, 1, axis=0)[:, 1], -np.roll(e, 1, axis=0)[:, 0])  # -e_{i-1}
            self.items.append((V, n, h, start, width, back))
            self.halfspaces.append((np.asarray(ob.A, float), np.asarray(ob.b, float)))
            c = V.mean(axis=0)
            self.discs.append((c, float(np.linalg.norm(V - c, axis=1).max())))

    def whiten(self, x):
        return np.asarray(x, float) @ self.M.T


def _arc_part(c, width):
    """The part of [0, width] (width < pi) where cos(t - c) > 0, as (lo, hi); lo >= hi if empty."""
    lo = np.full(c.shape, 1.0)
    hi = np.zeros(c.shape)
    for k in (-1.0, 0.0, 1.0):
        l_ = np.maximum(0.0, c - np.pi / 2 + 2 * np.pi * k)
        h_ = np.minimum(width, c + np.pi / 2 + 2 * np.pi * k)
        ok = h_ > l_
        lo = np.where(ok, l_, lo)
        hi = np.where(ok, h_, hi)
    return lo, hi


def _best_lines(a, b, V, n, h, start, width):
    """max over supporting lines at each vertex of d_a d_b with both ends
    outside (0 if none): shape (k, V), and the overall best (k,)."""
    u = V[None] - a[:, None]  # (k, V, 2)
    w = V[None] - b[:, None]
    A = 0.5 * np.einsum("kvd,kvd->kv", u, w)
    B = 0.5 * (u[..., 0] * w[..., 0] - u[..., 1] * w[..., 1])
    C = 0.5 * (u[..., 0] * w[..., 1] + u[..., 1] * w[..., 0])
    cu = (np.arctan2(u[..., 1], u[..., 0]) - start) % (2 * np.pi)
    cw = (np.arctan2(w[..., 1], w[..., 0]) - start) % (2 * np.pi)
    lu, hu = _arc_part(cu, width)
    lw, hw = _arc_part(cw, width)
    lo, hi = np.maximum(lu, lw), np.minimum(hu, hw)
    g = lambda t: A + B * np.cos(2 * (t + start)) + C * np.sin(2 * (t + start))  # noqa: E731
    best = np.maximum(g(lo), g(hi))
    tstar = (0.5 * np.arctan2(C, B) - start) % np.pi  # the maximum's angle, relative, mod pi
    for k in (0.0, 1.0):
        tt = tstar + k * np.pi
        inside = (tt > lo) & (tt < hi)
        best = np.where(inside, np.maximum(best, A + np.hypot(B, C)), best)
    return np.where(hi > lo, np.maximum(best, 0.0), 0.0)


def _nearest_vertex(a, b, V):
    """Index (k,) of the vertex nearest to each segment [a, b]."""
    d = b - a
    rel = V[None] - a[:, None]  # (k, V, 2)
    dd = np.maximum(np.einsum("kd,kd->k", d, d), 1e-300)
    s = np.clip(np.einsum("kvd,kd->kv", rel, d) / dd[:, None], 0.0, 1.0)
    return np.linalg.norm(rel - s[..., None] * d[:, None], axis=2).argmin(axis=1)


#: the largest rounding bound with which a wedge avoidance value is used
#: (and the pad every used value gets in :func:`touch_bounds`)
ROUNDING = 1e-9
#: relative error of scipy.special.ive allowed per term, in ulps (against
#: mpmath, up to 565 were seen at z = 16 and orders to 40)
IVE_ULPS = 2048.0


def wedge_avoidance(r, theta, rho, phi, alpha):
    """P(a standard planar Brownian bridge over unit time avoids the closed
    complement of the wedge {0 < angle < alpha}), from (r, theta) to (rho, phi).

    Returns (value, ok): ``ok`` is False (value then 0, unusable) where the
    exponential factor exceeds e^22, or where the sum's rounding could
    exceed ROUNDING: the terms are of the size of ive(nu, z) while their sum
    is e^-E times the value, so the rounding bound is
    (4 pi / alpha) e^E eps sum_n ive(nu_n, z) (IVE_ULPS + nu_n (theta + phi)
    + log2(nterms) + 8): ive's own error, the sines' arguments nu theta
    rounded, and the pairwise sum (at E = 21.6 and z = 16 the value was
    1e-5 off). Where ``ok``, the value is within ROUNDING.
    """
    z = r * rho
    E = z * (1.0 - np.cos(theta - phi))
    ok = (E < 22.0) & (z < 400.0)  # measured: at E = 23 the rounding error is 3e-8
    val = np.zeros(z.shape)
    # terms while nu_n < z + 12 sqrt(z) + 25 (ive(nu, z) is below 1e-30 of
    # its peak beyond), in buckets of z so that small z need few terms
    for zhi in (2.0, 8.0, 32.0, 128.0, 400.0):
        sel = np.flatnonzero(ok & (z < zhi) & (val == 0.0))
        if sel.size == 0:
            continue
        nterms = int(np.ceil((zhi + 12.0 * np.sqrt(zhi) + 25.0) * np.max(alpha[sel]) / np.pi))
        nu = np.arange(1, nterms + 1) * np.pi / alpha[sel, None]
        iv = ive(nu, z[sel, None])
        terms = iv * np.sin(nu * theta[sel, None]) * np.sin(nu * phi[sel, None])
        scale = (4 * np.pi / alpha[sel]) * np.exp(E[sel])
        v = scale * terms.sum(axis=-1)
        val[sel] = np.clip(v, 1e-300, 1.0)  # (1e-300 marks done)
        ulps = IVE_ULPS + nu * (theta[sel, None] + phi[sel, None]) + np.log2(nterms) + 8
        ok[sel] &= scale * np.finfo(float).eps * (iv * ulps).sum(axis=-1) * (1 + 1e-6) <= ROUNDING
    return np.where(ok, np.where(val <= 1e-300, 0.0, val), 0.0), ok


def touch_bounds(a, b, polygons: Polygons, gap: float = 1e-3):
    """Bounds (q_low, q_up) on P(the bridge from a to b touches some obstacle).

    Parameters
    ----------
    a, b : ndarray, shape (k, 2)
        Ends of k bridges (unwhitened), all with the covariance W of ``polygons``.
    polygons : Polygons
    gap : float
        Where the line bounds differ by more than ``gap``, the tangent cone's
        exact probability is tried too.

    Returns
    -------
    q_low, q_up : ndarray, shape (k,)
        q_low = max over obstacles, q_up = min(1, sum over obstacles) of the
        per-obstacle bounds (module notes).
    """
    a0, b0 = np.asarray(a, float), np.asarray(b, float)
    a = polygons.whiten(a0)
    b = polygons.whiten(b0)
    k = a.shape[0]
    lo = np.zeros(k)
    up = np.zeros(k)
    for (V, n, h, start, width, back), (Ao, bo), (c, rad) in zip(polygons.items, polygons.halfspaces, polygons.discs):
        # the segment [a, b] 6 deviations away from a disc containing O: the disc's
        # tangent line normal to the closest approach has both ends >= 6 outside
        d = b - a
        dd = np.maximum(np.einsum("kd,kd->k", d, d), 1e-300)
        s_ = np.clip(np.einsum("kd,kd->k", c - a, d) / dd, 0.0, 1.0)
        p = a + s_[:, None] * d - c
        dist = np.linalg.norm(p, axis=1)
        far = dist > rad + 6.0
        if far.any():
            u = p[far] / dist[far, None]
            da = np.einsum("kd,kd->k", a[far] - c, u) - rad
            db = np.einsum("kd,kd->k", b[far] - c, u) - rad
            up[far] += np.exp(-2.0 * da * db)
        near = np.flatnonzero(~far)
        if near.size == 0:
            continue
        ends_in = ((a0[near] @ Ao.T - bo).min(axis=1) >= 0) | ((b0[near] @ Ao.T - bo).min(axis=1) >= 0)
        lo[near[ends_in]] = 1.0
        up[near[ends_in]] += 1.0
        near = near[~ends_in]
        if near.size == 0:
            continue
        fa_all, fb_all = a[near] @ n.T - h, b[near] @ n.T - h  # >= 0 inside facet j
        lo_n, up_n = _polygon_bounds(a[near], b[near], fa_all, fb_all, V, n, h, start, width, back, gap)
        lo[near] = np.maximum(lo[near], lo_n)
        up[near] += up_n
    return np.minimum(lo, 1.0), np.minimum(up, 1.0)


def _polygon_bounds(a, b, fa, fb, V, n, h, start, width, back, gap):
    """(q_low, q_up) for one whitened polygon (:func:`touch_bounds`)."""
    if True:
        inside = (fa.min(axis=1) >= 0) | (fb.min(axis=1) >= 0)
        enter = crossing(-fa, -fb, 1.0)
        leave = crossing(fa, fb, 1.0)
        lsum = leave.sum(axis=1)
        low = (enter - (lsum[:, None] - leave)).max(axis=1)
        g = _best_lines(a, b, V, n, h, start, width)
        upper = np.exp(-2.0 * g.max(axis=1))
        low = np.where(inside, 1.0, np.maximum(low, 0.0))
        upper = np.where(inside, 1.0, upper)
        todo = np.flatnonzero((upper - low > gap) & ~inside)
        if todo.size:
            v = _nearest_vertex(a[todo], b[todo], V)
            ra, rb = a[todo] - V[v], b[todo] - V[v]
            alpha = np.pi + width[v]
            th = (np.arctan2(ra[:, 1], ra[:, 0]) - back[v]) % (2 * np.pi)
            ph = (np.arctan2(rb[:, 1], rb[:, 0]) - back[v]) % (2 * np.pi)
            incone = (th > alpha) | (ph > alpha)  # an end in the cone (outside O): no bound from it
            avoid, ok = wedge_avoidance(np.linalg.norm(ra, axis=1), th, np.linalg.norm(rb, axis=1), ph, alpha)
            ok &= ~incone
            qc = 1.0 - avoid
            # the facets not at v: all but v-1 and v
            nv = V.shape[0]
            adj = np.zeros((todo.size, nv), bool)
            adj[np.arange(todo.size), v] = True
            adj[np.arange(todo.size), (v - 1) % nv] = True
            other = np.where(adj, 0.0, leave[todo]).sum(axis=1)
            # (each used value is within ROUNDING of the series' sum)
            low[todo] = np.where(ok, np.maximum(low[todo], qc - other - ROUNDING), low[todo])
            upper[todo] = np.where(ok, np.minimum(upper[todo], qc + ROUNDING), upper[todo])
    return low, upper
