"""The joint Gaussian mass of two convex 3D polytopes at two correlated steps.

Plackett's identity over facet pairs (as in 2D, :mod:`._plackett`, one
dimension up): each term is a bivariate density times the 2D pair mass of
the two facet polygons (:mod:`._pair2d`), so this is a nested quadrature.
"""

from __future__ import annotations

import numpy as np

from .._linalg import RANK_TOL
from .._validate import as_array, check_batch
from ..screening import greedy_skip
from ._frames import EPS, TWO_PI
from ._pair2d import polygon_pair_mass
from ._plackett import _LEVELS, _SCREEN_FRAC, _SKIP_FRAC, _TARGET_FRAC, W7, W15, X15, _graded_mesh, _min_quadratic
from ._polytope3d import _polytope_mass_3d, as_polytope

__all__ = ["polytope_pair_mass_3d"]

_GRADE_3D = 2.0  # initial breaks at lam = 1 - 2^(-GRADE k) (3D: in lam, not theta)
_INNER_CHUNK_3D = 512  # inner pair masses per call of the 2D kernel


def _facet_frames(polytope):
    """Outward unit normals (F, 3), offsets (F,) (a.x <= offset inside),
    tangent bases (F, 3, 2) and facet polygons (F, Vmax, 2) of a polytope."""
    f = polytope.facets
    return -polytope.A, -polytope.b, f.bases, f.polygons


_CHUNK_3D = 32  # values per call of the 3D pair kernel


def polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=1e-10, marginals=None):
    """Joint mass P(x_s in P_s, x_t in P_t) of jointly Gaussian 3D points.

    Plackett's identity as in 2D (:mod:`._plackett`), one dimension
    up: p_s p_t plus a 1D integral over the correlation of a sum over facet
    pairs of a bivariate density times the 2D pair mass
    (:func:`polygon_pair_mass`) of the two facet polygons under the
    conditional law of their tangential coordinates. Error: the a-priori
    bound of the skipped facet pairs, the inner errors, and the
    a-posteriori Gauss-Kronrod estimate. Where a marginal covariance is
    singular the free (Frechet) interval [max(0, p_s + p_t - 1), min(p_s, p_t)]
    is returned instead (value its midpoint, error its half-width): valid for
    any correlation, but loose.

    Cost: the inner pair masses make this a nested quadrature: per pair of
    steps, from 0.02 s (the 3D ground robot of benchmarks/bench_3d.py, tol
    1e-10) to 1.5 s (its wide, strongly correlated hard case; 0.4 s at 1e-6),
    against milliseconds for a whole 2D trajectory.

    Parameters
    ----------
    mean_s, mean_t : array_like, shape (N, 3)
    cov_s, cov_t : array_like, shape (N, 3, 3)
    polytope_s, polytope_t : Polytope or array_like, shape (V, 3)
    cross : array_like, shape (N, 3, 3)
        E[(x_s - m_s)(x_t - m_t)^T].
    tol : float or array_like, shape (N,)
        Target absolute error per value.
    marginals : tuple of 4 array_like, shape (N,), optional
        (p_s, err_s, p_t, err_t) when the caller has them already.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    polytope_s, polytope_t = as_polytope(polytope_s, 3), as_polytope(polytope_t, 3)
    mean_s, cov_s, _ = check_batch(mean_s, cov_s, polytope_s.vertices, 3, prefix="s: ")
    mean_t, cov_t, _ = check_batch(mean_t, cov_t, polytope_t.vertices, 3, prefix="t: ")
    N = mean_s.shape[0]
    if mean_t.shape[0] != N:
        raise ValueError(f"mean_t: expected {N} rows like mean_s, got {mean_t.shape[0]}")
    cross = as_array(cross, "cross", ndim=3, shape=(N, 3, 3))
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (N,))
    if not np.all((tol > 0) & np.isfinite(tol)):
        raise ValueError("tol: must be positive numbers")
    if marginals is None:
        marginals = _polytope_mass_3d(mean_s, cov_s, polytope_s) + _polytope_mass_3d(mean_t, cov_t, polytope_t)
    p, err, _ = _polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol, marginals)
    return p, err


def _polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol, marginals):
    """:func:`polytope_pair_mass_3d` on checked arrays; returns (p, err, certified)."""
    ps, es, pt, et = (np.asarray(m, dtype=float) for m in marginals)
    N = ps.shape[0]
    certified = np.ones(N, dtype=bool)
    lo = np.maximum(0.0, ps + pt - 1.0)
    hi = np.minimum(ps, pt)
    p = 0.5 * (lo + hi)
    err = 0.5 * (hi - lo) + es + et

    def pd(S):
        lam = np.linalg.eigvalsh(S)
        return lam[:, 0] > RANK_TOL * np.maximum(lam[:, -1], 1e-300)

    ok = pd(cov_s) & pd(cov_t)
    if ok.any():
        joint = np.block([[cov_s[ok], cross[ok]], [np.swapaxes(cross[ok], 1, 2), cov_t[ok]]])
        jl = np.linalg.eigvalsh(0.5 * (joint + np.swapaxes(joint, 1, 2)))
        if np.any(jl[:, 0] < -1e-8 * np.maximum(jl[:, -1], 1e-300)):
            i = int(np.flatnonzero(ok)[np.flatnonzero(jl[:, 0] < -1e-8 * np.maximum(jl[:, -1], 1e-300))[0]])
            raise ValueError(f"cross: cross[{i}] is inconsistent with cov_s and cov_t (joint covariance not PSD)")
        idx = np.flatnonzero(ok)
        certified[idx] = False
        # in chunks of _CHUNK_3D values: the kernel's work arrays grow with
        # values x facet pairs x nodes (x the inner 2D kernel's)
        for k in range(0, idx.size, _CHUNK_3D):
            i = idx[k : k + _CHUNK_3D]
            v, e = pair_mass_plackett_3d(
                mean_s[i], cov_s[i], polytope_s, mean_t[i], cov_t[i], polytope_t, cross[i], tol[i], (ps[i], es[i], pt[i], et[i]),
            )
            p[i], err[i] = np.clip(v, 0.0, 1.0), e
    if not ok.all():
        bad = np.flatnonzero(~ok)
        v, e, exact = _singular_pairs(mean_s[bad], cov_s[bad], polytope_s, mean_t[bad], cov_t[bad], polytope_t, cross[bad], tol[bad])
        p[bad[exact]], err[bad[exact]] = v[exact], e[exact]
        certified[bad[~exact]] = True  # the free interval: rigorous
    return p, err, certified


def _section(polytope, mean, U):
    """The polygon {y in R^2 : mean + U y in polytope} (N, V, 2), ccw, for
    planes through ``mean`` (N, 3) spanned by the orthonormal columns of U (N, 3, 2)."""
    from ._degenerate import _R
    from ._frames import clip_halfplane

    A, b = polytope.A, polytope.b
    N = mean.shape[0]
    P = np.broadcast_to(np.array([[-_R, -_R], [_R, -_R], [_R, _R], [-_R, _R]]), (N, 4, 2)).copy()
    G = np.einsum("mk,nkr->nmr", A, U)  # (N, M, 2)
    h = b[None, :] - mean @ A.T
    nrm = np.linalg.norm(G, axis=2)
    for j in range(A.shape[0]):
        live = nrm[:, j] > 1e-12
        unit = np.where(live[:, None], G[:, j] / np.where(live, nrm[:, j], 1.0)[:, None], 0.0)
        c = np.where(live, h[:, j] / np.where(live, nrm[:, j], 1.0), np.where(h[:, j] <= 0, -np.inf, np.inf))
        P, _ = clip_halfplane(P, unit, np.clip(c, -2 * _R, 2 * _R))
    return P


def _singular_pairs(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol):
    """Pairs whose marginal covariances are singular (a coordinate without
    noise): the event is a polytope of the space that carries the mass when
    the joint rank is at most 3 (:mod:`._degenerate`); with two rank-2
    marginals (each step on its own plane) it is the 2D pair mass of the two
    sections. Returns (p, err, exact); rows not exact get no value (the
    caller keeps the free interval)."""
    from .._linalg import psd_eig
    from ._degenerate import degenerate_mass
    from ._pair2d import _polygon_pair_mass

    N = mean_s.shape[0]
    p, err = np.zeros(N), np.zeros(N)
    exact = np.zeros(N, dtype=bool)
    joint = np.block([[cov_s, cross], [np.swapaxes(cross, 1, 2), cov_t]])
    lam, U = psd_eig(joint)
    rank = np.count_nonzero(lam > 0, axis=1)
    mean = np.concatenate([mean_s, mean_t], axis=1)
    A = np.zeros((N, len(polytope_s.b) + len(polytope_t.b), 6))
    A[:, : len(polytope_s.b), :3] = polytope_s.A
    A[:, len(polytope_s.b):, 3:] = polytope_t.A
    b = np.broadcast_to(np.concatenate([polytope_s.b, polytope_t.b]), A.shape[:2])
    for r in range(4):
        i = np.flatnonzero(rank == r)
        if i.size:
            L = U[i][:, :, 6 - r:] * np.sqrt(lam[i][:, None, 6 - r:])
            p[i], err[i] = degenerate_mass(mean[i], L, A[i], b[i])
            exact[i] = True
    ls, Us = psd_eig(cov_s)
    lt, Ut = psd_eig(cov_t)
    two = (rank == 4) & (np.count_nonzero(ls > 0, axis=1) == 2) & (np.count_nonzero(lt > 0, axis=1) == 2)
    i = np.flatnonzero(two)
    if i.size:
        Bs, Bt = Us[i][:, :, 1:], Ut[i][:, :, 1:]  # the planes' orthonormal bases (eigh is ascending)
        Ps, Pt = _section(polytope_s, mean_s[i], Bs), _section(polytope_t, mean_t[i], Bt)
        cs = np.swapaxes(Bs, 1, 2) @ cov_s[i] @ Bs
        ct = np.swapaxes(Bt, 1, 2) @ cov_t[i] @ Bt
        cst = np.swapaxes(Bs, 1, 2) @ cross[i] @ Bt
        z = np.zeros((i.size, 2))
        p[i], err[i], _ = _polygon_pair_mass(z, 0.5 * (cs + np.swapaxes(cs, 1, 2)), Ps, z, 0.5 * (ct + np.swapaxes(ct, 1, 2)), Pt, cst, tol[i])
        exact[i] = True
    return p, err, exact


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
