"""The joint Gaussian mass of two polygons at two correlated steps: the driver.

Whitening and the degenerate cases are handled here; the general case goes
to the compiled kernel (:mod:`trajrisk._ck`: Mehler's series for weak
correlation, Plackett's identity otherwise).
"""

from __future__ import annotations

import numpy as np

from .._linalg import DROP_TAIL, RANK_TOL, ROUNDING_TOL, drop_radius
from .._validate import as_array, check_batch
from .._exact import schur2_accurate, solve2_accurate
from ._frames import (bracket, chol2, clip_halfplane, cov_rank2, eig2_values, inside_closed, small_eig2, unit_halfplanes,
                      whiten2_accurate)
from .._ck import std_pair_mass
from ._polygon import _polygon_mass, std_polygon_mass

__all__ = ["polygon_pair_mass"]


def polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol=1e-10, marginals=None):
    """Joint mass P(x_s in P_s, x_t in P_t) of jointly Gaussian 2D points.

    The paper's p_{st,lm} (Appendix, eq. p_stlm final). With
    x_s = m_s + L_s z (z ~ N(0, I)), x_t | z ~ N(m_t + B z, C),
    B = S_ts L_s^-T, C = S_t - B B^T = L_c L_c^T, both polygons are whitened
    (P_s' in z, P_t' in the conditional frame y = L_c^-1 (x_t - m_t) =
    K z + u, K = L_c^-1 B, u ~ N(0, I)) and the kernel computes
    P(z in P_s', K z + u in P_t').

    Kernel (:mod:`trajrisk._ck`): Plackett's identity turns the 4D
    integral into p_s p_t plus a 1D integral over the correlation, whose
    integrand is a sum over edge pairs of a bivariate density times a
    bivariate rectangle probability (both closed form). Gauss-Kronrod on a
    mesh graded towards full correlation, adaptive bisection; edge pairs and
    nodes that provably cannot matter are skipped with their bound in the
    error. About ten times faster than trajrisk's first kernel, a 2D
    conditioned quadrature (now the test oracle tests/oracles/cell_pairs.py),
    on strongly correlated consecutive steps, with errors around 1e-13.

    Error bound. Rigorous parts: the skipped edge pairs (an a-priori bound
    of the bivariate density over the whole correlation path), skipped
    nodes, and rounding. The quadrature part is the a-posteriori estimate
    |K15 - G7| (or |K7 - G3|) per interval: the error of the lower rule,
    far above that of the Kronrod value returned for an analytic integrand,
    but an estimate, not a proof. In the tests (random pairs from |K| = 0.01
    to 60 against the cell quadrature at 1e-14, separable boxes against
    scipy.integrate, 300 pairs up to correlation 0.9995 against dblquad) the
    measured error never exceeded the reported one.

    Degenerate cases exactly: a zero covariance at either step factorizes
    (indicator times the other mass); a zero conditional covariance makes
    x_t an affine function of z, and p the exact mass of the polygon
    {z in P_s', m_t + B z in P_t} (clipping). Any other singular joint law
    (a rank-one marginal: a robot on rails, or a coordinate without noise;
    or a rank-one conditional covariance) has rank at most 3, and the event
    is a polytope of the space that carries the mass: an interval, a polygon
    or a 3D polytope, each exact (:mod:`._degenerate`).

    Parameters
    ----------
    mean_s, mean_t : array_like, shape (N, 2)
    cov_s, cov_t : array_like, shape (N, 2, 2)
    verts_s, verts_t : array_like, shape (N, V, 2) or (V, 2)
        Counter-clockwise convex polygons (padded by repeating a vertex).
    cross : array_like, shape (N, 2, 2)
        E[(x_s - m_s)(x_t - m_t)^T].
    tol : float or array_like, shape (N,)
        Target absolute error per value; the bound reported is what is
        achieved (normally well below tol).
    marginals : tuple of 4 array_like, shape (N,), optional
        (p_s, err_s, p_t, err_t): the two marginal masses and their error
        bounds, when the caller has them already (saves two polygon masses
        per pair).

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error.
    """
    mean_s, cov_s, verts_s = check_batch(mean_s, cov_s, verts_s, 2, prefix="s: ")
    mean_t, cov_t, verts_t = check_batch(mean_t, cov_t, verts_t, 2, prefix="t: ")
    N = mean_s.shape[0]
    if mean_t.shape[0] != N:
        raise ValueError(f"mean_t: expected {N} rows like mean_s, got {mean_t.shape[0]}")
    cross = as_array(cross, "cross", ndim=3, tail=(2, 2))
    if cross.shape[0] != N:
        raise ValueError(f"cross: expected shape ({N}, 2, 2), got {cross.shape}")
    tol = np.broadcast_to(np.asarray(tol, dtype=float), (N,))
    if not np.all((tol > 0) & np.isfinite(tol)):
        raise ValueError("tol: must be positive numbers")
    if marginals is not None:
        marginals = tuple(np.asarray(m, dtype=float) for m in marginals)
        if len(marginals) != 4 or any(m.shape != (N,) for m in marginals):
            raise ValueError(f"marginals: expected 4 arrays of shape ({N},) (p_s, err_s, p_t, err_t)")
    p, err, _ = _polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol, marginals)
    return p, err


def _polygon_pair_mass(mean_s, cov_s, verts_s, mean_t, cov_t, verts_t, cross, tol, marginals=None):
    """:func:`polygon_pair_mass` on checked arrays (symmetric covariances,
    ccw polygons (N, V, 2), tol (N,)): what event_probabilities calls, its
    inputs validated once upstream.

    Returns
    -------
    p, err : ndarray, shape (N,)
    certified : ndarray of bool, shape (N,)
        Whether ``err`` is a proven bound (closed forms and rigorous
        screening only) rather than one with a quadrature estimate in it.
    """
    N = mean_s.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    certified = np.ones(N, dtype=bool)
    if marginals is None:
        marginals = _polygon_mass(mean_s, cov_s, verts_s) + _polygon_mass(mean_t, cov_t, verts_t)
    rs, _ = cov_rank2(cov_s)
    rt, hit = cov_rank2(cov_t)
    done = np.zeros(N, dtype=bool)
    cond_thin = np.zeros((N, 3))  # (c_lo, w): a thin conditional direction of the pairs with crank 1
    # zero covariance at s: x_s = m_s, independent of x_t
    z = rs == 0
    if z.any():
        ind = inside_closed(mean_s[z], verts_s[z]).astype(float)
        pm, pe = marginals[2][z], marginals[3][z]
        p[z], err[z] = ind * pm, ind * pe
        done |= z
    z = (rt == 0) & ~done
    if z.any():
        ind = inside_closed(mean_t[z], verts_t[z]).astype(float)
        pm, pe = marginals[0][z], marginals[1][z]
        p[z], err[z] = ind * pm, ind * pe
        done |= z
    gen = ~done & (rs == 2) & (rt == 2)
    if gen.any():
        idx = np.flatnonzero(gen)
        l11, l21, l22 = chol2(cov_s[idx])
        # the pairs count no shift of their whitening: compensated solves, each
        # whitened number within a few ulps however ill-conditioned (plain
        # double lost digits like l11 / l22: 1.6e-8 on a pair at 1e11, counted 3e-11)
        zs = whiten2_accurate(verts_s[idx], mean_s[idx], l11, l21, l22)
        # B = S_ts L_s^-T: solve L_s B^T = S_st
        Sst = cross[idx]
        c = lambda x: x[:, None]  # noqa: E731
        bt1, bt2 = solve2_accurate(Sst[:, 0, :], Sst[:, 1, :], 0.0, 0.0, c(l11), c(l21), c(l22))
        B = np.stack([bt1, bt2], axis=1).transpose(0, 2, 1)
        # S_t - B B^T loses digits like 1 / (1 - r^2) near full correlation: in double-double
        C = schur2_accurate(cov_s[idx], cov_t[idx], Sst)
        lo, hi = eig2_values(C)
        scale = np.maximum(hit[idx], 1e-300)
        badc = (lo < -1e-8 * scale) | (hi < -1e-8 * scale)
        if np.any(badc):
            i = int(idx[np.flatnonzero(badc)[0]])
            raise ValueError(f"cross: cross[{i}] is inconsistent with cov_s and cov_t (joint covariance not PSD)")
        crank = np.where(hi <= RANK_TOL * scale, 0, np.where(lo <= RANK_TOL * scale, 1, 2))
        g2 = crank == 2
        if g2.any():
            c11, c21, c22 = chol2(C[g2])
            wt = whiten2_accurate(verts_t[idx[g2]], mean_t[idx[g2]], c11, c21, c22)
            Bg = B[g2]
            k1, k2 = solve2_accurate(Bg[:, 0, :], Bg[:, 1, :], 0.0, 0.0, c(c11), c(c21), c(c22))
            K = np.stack([k1, k2], axis=1)
            sel = idx[g2]
            v2, e2, c2 = std_pair_mass(zs[g2], wt, K, tol[sel], tuple(m[sel] for m in marginals))
            p[sel], err[sel], certified[sel] = v2, e2, c2
            done[idx[g2]] = True
        g1 = crank == 1
        if g1.any():
            # x_t given x_s varies along one line only but for a thin direction w
            # (C's small eigenvalue, accurate: C is in double-double): the pair goes
            # to the joint below with that direction's residual taken out of x_t
            # (x_t' = x_t - w w^T (x_t - E[x_t | x_s]), independent of x_s, so the
            # joint loses c_lo w w^T from its t block) and bracketed by it
            c_lo, _, u = small_eig2(C[g1])
            thin_c = c_lo > ROUNDING_TOL * scale[g1]
            cond_thin[idx[g1][thin_c]] = np.stack([c_lo[thin_c], u[thin_c, 0], u[thin_c, 1]], axis=1)
        g0 = crank == 0
        if g0.any():
            # x_t = m_t + B z (+ e, the conditional covariance C dropped): clip
            # P_s' by A_t (m_t + B z) >= b_t, its offsets moved by +-rho where C is
            # more than rounding (|e| <= rho but for DROP_TAIL): the two masses
            # bracket the one under the law given (._degenerate)
            drop = np.where(hi[g0] > ROUNDING_TOL * scale[g0], np.maximum(hi[g0], 0.0), 0.0)
            rho = drop_radius(drop, 2)
            nrm_t, off_t = unit_halfplanes(verts_t[idx[g0]])
            Bg = B[g0]
            masses = []
            for pad in ((0.0,) if not np.any(rho > 0) else (rho, -rho)):
                Q = zs[g0]
                for j in range(verts_t.shape[1]):
                    okj = np.isfinite(off_t[:, j])
                    nz = np.einsum("nk,nkl->nl", nrm_t[:, j], Bg)
                    cz = np.where(okj, off_t[:, j] + pad - np.einsum("nk,nk->n", nrm_t[:, j], mean_t[idx[g0]]), -1.0)
                    nz = np.where(okj[:, None], nz, 0.0)
                    Q, _ = clip_halfplane(Q, nz, cz)
                masses.append(std_polygon_mass(Q))
            if len(masses) == 1:
                p[idx[g0]], err[idx[g0]] = masses[0]
            else:
                (lo, elo), (up, eup) = masses
                p[idx[g0]], err[idx[g0]] = bracket(lo, elo, up, eup, np.where(rho > 0, DROP_TAIL, 0.0))
            done[idx[g0]] = True
    rest = np.flatnonzero(~done)
    if rest.size:
        # a singular joint law (a rank-one marginal, or x_t a function of x_s
        # plus noise along one line): the event is a polytope of the space that
        # carries the mass
        joint = np.block([[cov_s[rest], cross[rest]], [np.swapaxes(cross[rest], 1, 2), cov_t[rest]]])
        thin = np.zeros((rest.size, 3))
        # a rank-one marginal whose small eigenvalue is more than rounding (from
        # the accurate determinant): the component along that direction w is
        # projected out of x (the joint becomes P J P) and bracketed by its variance
        for side, (cv, rk) in enumerate(((cov_s, rs), (cov_t, rt))):
            lo_m, hi_m, w = small_eig2(cv[rest])
            th = (rk[rest] == 1) & (lo_m > ROUNDING_TOL * hi_m)
            if th.any():
                v = np.zeros((int(th.sum()), 4))
                v[:, 2 * side: 2 * side + 2] = w[th]
                P = np.eye(4) - v[:, :, None] * v[:, None, :]
                joint[th] = P @ joint[th] @ P
                thin[th, side] = lo_m[th]
        c = cond_thin[rest]
        th = c[:, 0] > 0
        if th.any():
            v = np.zeros((int(th.sum()), 4))
            v[:, 2:] = c[th, 1:]
            joint[th] -= c[th, 0][:, None, None] * v[:, :, None] * v[:, None, :]
            thin[th, 2] = c[th, 0]
        p[rest], err[rest] = joint_polytope_mass(
            np.concatenate([mean_s[rest], mean_t[rest]], axis=1), joint, [(verts_s[rest], slice(0, 2)), (verts_t[rest], slice(2, 4))],
            thin,
        )
    return np.clip(p, 0.0, 1.0), err, certified


def polygon_constraints(verts, cols: slice, k: int):
    """Rows (N, V, k) and offsets (N, V) of {x : a.x[cols] >= c} for ccw
    polygons verts (N, V, 2) acting on the coordinates ``cols`` of x in R^k
    (zero-length edges give an empty row, always satisfied)."""
    nrm, off = unit_halfplanes(verts)
    A = np.zeros(verts.shape[:2] + (k,))
    A[..., cols] = np.where(np.isfinite(off)[..., None], nrm, 0.0)
    return A, np.where(np.isfinite(off), off, -1.0)


def joint_polytope_mass(mean, cov, parts, thin=None):
    """P(x in the product of polygons) for x ~ N(mean, cov) with a singular cov
    of rank at most 3 (:func:`._degenerate.degenerate_mass`); rank 4 and more
    gets the free interval of its two marginals instead.

    Parameters
    ----------
    mean : ndarray, shape (N, k)
    cov : ndarray, shape (N, k, k)
    parts : list of (vertices (N, V, 2), slice)
        Each polygon and the coordinates of x it constrains.
    thin : ndarray, shape (N, j), optional
        Variances of components that were taken out of the law asked for to
        give ``cov`` (x = x' + e_1 + ... + e_j, |e_i| normal with these
        variances): bracketed with the directions the rank decision drops.
    """
    from .._linalg import psd_eig
    from ._degenerate import degenerate_mass

    k = mean.shape[1]
    rows = [polygon_constraints(v, c, k) for v, c in parts]
    A = np.concatenate([r[0] for r in rows], axis=1)
    b = np.concatenate([r[1] for r in rows], axis=1)
    lam, U, drop = psd_eig(cov, dropped=True)
    rank = np.count_nonzero(lam > 0, axis=1)
    p = np.zeros(mean.shape[0])
    err = np.zeros(mean.shape[0])
    for r in np.unique(rank):
        i = np.flatnonzero(rank == r)
        if r > 3:
            raise ValueError(f"cov: joint rank {r} is not degenerate (at most 3 here)")
        L = U[i][:, :, k - r:] * np.sqrt(lam[i][:, None, k - r:])
        # the thin directions the rank decision dropped are bracketed, not ignored
        d = drop[i][:, None] if thin is None else np.concatenate([drop[i][:, None], thin[i]], axis=1)
        p[i], err[i] = degenerate_mass(mean[i], L, A[i], b[i], d)
    return p, err
