"""The 2D conditioned quadrature for pairs: trajrisk's first pair kernel,
kept as an independent oracle for the Plackett kernel
(:mod:`oracles.plackett_numpy`).

P(z in P_s', K z + u in P_t') for z, u ~ N(0, I_2) independent, as
int_{P_s'} phi_2(z) f(z) dz with the inner probability f(z) = P(u in P_t' - K z)
exact (Owen's T, :func:`_fast_std_polygon_mass` below) and the
outer integral by tensor Gauss-Legendre on an adaptive mesh of trapezoid
cells over the whitened polygon of x_s, refined where f is steep (large
|K|), each cell certified by an a-priori bound or by a pair of rules.

Entry point: :func:`std_pair_mass_cells` (the arguments of
:func:`oracles.plackett_numpy.std_pair_mass_plackett`, without marginals).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr, ndtri, owens_t

from trajrisk.gaussian import std_polygon_mass
from trajrisk.gaussian._frames import EPS, TWO_PI, clip_halfplane, unit_halfplanes

_EPS, _TWO_PI, _clip_halfplane, _unit_halfplanes = EPS, TWO_PI, clip_halfplane, unit_halfplanes


_H_SKIP = 9.0
_PHI_H_SKIP = float(ndtr(-_H_SKIP))  # 1.1e-19


def _fast_std_polygon_mass(w: np.ndarray):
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
    # a line through the origin within 4 ulps of its ends' distance: through
    # it (the library's SNAP_ULPS), the band's mass counted; looked for among
    # the few small |h| only (the cells' batches are large)
    near0 = np.flatnonzero((np.abs(h) <= 6.0 * EPS * np.abs(w).max(initial=0.0)) & (h != 0) & valid)
    wf, qf, hf = w.reshape(-1, 2), q.reshape(-1, 2), h.reshape(-1)
    rho = np.maximum(np.hypot(*wf[near0].T), np.hypot(*qf[near0].T))
    sel = np.abs(hf[near0]) <= 4.0 * EPS * rho
    snapped, rho = near0[sel], rho[sel]
    h = h.copy()
    h.reshape(-1)[snapped] = 0.0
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
        W[boundary] = np.sum(np.where(use[boundary], ang, 0.0), axis=1) / TWO_PI
    p = W - terms.sum(axis=1)
    err = 1e-15 + 64 * EPS + 2.0 * _PHI_H_SKIP * skipped
    if snapped.size:
        d = 8.0 * EPS * rho  # a snapped edge's band: 2 d phi(0) (Phi(t2 + d) - Phi(t1 - d))
        txf, tyf = tx.reshape(-1)[snapped], ty.reshape(-1)[snapped]
        t1 = wf[snapped, 0] * txf + wf[snapped, 1] * tyf - d
        t2 = qf[snapped, 0] * txf + qf[snapped, 1] * tyf + d
        along = np.minimum(np.where(t1 > 0, ndtr(-t1) - ndtr(-t2), ndtr(t2) - ndtr(t1)) * (1 + 8 * EPS), 1.0)
        err = err + np.bincount(snapped // h.shape[1], weights=2.0 * d / np.sqrt(TWO_PI) * along, minlength=h.shape[0])
    return np.clip(p, 0.0, 1.0), err


def _clip_box(P, R):
    """Clip convex polygons P (N, V, 2) to the square [-R, R]^2."""
    N = P.shape[0]
    empty = np.zeros(N, dtype=bool)
    for nrm in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
        P, e = _clip_halfplane(P, np.broadcast_to(np.array(nrm), (N, 2)), np.full(N, -R))
        empty |= e
    return P, empty



def _slabs(Q):
    """Vertical slabs of convex polygons Q (N, V, 2): for slab j between the
    j-th and (j+1)-th smallest vertex abscissa, the lower and upper boundary
    lines evaluated at both ends (max of the bottom edges' supporting lines,
    min of the top edges'). Returns (xa, xb, y0a, y0b, y1a, y1b), each (N, V-1)."""
    xs = np.sort(Q[..., 0], axis=1)
    xa, xb = xs[:, :-1], xs[:, 1:]
    e = np.roll(Q, -1, axis=1) - Q
    bottom = e[..., 0] > 0
    top = e[..., 0] < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(e[..., 0] != 0, e[..., 1] / e[..., 0], 0.0)

    def env(x, which, fn, fill):
        val = Q[:, None, :, 1] + slope[:, None, :] * (x[:, :, None] - Q[:, None, :, 0])
        return fn(np.where(which[:, None, :], val, fill), axis=2)

    y0a, y0b = env(xa, bottom, np.max, -np.inf), env(xb, bottom, np.max, -np.inf)
    y1a, y1b = env(xa, top, np.min, np.inf), env(xb, top, np.min, np.inf)
    y0a = np.where(np.isfinite(y0a), y0a, 0.0)
    y0b = np.where(np.isfinite(y0b), y0b, 0.0)
    y1a = np.maximum(np.where(np.isfinite(y1a), y1a, 0.0), y0a)
    y1b = np.maximum(np.where(np.isfinite(y1b), y1b, 0.0), y0b)
    return xa, xb, y0a, y0b, y1a, y1b


_RHO = np.geomspace(1.05, 80.0, 24)
_NS = np.array([3, 4, 5, 6, 8])
_LEVELS = 14
# a-posteriori pairs of rules, tried in turn (see std_pair_mass_cells)
_CASCADE = ((8, 5), (12, 8), (18, 12))
_N_HI = 8  # largest rule certified a priori
_GUARD = 1.5  # see the resolution guard in std_pair_mass_cells
_GL = {n: np.polynomial.legendre.leggauss(n) for n in range(2, 33)}


def _cell_geometry(c):
    """Bilinear map of trapezoid cells c (M, 6) = (xa, xb, y0a, y0b, y1a, y1b):
    x = xm + hx xi, y = gy0 + gx xi + gy eta + gxy xi eta."""
    xa, xb, y0a, y0b, y1a, y1b = c.T
    xm, hx = 0.5 * (xa + xb), 0.5 * (xb - xa)
    lm, ls = 0.5 * (y0a + y0b), 0.5 * (y0b - y0a)
    um, us = 0.5 * (y1a + y1b), 0.5 * (y1b - y1a)
    return xm, hx, 0.5 * (lm + um), 0.5 * (ls + us), 0.5 * (um - lm), 0.5 * (us - ls)


def _cell_bounds(c, knorm, sd_center, n_edges):
    """A-priori error bounds of n x n tensor Gauss-Legendre on each cell.

    The integrand F(xi, eta) = J phi_2(z) f(z), f(z) = P(u in P'' - K z) with
    u ~ N(0, I), is entire. On the Bernstein ellipses E_rho x E_rho
    (|Re| <= a = (rho + 1/rho)/2, |Im| <= b = (rho - 1/rho)/2):
    |phi_2(z)| <= exp((|Im z|^2 - dmin^2)/2) / (2 pi), dmin the distance of
    the real parts to the origin; |f(z) - c| <= exp(|K|^2 |Im z|^2 / 2) delta,
    with c = 0, delta = Phi(-D) when K Re z stays at distance D outside P'',
    c = 1, delta = (#edges) Phi(-D) when it stays at depth D inside, else
    c = 0, delta = 1 (the signed distance to P'' is 1-Lipschitz). With M the
    resulting bound of |F|, the 1D Gauss-Legendre error is at most
    (64/15) M rho^(-2n) / (rho^2 - 1) (Trefethen, "Approximation Theory and
    Approximation Practice", Thm 19.3), so the tensor rule's is at most
    4 (64/15) M rho^(-2n) / (rho^2 - 1) (two directions, weights summing to
    2). Minimized over a grid of rho.

    Returns (bound (M, len(_NS)), c (M,), delta0 (M,)) where c, delta0 are
    the real-cell (rho = 1) constant and deviation bound.
    """
    xm, hx, gy0, gx, gy, gxy = _cell_geometry(c)
    r = _RHO[None, :]
    a = 0.5 * (r + 1.0 / r)
    b = 0.5 * (r - 1.0 / r)
    col = lambda v: np.abs(v)[:, None]  # noqa: E731
    im2 = (col(hx) * b) ** 2 + ((col(gx) + col(gy)) * b + 2.0 * col(gxy) * a * b) ** 2
    rre = np.sqrt((col(hx) * a) ** 2 + ((col(gx) + col(gy)) * a + col(gxy) * (a * a + b * b)) ** 2)
    dist0 = np.hypot(xm, gy0)[:, None]
    dmin = np.maximum(dist0 - rre, 0.0)
    logJ = np.log(np.maximum(col(hx) * (col(gy) + col(gxy) * a), 1e-300))
    # deviation of f from a constant on the ellipse's real parts
    Dout = sd_center[:, None] - knorm[:, None] * rre
    Din = -sd_center[:, None] - knorm[:, None] * rre
    cst = (Din > 0).astype(float)
    logdelta = np.where(Dout > 0, _log_ndtr_neg(Dout), np.where(Din > 0, np.log(n_edges)[:, None] + _log_ndtr_neg(Din), 0.0))
    base = logJ - math.log(_TWO_PI) + 0.5 * (im2 - dmin**2)
    k2 = (knorm**2)[:, None]
    logM = np.logaddexp(np.where(cst > 0, base, -np.inf), base + 0.5 * k2 * im2 + logdelta)
    logC = math.log(4.0 * 64.0 / 15.0) - np.log(_RHO * _RHO - 1.0)
    logb = logM[:, None, :] + logC[None, None, :] - 2.0 * _NS[None, :, None] * np.log(_RHO)[None, None, :]
    bound = np.exp(np.minimum(np.min(logb, axis=2), 700.0))
    # rho -> 1: the real cell itself
    rre0 = np.sqrt(hx**2 + (np.abs(gx) + np.abs(gy) + np.abs(gxy)) ** 2)
    Do = sd_center - knorm * rre0
    Di = -sd_center - knorm * rre0
    c0 = (Di > 0).astype(float)
    delta0 = np.where(Do > 0, ndtr(-Do), np.where(Di > 0, np.minimum(1.0, n_edges * ndtr(-Di)), 1.0))
    return bound, c0, delta0


def _log_ndtr_neg(x):
    from scipy.special import log_ndtr

    return log_ndtr(-x)


def _cell_weight(c):
    """Share of the tolerance of a cell: its area (children's areas sum to
    their parent's, so the targets of any mesh sum to the pair's share).
    Weighting by the Gaussian's size on the cell was measured slower."""
    xm, hx, gy0, gx, gy, gxy = _cell_geometry(c)
    # (weighting by the cell's exact Gaussian mass, also additive, was
    # measured 10x more inner evaluations on the paper-like workload)
    return np.maximum(4.0 * hx * gy, 0.0)


def _split_cells(c):
    xa, xb, y0a, y0b, y1a, y1b = c.T
    xm = 0.5 * (xa + xb)
    y0m, y1m = 0.5 * (y0a + y0b), 0.5 * (y1a + y1b)
    ma, mb, mm = 0.5 * (y0a + y1a), 0.5 * (y0b + y1b), 0.5 * (y0m + y1m)
    kids = [
        (xa, xm, y0a, y0m, ma, mm),
        (xa, xm, ma, mm, y1a, y1m),
        (xm, xb, y0m, y0b, mm, mb),
        (xm, xb, mm, mb, y1m, y1b),
    ]
    return np.concatenate([np.stack(k, axis=1) for k in kids], axis=0)


def _cell_quads(c):
    """Cells as quadrilaterals (M, 4, 2), ccw."""
    xa, xb, y0a, y0b, y1a, y1b = c.T
    return np.stack([np.stack([xa, y0a], -1), np.stack([xb, y0b], -1), np.stack([xb, y1b], -1), np.stack([xa, y1a], -1)], axis=1)


def std_pair_mass_cells(zs, wt, K, tol):
    """int over polygon zs of phi_2(z) P(u in wt - K z) dz, u ~ N(0, I).

    zs (N, V, 2), wt (N, W, 2) whitened ccw polygons, K (N, 2, 2), tol (N,)
    absolute tolerances. Adaptive mesh of trapezoid cells; each cell is either
    'constant' (f within delta0 of 0 or 1 on it: exact cell mass times the
    constant, error delta0 times the cell mass), or integrated by n x n
    Gauss-Legendre with the smallest n <= 8 whose a-priori bound meets the
    cell's share of tol (tol/2 spread in proportion to area), or by the
    first pair of rules in _CASCADE whose difference meets it; cells that
    none certifies are split in four (up to _LEVELS times).
    """
    N = zs.shape[0]
    R = float(-ndtri(np.min(tol, initial=1e-10) * 1e-3 / 4.0))
    R = min(max(R, 5.0), 37.0)
    trunc = 4.0 * ndtr(-R)  # mass outside the box [-R, R]^2 (union bound)
    Q, empty = _clip_box(zs, R)
    val = np.zeros(N)
    err = np.full(N, trunc)
    knorm_p = np.linalg.norm(K, ord=2, axis=(1, 2))
    nrm, off = _unit_halfplanes(wt)
    nedge = np.sum(np.isfinite(off), axis=1).astype(float)
    # Where the inner probability is provably small: if n_i . K z < b_i - r
    # for an edge (n_i, b_i) of P'', then u + K z in P'' needs n_i . u > r,
    # so f(z) <= Phi(-r). Clip the outer polygon to the preimage
    # Z_r = {z : (K^T n_i) . z >= b_i - r for all i}; the part removed
    # contributes at most Phi(-r) times its Gaussian mass, itself at most
    # the (exact) mass m of the outer polygon. r is chosen so that this
    # is a small part of the tolerance.
    m, me = std_polygon_mass(Q)
    mup = m + me
    small = mup <= 0.25 * tol
    # whole outer polygon negligible: value m/2, error m/2 (0 <= f <= 1)
    if small.any():
        val[small] += 0.5 * m[small]
        err[small] += 0.5 * m[small] + me[small]
        empty = empty | small
    r = -ndtri(np.clip(0.125 * tol / np.maximum(mup, 1e-300), 1e-300, 0.5))
    err += np.where(small, 0.0, ndtr(-r) * mup)
    KT = np.swapaxes(K, 1, 2)
    for j in range(wt.shape[1]):
        okj = np.isfinite(off[:, j])
        nz = np.einsum("nkl,nl->nk", KT, np.where(okj[:, None], nrm[:, j], 0.0))
        cz = np.where(okj, off[:, j] - r, -1.0)
        Q, e = _clip_halfplane(Q, nz, cz)
        empty = empty | e
    slabs = np.stack(_slabs(Q), axis=-1)  # (N, S, 6)
    S = slabs.shape[1]
    owner = np.repeat(np.arange(N), S)
    cells = slabs.reshape(-1, 6)
    area = (cells[:, 1] - cells[:, 0]) * 0.5 * ((cells[:, 4] - cells[:, 2]) + (cells[:, 5] - cells[:, 3]))
    keep = (area > 0) & ~empty[owner]
    cells, owner, area = cells[keep], owner[keep], area[keep]
    total_w = np.bincount(owner, weights=_cell_weight(cells), minlength=N)
    share = 0.5 * tol / np.maximum(total_w, 1e-300)  # tolerance per unit of weight
    groups = {int(n): [] for n in _NS}
    for level in range(_LEVELS + 1):
        if cells.shape[0] == 0:
            break
        last = level == _LEVELS
        xm, hx, gy0, gx, gy, gxy = _cell_geometry(cells)
        center = np.stack([xm, gy0], -1)
        y = np.einsum("mij,mj->mi", K[owner], center)
        sd = np.max(off[owner] - np.einsum("mvk,mk->mv", nrm[owner], y), axis=1)
        bound, c0, delta0 = _cell_bounds(cells, knorm_p[owner], sd, nedge[owner])
        area = (cells[:, 1] - cells[:, 0]) * 0.5 * ((cells[:, 4] - cells[:, 2]) + (cells[:, 5] - cells[:, 3]))
        target = share[owner] * _cell_weight(cells)
        # constant cells: f within delta0 of c0 on the whole (real) cell
        const = delta0 <= 0.25 * target
        if last:
            const |= ~np.any(bound <= target[:, None], axis=1) & (delta0 < 1e-3 * target)
        # budget by magnitude: a cell whose Gaussian mass m times the
        # deviation of f from a constant (0 <= f <= 1 always: constant 1/2,
        # deviation 1/2) is provably below its target needs no nodes
        cm, cme = _fast_std_polygon_mass(_cell_quads(cells))
        half = delta0 >= 0.5
        c0 = np.where(half, 0.5, c0)
        delta0 = np.where(half, 0.5, delta0)
        const |= delta0 * (cm + cme) + cme <= 0.25 * target
        if const.any():
            m, me = cm[const], cme[const]
            np.add.at(val, owner[const], c0[const] * m)
            np.add.at(err, owner[const], delta0[const] * (m + me) + me)
        rest = ~const
        # a-priori certified with a small rule: evaluate later, error = bound
        ok = (bound <= target[:, None]) & (_NS <= _N_HI)[None, :]
        has = ok.any(axis=1) & rest
        nidx = np.argmax(ok, axis=1)
        for j, n in enumerate(_NS):
            sel = has & (nidx == j)
            if sel.any():
                groups[int(n)].append((cells[sel], owner[sel], bound[sel, j], target[sel]))
        # the others: a-posteriori estimate |Q_hi - Q_lo| on this cell
        post = rest & ~has
        if not post.any():
            break
        cp, op, tp = cells[post], owner[post], target[post]
        bpost = bound[post]
        # resolution guard: a rule is only tried when the cell spans at most
        # nh / 3 feature widths (the integrand varies on the scale
        # 1 / (1 + |K|)); this also keeps two under-resolved rules from
        # agreeing by accident
        _, hxp, _, gxp, gyp, gxyp = _cell_geometry(cp)
        scale = np.maximum(np.abs(hxp), np.abs(gxp) + np.abs(gyp) + np.abs(gxyp)) * (1.0 + knorm_p[op])
        pending = np.ones(cp.shape[0], dtype=bool)
        # the rules of _CASCADE chain (each pair's low rule is the previous
        # pair's high rule): keep the values computed per cell and rule
        memo = {}

        def rule(n, sel, cs, os_, ts):
            got = memo.get(n)
            v = np.full(sel.size, np.nan)
            e = np.zeros(sel.size)
            if got is not None:
                v[:] = got[0][sel]
                e[:] = got[1][sel]
            todo = np.isnan(v)
            if todo.any():
                v[todo], e[todo] = _gl_cells(cs[todo], os_[todo], wt, K, n, nrm, off, nedge, 0.1 * ts[todo])
            if got is None:
                got = (np.full(cp.shape[0], np.nan), np.zeros(cp.shape[0]))
                memo[n] = got
            got[0][sel], got[1][sel] = v, e
            return v, e

        for nh, nl in _CASCADE:
            sel = np.flatnonzero(pending & ((scale <= nh / _GUARD) | last))
            if sel.size == 0:
                break
            cs, os_, ts = cp[sel], op[sel], tp[sel]
            vh, eh = rule(nh, sel, cs, os_, ts)
            vl, _ = rule(nl, sel, cs, os_, ts)
            est = np.abs(vh - vl)
            j = np.searchsorted(_NS, nh)
            if j < len(_NS) and _NS[j] == nh:
                est = np.minimum(est, bpost[sel, j])
            acc = (est + eh <= ts) | (last & (nh == _CASCADE[-1][0]))
            if acc.any():
                np.add.at(val, os_[acc], vh[acc])
                np.add.at(err, os_[acc], est[acc] + eh[acc])
            pending[sel[acc]] = False
        acc = ~pending
        split = ~acc
        cells = _split_cells(cp[split])
        owner = np.tile(op[split], 4)
    for n, parts in groups.items():
        if not parts:
            continue
        c = np.concatenate([p[0] for p in parts])
        own = np.concatenate([p[1] for p in parts])
        bnd = np.concatenate([p[2] for p in parts])
        tgt = np.concatenate([p[3] for p in parts])
        v, e = _gl_cells(c, own, wt, K, n, nrm, off, nedge, 0.1 * tgt)
        np.add.at(val, own, v)
        np.add.at(err, own, bnd + e)
    return val, err


def _gl_cells(c, own, wt, K, n, nrm, off, nedge, skip_tol):
    """n x n Gauss-Legendre of phi_2(z) f(z) over each cell (vectorized).

    Nodes whose weight times the Gaussian is below ``skip_tol`` (per cell)
    and nodes where f is provably within 1e-17 of 0 or 1 (K z at distance
    > 8.5 outside P'', or at depth > 8.5 inside it: Phi(-8.5) < 1e-17) are
    not evaluated; what they can contribute is added to the error.
    """
    x, w = _GL[n]
    xm, hx, gy0, gx, gy, gxy = _cell_geometry(c)
    xi = x[None, :, None]
    eta = x[None, None, :]
    X = xm[:, None, None] + hx[:, None, None] * xi + 0.0 * eta
    Y = gy0[:, None, None] + gx[:, None, None] * xi + gy[:, None, None] * eta + gxy[:, None, None] * xi * eta
    J = hx[:, None, None] * (gy[:, None, None] + gxy[:, None, None] * xi)
    W = J * w[None, :, None] * w[None, None, :] * np.exp(-0.5 * (X * X + Y * Y)) / _TWO_PI
    M = c.shape[0]
    Z = np.stack([X, Y], -1).reshape(M, n * n, 2)
    Wf = W.reshape(M, n * n)
    shift = np.einsum("mij,mqj->mqi", K[own], Z)  # (M, n^2, 2): mean of u's target
    sd = np.max(off[own][:, None, :] - np.einsum("mvk,mqk->mqv", nrm[own], shift), axis=2)
    f = np.zeros((M, n * n))
    e = np.zeros(M)
    tiny = np.abs(Wf) <= (skip_tol / (n * n))[:, None]
    # a skipped node contributes W f with 0 <= f <= 1: take W/2, error W/2
    skipped = np.sum(np.where(tiny, np.abs(Wf), 0.0), axis=1)
    e += 0.5 * skipped
    out = (sd > 8.5) & ~tiny
    inn = (sd < -8.5) & ~tiny
    f[inn] = 1.0
    e += np.sum(np.where(out | inn, np.abs(Wf), 0.0), axis=1) * (nedge[own] * ndtr(-8.5))
    ev = ~(tiny | out | inn)
    mi, qi = np.nonzero(ev)
    if mi.size:
        verts = wt[own[mi]] - shift[mi, qi][:, None, :]
        fv, fe = _fast_std_polygon_mass(verts)
        f[mi, qi] = fv
        e += np.bincount(mi, weights=np.abs(Wf[mi, qi]) * fe, minlength=M)
    v = np.sum(np.where(tiny, 0.0, Wf * f), axis=1) + 0.5 * skipped
    e += 64 * _EPS * np.sum(np.abs(Wf), axis=1)
    return v, e

