"""The joint Gaussian mass of three polygons at three correlated 2D steps.

P(x_r in A, x_s in B, x_t in C) by conditioning on one step (the middle one
when its covariance is nonsingular): with x_s = m_s + L z, z ~ N(0, I2),

    P = int_{B'} phi_2(z) g(z) dz,   g(z) = P(x_r in A, x_t in C | x_s = m_s + L z),

B' = L^-1 (B - m_s) the whitened middle polygon, and g the 2D pair mass of
the conditional law (x_r, x_t) | z ~ N(m_Y + M z, S_YY - M M^T),
M = S_Ys L^-T (the pair kernel of :mod:`._pair2d`, compiled). The outer
integral is taken in polar coordinates z = rho (cos th, sin th) around the
origin, where the Gaussian factor is rho exp(-rho^2/2) / (2 pi): B' is cut
at its vertex angles into pieces in which the ray enters through one edge
(or at the origin) and leaves through one edge, rho is truncated at R with
the proven tail P(|z| > R) = exp(-R^2/2), and each piece is integrated by a
tensor Gauss-Kronrod rule (7 x 7 nodes; the embedded 3-point Gauss rule in
each direction gives the error estimate of that direction); while an
item's estimates exceed its tolerance, the cells of smallest estimate are
accepted as long as they add up to half of what is left of it, and the
others are bisected along their worse direction.

Error bound: the tail (proven), the inner pair masses' error bounds
integrated with the rule's weights, the bounds of nodes skipped because the
conditional mass of A or C is provably negligible (proven), and
|K7 x K7 - G3 x K7| + |K7 x K7 - K7 x G3| per cell, each widened by what the
inner errors can move it (sum |w_K - w_G| jac ge over the nodes): an
a-posteriori estimate, so the result is *estimated*, never certified.
"""

from __future__ import annotations

import numpy as np

from scipy.special import ndtr

from .._ck import std_pair_mass, std_polygon_masses
from ._frames import cov_rank2, inside_closed, unit_halfplanes
from ._pair2d import _polygon_pair_mass

__all__ = ["triple_masses"]

# Gauss-Kronrod 3-7 on [-1, 1] (the pair kernel's low rule): 7 Kronrod
# nodes, the 3 Gauss nodes among them; tensor rules over (theta, v)
_XK = (0.9604912687080202, 0.7745966692414834, 0.4342437493468026, 0.0)
_WK = (0.1046562260264673, 0.2684880898683334, 0.4013974147759622, 0.4509165386584741)
_WG = (0.0, 5.0 / 9.0, 0.0, 8.0 / 9.0)
NODES = np.array([-x for x in _XK[:-1]] + list(_XK[::-1]))  # (7,) ascending
WK = np.array(list(_WK[:-1]) + list(_WK[::-1]))
WG = np.array(list(_WG[:-1]) + list(_WG[::-1]))
NQ = NODES.size
_WK2 = np.outer(WK, WK).ravel()
_WGK = np.outer(WG, WK).ravel()
_WKG = np.outer(WK, WG).ravel()
_DWGK = np.abs(_WK2 - _WGK)
_DWKG = np.abs(_WK2 - _WKG)

#: bisection rounds of the adaptive outer quadrature
MAX_ROUNDS = 16


def _pieces(Bz):
    """Cut whitened ccw polygons at their vertex angles.

    Parameters
    ----------
    Bz : ndarray, shape (N, V, 2)

    Returns
    -------
    th0, th1 : ndarray, shape (N, V)
        Angular range of each piece (th1 >= th0; empty pieces have
        ``ok`` False).
    near, far : tuple (normal (N, V, 2), offset (N, V))
        The entry and exit edge lines n . z = b of each piece (offset NaN:
        the ray starts at the origin).
    ok : ndarray of bool, shape (N, V)
    """
    N, V, _ = Bz.shape
    nrm, off = unit_halfplanes(Bz)  # inside: n . z >= off
    ang = np.sort(np.arctan2(Bz[..., 1], Bz[..., 0]), axis=1)
    th0 = ang
    th1 = np.concatenate([ang[:, 1:], ang[:, :1] + 2 * np.pi], axis=1)
    mid = 0.5 * (th0 + th1)
    e = np.stack([np.cos(mid), np.sin(mid)], axis=-1)  # (N, V, 2)
    ne = np.einsum("nkc,npc->npk", nrm, e)  # (N, piece, edge)
    finite = np.isfinite(off)[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = off[:, None, :] / ne
    lower = np.where(finite & (ne > 1e-300), q, -np.inf)
    upper = np.where(finite & (ne < -1e-300), q, np.inf)
    # rays parallel to an edge line: inside it or not at all
    blocked = np.any(finite & (np.abs(ne) <= 1e-300) & (off[:, None, :] > 0), axis=2)
    il = np.argmax(lower, axis=2)
    iu = np.argmin(upper, axis=2)
    lo = np.take_along_axis(lower, il[..., None], 2)[..., 0]
    hi = np.take_along_axis(upper, iu[..., None], 2)[..., 0]
    at_origin = lo <= 0
    ok = (np.maximum(lo, 0.0) < hi) & np.isfinite(hi) & ~blocked & (th1 > th0)
    take = lambda a, i: np.take_along_axis(a, i, 1)  # noqa: E731
    n_near = np.stack([take(nrm[..., c], il) for c in range(2)], axis=-1)
    n_far = np.stack([take(nrm[..., c], iu) for c in range(2)], axis=-1)
    b_near = np.where(at_origin, np.nan, take(off, il))
    b_far = take(off, iu)
    return th0, th1, (n_near, b_near), (n_far, b_far), ok


def _rays(th, n_near, b_near, n_far, b_far, R):
    """Entry and exit radii (clipped to [0, R]) of rays at angles th (..., k)
    through the piece lines of shape (..., 2) and (...)."""
    e = np.stack([np.cos(th), np.sin(th)], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r0 = np.where(np.isnan(b_near)[..., None], 0.0, b_near[..., None] / np.einsum("...c,...kc->...k", n_near, e))
        r1 = b_far[..., None] / np.einsum("...c,...kc->...k", n_far, e)
    r0 = np.clip(np.nan_to_num(r0, nan=0.0), 0.0, R[..., None])
    r1 = np.clip(np.nan_to_num(r1, nan=0.0, posinf=R.max(initial=0.0)), 0.0, R[..., None])
    return e, r0, np.maximum(r1, r0)


def _cell_integrals(cells, law, tol_node):
    """K7 x K7 integrals of phi_2 g over each cell, the error estimates in
    theta and in v (the differences from G3 x K7 and K7 x G3), and the
    error bound of the inner masses integrated with the Kronrod weights.

    cells : dict of arrays (item, th0, th1, v0, v1, n_near, b_near, n_far, b_far, R)
    law : dict of per-item arrays (m_r, M_r, S_r, A, m_t, M_t, S_t, C, X_rt)
    """
    it = cells["item"]
    n = it.size
    hth = 0.5 * (cells["th1"] - cells["th0"])
    th = cells["th0"][:, None] + hth[:, None] * (NODES + 1.0)  # (n, q)
    e, r0, r1 = _rays(th, cells["n_near"], cells["b_near"], cells["n_far"], cells["b_far"], cells["R"])
    hv = 0.5 * (cells["v1"] - cells["v0"])
    v = cells["v0"][:, None] + hv[:, None] * (NODES + 1.0)  # (n, q)
    dr = r1 - r0  # (n, q th)
    rho = r0[:, :, None] + dr[:, :, None] * v[:, None, :]  # (n, th, v)
    jac = (hth * hv)[:, None, None] * dr[:, :, None] * rho * np.exp(-0.5 * rho * rho) / (2 * np.pi)
    z = rho[..., None] * e[:, :, None, :]  # (n, th, v, 2)
    z = z.reshape(n * NQ * NQ, 2)
    jac = jac.reshape(n, NQ * NQ)
    item = np.repeat(it, NQ * NQ)
    # the node tolerances: tol_node where a node's weight is at least the
    # cell's mean, looser in proportion below it, so that the inner errors
    # integrated with the weights stay within tol_node times the cell's mass
    w = jac * _WK2
    mean_w = np.sum(w, axis=1, keepdims=True) / (NQ * NQ)
    with np.errstate(divide="ignore", invalid="ignore"):
        loose = np.where(w > 0, mean_w / w, np.inf)
    tol_nodes = (0.5 * tol_node[it][:, None] * np.maximum(loose, 1.0)).reshape(-1)
    g, ge = _inner(law, item, z, tol_nodes)
    g = g.reshape(n, NQ * NQ)
    ge = ge.reshape(n, NQ * NQ)
    K = np.sum(jac * _WK2 * g, axis=1)
    # the differences of the rules are taken at the computed g: with g off by
    # up to ge per node, each may be off by sum |w_K - w_G| jac ge, added
    jge = jac * ge
    e_th = np.abs(K - np.sum(jac * _WGK * g, axis=1)) + np.sum(_DWGK * jge, axis=1)  # Gauss in theta, Kronrod in v
    e_v = np.abs(K - np.sum(jac * _WKG * g, axis=1)) + np.sum(_DWKG * jge, axis=1)
    inner = np.sum(w * ge, axis=1)
    return K, e_th, e_v, inner


def _inner(law, item, z, tol):
    """g(z) = P(x_r in A, x_t in C | z) and its error bound at the points
    z (n, 2) of items ``item``, each to its tolerance ``tol`` (n,): nodes
    where the conditional mass of A or C is provably below the floor, or
    within twice the node's tolerance, are bounded, not integrated; the others go
    to the compiled pair kernel on polygons whitened once per item and
    translated per node (items whose conditional laws are singular go to
    the pair driver, which handles every degenerate case)."""
    # the separating edge bound of each conditional marginal (polygon_mass_bound):
    # the whitened polygon translated by -E z has the offsets off - n.(E z)
    ub = np.ones(item.size)
    shift = {}
    for key in ("r", "t"):
        d = shift[key] = np.einsum("nij,nj->ni", law["E_" + key][item], z)
        h = np.max(law["b_" + key][item] - np.einsum("nvk,nk->nv", law["n_" + key][item], d), axis=1)
        # padded for the rounding of h and ndtr (relative 1e-12 covers |h| < 40 at a few ulps)
        ub = np.minimum(ub, np.where(h > 0, ndtr(-h) * (1.0 + 1e-12), 1.0))
    ub = np.where(law["generic"][item], ub, 1.0)
    far = (ub <= law["floor"][item]) | (ub <= 2.0 * tol)
    g = 0.5 * np.where(far, ub, 0.0)
    ge = g.copy()
    live = np.flatnonzero(~far & law["generic"][item])
    if live.size:
        k, zl = item[live], z[live]
        zs = law["zs0"][k] - shift["r"][live][:, None, :]
        wt = law["wt0"][k] - np.einsum("nij,nj->ni", law["E_c"][k], zl)[:, None, :]
        ct = law["ct0"][k] - shift["t"][live][:, None, :]
        # the conditional masses to a thousandth of the node's tolerance (each
        # skipped edge within it over the polygon's edges: they enter the
        # pair mass's error as p_c e_a + p_a e_c)
        acc = np.minimum(1e-3 * tol[live] / max(zs.shape[1], ct.shape[1]), 1e-3)
        pa, ea = std_polygon_masses(zs, acc)
        pc, ec = std_polygon_masses(ct, acc)
        g[live], ge[live], _ = std_pair_mass(zs, wt, law["K"][k], tol[live], (pa, ea, pc, ec), screen=False)
    rest = np.flatnonzero(~far & ~law["generic"][item])
    if rest.size:
        k = item[rest]
        m_r = law["m_r"][k] + np.einsum("nij,nj->ni", law["M_r"][k], z[rest])
        m_t = law["m_t"][k] + np.einsum("nij,nj->ni", law["M_t"][k], z[rest])
        g[rest], ge[rest], _ = _polygon_pair_mass(m_r, law["S_r"][k], law["A"][k], m_t, law["S_t"][k], law["C"][k],
                                                  law["X_rt"][k], tol[rest])
    return g, ge


def _whitening(S, P, m, M):
    """Cholesky factor inverse of S (N, 2, 2) applied to polygons P - m and to M."""
    Li = np.linalg.inv(np.linalg.cholesky(S))
    return Li, np.einsum("nij,nvj->nvi", Li, P - m[:, None, :]), Li @ M


def _conditional_law(mean3, cov6, A, B, C):
    """Whitened middle polygon and the law of (x_r, x_t) given z, per item."""
    S_s = cov6[:, 2:4, 2:4]
    L = np.linalg.cholesky(S_s)
    Linv = np.linalg.inv(L)
    Bz = np.einsum("nij,nvj->nvi", Linv, B - mean3[:, None, 1, :])
    Sys = np.concatenate([cov6[:, 0:2, 2:4], cov6[:, 4:6, 2:4]], axis=1)  # (N, 4, 2)
    M = Sys @ np.swapaxes(Linv, 1, 2)
    idx = [0, 1, 4, 5]
    Syy = cov6[:, idx][:, :, idx] - M @ np.swapaxes(M, 1, 2)
    Syy = 0.5 * (Syy + np.swapaxes(Syy, 1, 2))
    law = dict(m_r=mean3[:, 0], M_r=M[:, 0:2], S_r=Syy[:, 0:2, 0:2], A=A, m_t=mean3[:, 2], M_t=M[:, 2:4],
               S_t=Syy[:, 2:4, 2:4], C=C, X_rt=Syy[:, 0:2, 2:4])
    N = mean3.shape[0]
    # the frames of the compiled kernel where every conditional law is nonsingular:
    # x_r | z = m_r(z) + L_r u1, x_t | u1, z = m_t(z) + B u1 + L_c u2
    rr, _ = cov_rank2(law["S_r"])
    rt, _ = cov_rank2(law["S_t"])
    Bm = np.swapaxes(law["X_rt"], 1, 2)  # S_tr, then S_tr L_r^-T
    gen = (rr == 2) & (rt == 2)
    Cc = np.zeros((N, 2, 2))
    if gen.any():
        Lri = np.linalg.inv(np.linalg.cholesky(law["S_r"][gen]))
        Bm[gen] = Bm[gen] @ np.swapaxes(Lri, 1, 2)
        Cc[gen] = law["S_t"][gen] - Bm[gen] @ np.swapaxes(Bm[gen], 1, 2)
        Cc = 0.5 * (Cc + np.swapaxes(Cc, 1, 2))
        rc, _ = cov_rank2(Cc[gen])
        gen[np.flatnonzero(gen)[rc < 2]] = False
    law["generic"] = gen
    for key in ("zs0", "wt0", "ct0"):
        law[key] = np.zeros((N, A.shape[1] if key == "zs0" else C.shape[1], 2))
    for key in ("E_r", "E_c", "E_t", "K"):
        law[key] = np.zeros((N, 2, 2))
    for key, P in (("r", A), ("t", C)):
        law["n_" + key] = np.zeros((N, P.shape[1], 2))
        law["b_" + key] = np.full((N, P.shape[1]), -np.inf)
    if gen.any():
        Lri, law["zs0"][gen], law["E_r"][gen] = _whitening(law["S_r"][gen], A[gen], law["m_r"][gen], law["M_r"][gen])
        Lci, law["wt0"][gen], law["E_c"][gen] = _whitening(Cc[gen], C[gen], law["m_t"][gen], law["M_t"][gen])
        law["K"][gen] = Lci @ Bm[gen]
        _, law["ct0"][gen], law["E_t"][gen] = _whitening(law["S_t"][gen], C[gen], law["m_t"][gen], law["M_t"][gen])
        for key, W0 in (("r", law["zs0"]), ("t", law["ct0"])):
            nrm, off = unit_halfplanes(W0[gen])
            law["n_" + key][gen], law["b_" + key][gen] = nrm, off
    return Bz, law


def triple_masses(mean3, cov6, A, B, C, tol, bound=None):
    """P(x_r in A, x_s in B, x_t in C) for jointly Gaussian 2D points.

    Conditioning on the middle point (on another with a nonsingular
    covariance when the middle one's is singular); see the module docstring
    for the method and its error bound.

    Parameters
    ----------
    mean3 : ndarray, shape (N, 3, 2)
        Means of x_r, x_s, x_t.
    cov6 : ndarray, shape (N, 6, 6)
        Joint covariance of (x_r, x_s, x_t).
    A, B, C : ndarray, shape (N, V, 2)
        Counter-clockwise convex polygons (padded by repeating a vertex).
    tol : ndarray, shape (N,)
        Target absolute error per value.
    bound : ndarray, shape (N,), optional
        A valid upper bound of each mass (e.g. the smallest of its pair
        masses); where no step has a nonsingular covariance and none is
        deterministic, the value is half of it with half of it as error.
        Default 1.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error, containing the a-posteriori estimate
        of the outer quadrature.
    """
    mean3 = np.asarray(mean3, dtype=float)
    cov6 = np.asarray(cov6, dtype=float)
    N = mean3.shape[0]
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (N,)).copy()
    bound = np.ones(N) if bound is None else np.minimum(np.asarray(bound, dtype=float), 1.0)
    polys = [np.asarray(x, dtype=float) for x in (A, B, C)]
    p = np.zeros(N)
    err = np.zeros(N)
    if N == 0:
        return p, err
    ranks = np.stack([cov_rank2(cov6[:, 2 * k : 2 * k + 2, 2 * k : 2 * k + 2])[0] for k in range(3)], axis=1)
    done = np.zeros(N, dtype=bool)
    # a deterministic point factorizes: its indicator times the other two's pair mass
    for k in range(3):
        z = ~done & (ranks[:, k] == 0)
        if z.any():
            i, j = [q for q in range(3) if q != k]
            ind = inside_closed(mean3[z, k], polys[k][z]).astype(float)
            si, sj = slice(2 * i, 2 * i + 2), slice(2 * j, 2 * j + 2)
            v, e, _ = _polygon_pair_mass(mean3[z, i], cov6[z][:, si, si], polys[i][z], mean3[z, j], cov6[z][:, sj, sj],
                                         polys[j][z], cov6[z][:, si, sj], tol[z])
            p[z], err[z] = ind * v, ind * e
            done |= z
    # condition on the middle point, else on the first or last nonsingular one
    pivot = np.where(ranks[:, 1] == 2, 1, np.where(ranks[:, 0] == 2, 0, np.where(ranks[:, 2] == 2, 2, -1)))
    none = ~done & (pivot < 0)
    p[none], err[none] = 0.5 * bound[none], 0.5 * bound[none]
    done |= none
    for k in range(3):
        sel = np.flatnonzero(~done & (pivot == k))
        if sel.size == 0:
            continue
        order = {1: [0, 1, 2], 0: [1, 0, 2], 2: [0, 2, 1]}[k]
        blocks = np.concatenate([[2 * q, 2 * q + 1] for q in order])
        v, e = _conditioned(mean3[sel][:, order], cov6[sel][:, blocks][:, :, blocks],
                            *[polys[q][sel] for q in order], tol[sel])
        p[sel], err[sel] = v, e
    p = np.clip(p, 0.0, bound)
    return p, err


def _conditioned(mean3, cov6, A, B, C, tol):
    """:func:`triple_masses` for items whose middle covariance is nonsingular."""
    N = mean3.shape[0]
    Bz, law = _conditional_law(mean3, cov6, A, B, C)
    # the tail beyond R: P(|z| > R) = exp(-R^2/2) = tol / 8
    tail = tol / 8
    R = np.sqrt(2.0 * np.log(1.0 / tail))
    law["floor"] = 1e-3 * tol
    th0, th1, (nn, bn), (nf, bf), ok = _pieces(Bz)
    item, piece = np.nonzero(ok)
    cells = dict(item=item, th0=th0[item, piece], th1=th1[item, piece], v0=np.zeros(item.size),
                 v1=np.ones(item.size), n_near=nn[item, piece], b_near=bn[item, piece], n_far=nf[item, piece],
                 b_far=bf[item, piece], R=R[item])
    p = np.zeros(N)
    err = tail + law["floor"]  # the tail, and the skipped nodes (weights sum to at most 1)
    tol_node = 0.25 * tol
    for rnd in range(MAX_ROUNDS + 1):
        if cells["item"].size == 0:
            break
        K, e_th, e_v, inner = _cell_integrals(cells, law, tol_node)
        est = e_th + e_v + inner
        it = cells["item"]
        total = np.bincount(it, weights=est, minlength=N) + err
        # per item, the cells of smallest estimate are accepted while they add
        # up to half of what is left of its tolerance; the others are halved
        order = np.lexsort((est, it))
        cum = np.cumsum(est[order])
        first = np.searchsorted(it[order], it[order])  # where each item's run starts
        cum -= cum[first] - est[order][first]
        small = np.zeros(it.size, dtype=bool)
        small[order] = cum <= 0.5 * (tol - err)[it[order]]
        accept = (total[it] <= tol[it]) | small | (rnd == MAX_ROUNDS)
        np.add.at(p, it[accept], K[accept])
        err = err + np.bincount(it[accept], weights=est[accept], minlength=N)
        split = ~accept
        cells = _bisect({k: a[split] for k, a in cells.items()}, (e_th >= e_v)[split])
    return np.maximum(p, 0.0), err


def _bisect(cells, in_theta):
    """Split each cell in two, halving theta where ``in_theta``, else v."""
    if cells["item"].size == 0:
        return cells
    out = {k: np.concatenate([a, a]) for k, a in cells.items()}
    for lo, hi, where in (("th0", "th1", in_theta), ("v0", "v1", ~in_theta)):
        mid = 0.5 * (cells[lo] + cells[hi])
        out[hi][: where.size] = np.where(where, mid, cells[hi])
        out[lo][where.size :] = np.where(where, mid, cells[lo])
    return out
