"""The joint Gaussian mass of two convex 3D polytopes at two correlated steps.

The compiled kernels (:mod:`trajrisk._ck3`): Mehler's expansion with a
proven remainder for weakly correlated steps; for the others Plackett's
identity over facet pairs (as in 2D, one dimension up), each term a
bivariate density times the compiled 2D pair mass of the two facet polygons.
Singular marginal covariances (a coordinate without noise) are integrated on
the space that carries the mass.
"""

from __future__ import annotations

import numpy as np

from .._ck3 import pair_masses
from .._validate import as_array, check_batch
from ._polytope3d import _polytope_mass_3d, as_polytope

__all__ = ["polytope_pair_mass_3d"]

def polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=1e-10, marginals=None):
    """Joint mass P(x_s in P_s, x_t in P_t) of jointly Gaussian 3D points.

    Mehler's expansion (certified) where the steps are weakly correlated;
    otherwise Plackett's identity as in 2D, one dimension up: p_s p_t plus
    a 1D integral over the correlation of a sum over facet pairs of a
    bivariate density times the 2D pair mass of the two facet polygons under
    the conditional law of their tangential coordinates. Error: the
    a-priori bound of the skipped facet pairs, the inner errors, and the
    a-posteriori Gauss-Kronrod estimate. Singular marginal covariances: the
    exact mass on the space that carries it (:func:`_singular_pairs`).

    Cost: ``python benchmarks/bench_ck3.py``.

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
    """:func:`polytope_pair_mass_3d` on checked arrays; returns (p, err, certified).

    The batch seen as the steps of a trajectory (s: the first N, t: the
    next N) for :func:`trajrisk._ck3.pair_masses`.
    """
    ps, es, pt, et = (np.asarray(m, dtype=float) for m in marginals)
    N = ps.shape[0]
    k = np.arange(N)
    pl = np.zeros((2 * N, 2))
    el = np.zeros((2 * N, 2))
    pl[k, 0], el[k, 0], pl[N + k, 1], el[N + k, 1] = ps, es, pt, et
    return pair_masses_3d(np.concatenate([mean_s, mean_t]), np.concatenate([cov_s, cov_t]), (polytope_s, polytope_t),
                          k, N + k, np.zeros(N, dtype=np.intp), np.ones(N, dtype=np.intp), cross, tol, pl, el)


def pair_masses_3d(mean, cov, obstacles, s, t, l, m, cross, tol, pl, el, progress=None):
    """P(x_s in obstacle l, x_t in obstacle m) for a batch of (s, t, l, m).

    The compiled kernels (:func:`trajrisk._ck3.pair_masses`: Mehler's
    expansion, certified, for weakly correlated pairs; Plackett's identity
    over facet pairs for the others), and for pairs with a singular marginal
    covariance the exact masses of :func:`_singular_pairs` (the free interval
    [max(0, p_s + p_t - 1), min(p_s, p_t)] where even those do not apply).

    Parameters
    ----------
    mean : ndarray, shape (T+1, 3)
    cov : ndarray, shape (T+1, 3, 3)
    obstacles : sequence of Polytope
    s, t, l, m : ndarray of int, shape (K,)
    cross : ndarray, shape (K, 3, 3)
    tol : ndarray, shape (K,)
    pl, el : ndarray, shape (T+1, L)
        Obstacle masses and their error bounds.
    progress : callable(done, total), optional

    Returns
    -------
    p, err : ndarray, shape (K,)
    certified : ndarray of bool, shape (K,)
    """
    cert_singular = {}

    def singular(i):
        a, b = obstacles[l[i[0]]], obstacles[m[i[0]]]
        ss, tt = s[i], t[i]
        ps, pse, pt, pte = pl[ss, l[i]], el[ss, l[i]], pl[tt, m[i]], el[tt, m[i]]
        lo, hi = np.maximum(0.0, ps + pt - 1.0), np.minimum(ps, pt)
        v, e = 0.5 * (lo + hi), 0.5 * (hi - lo) + pse + pte
        ve, ee, exact = _singular_pairs(mean[ss], cov[ss], a, mean[tt], cov[tt], b, cross[i], tol[i])
        v[exact], e[exact] = ve[exact], ee[exact]
        cert_singular.update(zip(i.tolist(), exact.tolist()))
        return v, e

    p, err, cert = pair_masses(mean, cov, obstacles, s, t, l, m, cross, tol, pl, el, singular, progress)
    for i, exact in cert_singular.items():
        cert[i] = True  # exact masses, or the free interval: both rigorous
    return np.clip(p, 0.0, 1.0), err, cert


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
    lam, U, drop = psd_eig(joint, dropped=True)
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
            # the thin directions the rank decision dropped are bracketed, not ignored
            p[i], err[i] = degenerate_mass(mean[i], L, A[i], b[i], drop[i])
            exact[i] = True
    ls, Us, drop_s = psd_eig(cov_s, dropped=True)
    lt, Ut, drop_t = psd_eig(cov_t, dropped=True)
    two = (rank == 4) & (np.count_nonzero(ls > 0, axis=1) == 2) & (np.count_nonzero(lt > 0, axis=1) == 2)
    # (sections by the planes ignore a thin third direction: such pairs keep the free interval)
    two &= (drop_s == 0) & (drop_t == 0)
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
