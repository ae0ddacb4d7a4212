"""The numpy 3D pair kernel that the compiled one (trajrisk._ck3) replaced:
Plackett's identity over facet pairs, each term the 2D pair mass of the two
facet polygons (a nested quadrature). Kept as a reference for the tests."""

from __future__ import annotations

import numpy as np

from trajrisk.gaussian import polygon_pair_mass
from trajrisk.gaussian._frames import EPS, TWO_PI
from trajrisk.screening import greedy_skip

from oracles.plackett_numpy import _LEVELS, _SCREEN_FRAC, _SKIP_FRAC, _TARGET_FRAC, W7, W15, X15, _graded_mesh, _min_quadratic

_GRADE_3D = 2.0  # initial breaks at lam = 1 - 2^(-GRADE k) (3D: in lam, not theta)
_INNER_CHUNK_3D = 512  # inner pair masses per call of the 2D kernel


def _facet_frames(polytope):
    f = polytope.facets
    return -polytope.A, -polytope.b, f.bases, f.polygons


def pair_mass_plackett_3d(mean_s, cov_s, fac_s, mean_t, cov_t, fac_t, cross, tol, marginals):
    """P(x_s in P_s, x_t in P_t) for jointly Gaussian 3D points, by the same
    identity one dimension up: the edges become facets, and the rectangle
    probability of the 2D kernel a 2D *pair* probability of the two facet
    polygons under the conditional law of the four tangential coordinates,
    computed by :func:`._pair2d.polygon_pair_mass`:

        P = p_s p_t + sum_{i, j} (a_i^T C b_j) int_0^1 f_y(alpha_i, beta_j)
            P(w_s in F_i, w_t in G_j | y) dlam.

    Gauss-Kronrod (7, 15) on the graded mesh, bisected where |K15 - G7|
    exceeds the interval's share of ``tol``; the inner pair masses are asked
    for an error that keeps their weighted sum within a fifth of it.

    Parameters
    ----------
    mean_s, mean_t : ndarray, shape (N, 3)
    cov_s, cov_t : ndarray, shape (N, 3, 3), positive definite
    fac_s, fac_t : Polytope
        The two polytopes (their cached facets are used).
    cross : ndarray, shape (N, 3, 3)
    tol : ndarray, shape (N,)
    marginals : tuple of 4 ndarray, shape (N,)
        (p_s, err_s, p_t, err_t).

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    N = mean_s.shape[0]
    a, al, Ta, FA = _facet_frames(fac_s)
    b, be, Tb, FB = _facet_frames(fac_t)
    ps, pse, pt, pte = marginals
    val = ps * pt
    err = pse * pt + pte * ps + pse * pte + 4 * EPS
    v1 = np.einsum("ik,nkl,il->ni", a, cov_s, a)  # (N, Fa)
    v2 = np.einsum("jk,nkl,jl->nj", b, cov_t, b)
    c = np.einsum("ik,nkl,jl->nij", a, cross, b)  # a^T C b
    my1 = mean_s @ a.T
    my2 = mean_t @ b.T
    A1 = (al[None, :] - my1) / np.sqrt(v1)
    B1 = (be[None, :] - my2) / np.sqrt(v2)
    V12 = v1[:, :, None] * v2[:, None, :]
    r = c / np.sqrt(V12)
    # a-priori bound per facet pair, as in 2D
    live = np.abs(r) > 0
    ln, la, lb = np.nonzero(live)
    Qmin = _min_quadratic(A1[ln, la], B1[ln, lb], r[ln, la, lb])
    bound = np.zeros(c.shape)
    cl_ = c[ln, la, lb]
    bound[ln, la, lb] = np.abs(cl_) * np.exp(-0.5 * Qmin) / (TWO_PI * np.sqrt(np.maximum(V12[ln, la, lb] - cl_ * cl_, 1e-300)))
    skip = greedy_skip(bound.reshape(N, -1), _SCREEN_FRAC * tol).reshape(c.shape)
    err += np.sum(np.where(skip, bound, 0.0), axis=(1, 2))
    pi, ii, jj = np.nonzero(live & ~skip)
    if pi.size == 0:
        return val, err
    # graded mesh from the largest canonical correlation
    Ls, Lt = np.linalg.cholesky(cov_s), np.linalg.cholesky(cov_t)
    Kc = np.linalg.solve(Ls, np.swapaxes(np.linalg.solve(Lt, np.swapaxes(cross, 1, 2)), 1, 2))
    rmax = np.minimum(np.linalg.norm(Kc, ord=2, axis=(1, 2)), 1.0 - 1e-15)
    rows, lo, hi, DE = _graded_mesh(1.0 - rmax, pi, _GRADE_3D)
    nE = np.bincount(pi, minlength=N)
    target = _TARGET_FRAC * tol[pi[rows]] / (nE[pi[rows]] * DE[rows])
    # per facet pair: blocks of the joint law of y = (a.x_s, b.x_t), w = (T^T x_s, S^T x_t)
    n_, TA, TB = pi, Ta[ii], Tb[jj]  # (E, 3, 2)
    Sa, St_, Cn = cov_s[n_], cov_t[n_], cross[n_]
    aa, bb = a[ii], b[jj]
    blk = dict(
        v1=v1[n_, ii], v2=v2[n_, jj], c=c[n_, ii, jj],
        dy=np.stack([al[ii] - my1[n_, ii], be[jj] - my2[n_, jj]], axis=1),  # (alpha, beta) - mu_y
        mw=np.concatenate([np.einsum("eki,ek->ei", TA, mean_s[n_]), np.einsum("eki,ek->ei", TB, mean_t[n_])], axis=1),
        wss=np.einsum("eki,ekl,elj->eij", TA, Sa, TA), wtt=np.einsum("eki,ekl,elj->eij", TB, St_, TB),
        wst=np.einsum("eki,ekl,elj->eij", TA, Cn, TB),  # times lam
        wy_s1=np.einsum("eki,ekl,el->ei", TA, Sa, aa), wy_s2=np.einsum("eki,ekl,el->ei", TA, Cn, bb),  # 2nd times lam
        wy_t1=np.einsum("eki,elk,el->ei", TB, Cn, aa), wy_t2=np.einsum("eki,ekl,el->ei", TB, St_, bb),  # 1st times lam
    )
    for level in range(_LEVELS + 1):
        vK, est = _interval_rule_3d(blk, FA[ii], FB[jj], rows, lo, hi, target)
        acc = (est <= target) | (level == _LEVELS)
        owner = pi[rows[acc]]
        val += np.bincount(owner, weights=vK[acc], minlength=N)
        err += np.bincount(owner, weights=est[acc], minlength=N)
        if acc.all():
            break
        sp = ~acc
        mid = 0.5 * (lo[sp] + hi[sp])
        lo, hi = np.concatenate([lo[sp], mid]), np.concatenate([mid, hi[sp]])
        rows = np.tile(rows[sp], 2)
        target = np.tile(0.5 * target[sp], 2)
    return val, err


def _interval_rule_3d(blk, FA, FB, rows, lo, hi, target):
    """K15 value and |K15 - G7| (+ inner errors, skipped nodes) per interval, 3D."""
    half = 0.5 * (hi - lo)
    lam = (0.5 * (hi + lo))[:, None] + half[:, None] * X15[None, :]
    v1, v2, cE = blk["v1"][rows][:, None], blk["v2"][rows][:, None], blk["c"][rows][:, None]
    dy = blk["dy"][rows]
    cl = lam * cE
    det = v1 * v2 - cl * cl
    A_, B_ = dy[:, 0:1], dy[:, 1:2]
    Qf = (v2 * A_ * A_ - 2.0 * cl * A_ * B_ + v1 * B_ * B_) / det
    g = cE * np.exp(-0.5 * Qf) / (TWO_PI * np.sqrt(det))
    wk = half[:, None] * W15[None, :]
    gw = np.abs(g) * wk
    R = np.full(lam.shape, 0.5)
    Rerr = 0.5 * gw
    cand = gw > (_SKIP_FRAC / 15.0) * target[:, None]
    mi, qi = np.nonzero(cand)
    if mi.size:
        e = rows[mi]
        lm = lam[mi, qi]
        # Sigma_wy (M, 4, 2) and Sigma_yy^-1 (M, 2, 2)
        Swy = np.zeros((mi.size, 4, 2))
        Swy[:, :2, 0] = blk["wy_s1"][e]
        Swy[:, :2, 1] = lm[:, None] * blk["wy_s2"][e]
        Swy[:, 2:, 0] = lm[:, None] * blk["wy_t1"][e]
        Swy[:, 2:, 1] = blk["wy_t2"][e]
        dm = det[mi, qi]
        Yi = np.empty((mi.size, 2, 2))
        Yi[:, 0, 0] = blk["v2"][e] / dm
        Yi[:, 1, 1] = blk["v1"][e] / dm
        Yi[:, 0, 1] = Yi[:, 1, 0] = -cl[mi, qi] / dm
        G_ = Swy @ Yi  # (M, 4, 2)
        mean = blk["mw"][e] + np.einsum("mij,mj->mi", G_, blk["dy"][e])
        Sww = np.zeros((mi.size, 4, 4))
        Sww[:, :2, :2] = blk["wss"][e]
        Sww[:, 2:, 2:] = blk["wtt"][e]
        Sww[:, :2, 2:] = lm[:, None, None] * blk["wst"][e]
        Sww[:, 2:, :2] = np.swapaxes(Sww[:, :2, 2:], 1, 2)
        cov = Sww - G_ @ np.swapaxes(Swy, 1, 2)
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        itol = np.maximum(0.2 * target[mi] / (15.0 * gw[mi, qi]), 1e-14)
        # in batches: the 2D kernel's work arrays grow with the batch
        for k in range(0, mi.size, _INNER_CHUNK_3D):
            c_ = slice(k, k + _INNER_CHUNK_3D)
            ec = e[c_]
            Rv, Re = polygon_pair_mass(mean[c_, :2], cov[c_, :2, :2], FA[ec], mean[c_, 2:], cov[c_, 2:, 2:], FB[ec], cov[c_, :2, 2:], itol[c_])
            R[mi[c_], qi[c_]] = Rv
            Rerr[mi[c_], qi[c_]] = gw[mi[c_], qi[c_]] * Re
    gR = g * R
    vK = np.sum(gR * wk, axis=1)
    vG = np.sum(gR * (half[:, None] * W7[None, :]), axis=1)
    est = np.abs(vK - vG) + np.sum(Rerr, axis=1) + 16 * EPS * np.sum(gw, axis=1)
    return vK, est
