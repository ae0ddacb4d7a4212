"""Compiled 3D Gaussian kernels: polytope masses p_t and pair masses p_st.

* :func:`polytope_mass` -- P(x in P) for a batch of 3D Gaussians and one
  convex polytope, by a double fan of cones reducing it to 1D integrals of
  products of normal probabilities (:mod:`trajrisk._ck3._mass3`), relative
  accuracy about 1e-15 per term and far in the tail.
* :func:`hermite_moments` -- the Hermite moment tensors of a polytope under
  each Gaussian, by the divergence theorem, facet and edge recurrences
  (:mod:`trajrisk._ck3._mehler3`).
* :func:`pair_mass_mehler` -- P(x_s in A, x_t in B) of jointly Gaussian steps
  by Mehler's expansion with a rigorous truncation bound.

The facet/vertex incidence of a polytope is invariant under the affine
whitening maps, so it is computed once per polytope
(:attr:`trajrisk.geometry.Polytope.facets`, seen here as a :class:`Topology`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._exact import two_product, two_sum
from .._linalg import RANK_TOL
from .._ck._work2d import kernel_target
from . import _mass3, _mehler3, _plackett3

__all__ = ["Topology", "topology", "facet_slack", "polytope_mass", "hermite_moments", "mehler_order", "pair_mass_mehler", "pair_mass_plackett", "pair_masses"]


@dataclass(frozen=True, eq=False)
class Topology:
    """Facet/vertex incidence of a convex 3D polytope ``{x : A x >= b}``.

    Attributes
    ----------
    vertices : ndarray, shape (V, 3)
    A : ndarray, shape (F, 3)
        Inward unit normals.
    b : ndarray, shape (F,)
    fstart : ndarray of int32, shape (F + 1,)
    fvert : ndarray of int32, shape (fstart[-1],)
        Vertices of facet f, ``fvert[fstart[f]:fstart[f + 1]]``,
        counter-clockwise about its outward normal -A[f].
    edges : ndarray of int32, shape (E, 2)
        The polytope's edges (vertex pairs, i < j).
    fedge : ndarray of int32, shape (fstart[-1],)
        The edge from ``fvert[k]`` to the next vertex of its facet.
    """

    vertices: np.ndarray
    A: np.ndarray
    b: np.ndarray
    fstart: np.ndarray
    fvert: np.ndarray
    edges: np.ndarray
    fedge: np.ndarray


def topology(polytope) -> Topology:
    """:class:`Topology` of a :class:`trajrisk.geometry.Polytope`, from its
    cached facets (computed once per polytope)."""
    f = polytope.facets
    return Topology(polytope.vertices, polytope.A, polytope.b, f.fstart, f.fvert, f.edges.astype(np.int32), f.fedge)


def facet_slack(top: Topology) -> np.ndarray:
    """How far each facet's plane {a . x = b} may lie from the polytope's own
    vertices on it, along its unit normal: the largest |a . v - b| over them,
    the residual summed in double-double (Dekker's products, so an exact
    facet, a box's, has a slack of 8 eps^2 |b| at most), rounded up. Facets
    and vertices are each rounded, and a thin polytope's facets tilt by more
    than an ulp of its size: the mass kernel counts this (``mass3_batch``).

    Returns
    -------
    slack : ndarray, shape (F,)
    """
    F = top.A.shape[0]
    owner = np.repeat(np.arange(F), np.diff(top.fstart))
    v = top.vertices[top.fvert]
    a = top.A[owner]
    # a . v - b in double-double (error-free products and sums), so that an
    # exact facet (a box's) has no slack at all
    hi, lo = -top.b[owner], np.zeros(owner.size)
    for k in range(3):
        p, e = two_product(a[:, k], v[:, k])
        hi, s = two_sum(hi, p)
        lo = lo + s + e
    scale = np.abs(a * v).sum(axis=1) + np.abs(top.b[owner])
    res = np.abs(hi + lo) * (1.0 + 4.0 * _EPS) + 8.0 * _EPS**2 * scale
    out = np.zeros(F)
    np.maximum.at(out, owner, res)
    return out


def polytope_mass(mean, cov, polytope, skip: float = 1e-300):
    """P(x in polytope) for x ~ N(mean[i], cov[i]), positive definite covariances.

    The double fan of :mod:`trajrisk._ck3._mass3`: each (facet, edge) term a
    1D integral of a product of normal tail probabilities, integrated by
    adaptive Gauss-Kronrod to 1e-15 relative.

    Parameters
    ----------
    mean : array_like, shape (N, 3)
    cov : array_like, shape (N, 3, 3)
        Positive definite (rank-deficient ones: :func:`trajrisk.gaussian.polytope_mass_3d`).
    polytope : Polytope
    skip : float
        Pieces (cone of a facet, wedge of an edge) whose rigorous upper bound
        is at most ``skip`` are not integrated; their bound goes into ``err``.

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Error estimate: QUADPACK's estimate per panel, the rounding of every
        term, and the rigorous tail and skipping bounds.
    """
    top = topology(polytope)
    mean = np.ascontiguousarray(mean, dtype=float)
    cov = np.ascontiguousarray(cov, dtype=float)
    p, err = _mass3.mass3_batch(mean, cov, top.vertices, top.A, top.b, top.fstart, top.fvert, float(skip),
                                facet_slack(top))
    return np.clip(p, 0.0, 1.0), err


def hermite_moments(mean, cov, polytope, p, order: int):
    """Hermite moments H(alpha), |alpha| <= order, of one polytope under a batch of Gaussians.

    H(alpha) = int phi_3(z) He_alpha(z) dz over the whitened polytope
    {z : mean + L z in P}, L the lower Cholesky factor of cov
    (:mod:`trajrisk._ck3._mehler3`: divergence theorem, facet and edge
    recurrences).

    Parameters
    ----------
    mean : array_like, shape (M, 3)
    cov : array_like, shape (M, 3, 3), positive definite
    polytope : Polytope
    p : array_like, shape (M,)
        The masses P(x in P) (the moment of order 0), e.g. from :func:`polytope_mass`.
    order : int

    Returns
    -------
    H : ndarray, shape (M, (order + 1) (order + 2) (order + 3) / 6)
        Index of alpha = (i, j, k), n = i + j + k:
        n (n + 1) (n + 2) / 6 + (j + k) (j + k + 1) / 2 + k.
    beta : ndarray, shape (M, order + 1)
        beta_n = sum_{|alpha| = n} H(alpha)^2 / alpha! (Parseval: they sum to p).
    """
    top = topology(polytope)
    return _mehler3.moments_batch(
        np.ascontiguousarray(mean, dtype=float), np.ascontiguousarray(cov, dtype=float), top.vertices, top.A, top.b,
        top.fstart, top.fvert, top.fedge, top.edges, np.ascontiguousarray(p, dtype=float), int(order),
    )


MEHLER_ORDER = 30  # largest order of the Mehler expansion (moments cost ~ order^3, the contraction ~ order^4)
_EPS = np.finfo(float).eps
# the moments' relative rounding (as a fraction of sqrt(alpha! p)): under 1e-16 up to order 30
# against mpmath (tests/test_ck3.py); the bounds below allow 1e-12
_MOMENT_RTOL = 1e-12


def _whitened_cross(cov_s, cov_t, cross):
    """K = L_s^-1 C L_t^-T (E[z y^T] of the whitened points), its spectral norm r1."""
    Ls = np.linalg.cholesky(cov_s)
    Lt = np.linalg.cholesky(cov_t)
    K = np.linalg.solve(Ls, np.swapaxes(np.linalg.solve(Lt, np.swapaxes(cross, 1, 2)), 1, 2))
    return np.ascontiguousarray(K), np.linalg.norm(K, ord=2, axis=(1, 2))


def mehler_order(r1, up_s, up_t, tol):
    """A-priori Mehler order per pair: the smallest N with r1^(N+1) sqrt(p_s p_t) <= tol
    (the truncation bound with the tails at their largest, p), or MEHLER_ORDER + 1
    when that exceeds MEHLER_ORDER.

    r1, up_s, up_t, tol : ndarray, shape (P,) (up_*: upper bounds of the masses).
    Returns ndarray of int, shape (P,).
    """
    scale = np.sqrt(np.maximum(up_s * up_t, 1e-300))
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(r1 > 0, np.ceil(np.log(np.minimum(tol / scale, 1.0)) / np.log(np.maximum(r1, 1e-300))) - 1, 0)
    need = np.where(tol >= scale, 0, need)
    return np.clip(np.nan_to_num(need, nan=MEHLER_ORDER + 1, posinf=MEHLER_ORDER + 1), 0, MEHLER_ORDER + 1).astype(int)


def pair_mass_mehler(HA, BA, ia, pA, eA, HB, BB, ib, pB, eB, K, r1, tol, order):
    """P(x_s in A, x_t in B) by Mehler's expansion, with its certified error bound.

    Parameters
    ----------
    HA, BA : moment tables and beta_n of the s side (:func:`hermite_moments`), rows ia (P,)
    pA, eA : ndarray, shape (P,), the s masses and their error bounds
    HB, BB, ib, pB, eB : the same for the t side
    K : ndarray, shape (P, 3, 3), E[z y^T] of the whitened points; r1 (P,) its norm (< 1)
    tol : ndarray, shape (P,), target absolute error
    order : ndarray of int, shape (P,), the largest order allowed (<= the tables' order)

    Returns
    -------
    p : ndarray, shape (P,)
    err : ndarray, shape (P,)
        Truncation bound r1^(N+1) sqrt(tail_A tail_B) (tails p + err - sum beta,
        with sum beta lowered by its rounding allowance), the propagated
        errors of p_A, p_B (the order-0 term p_A p_B), and the rounding of the
        terms (both at _MOMENT_RTOL of their Cauchy-Schwarz size r1^n
        sqrt(beta^A_n beta^B_n)).
    certified : ndarray of bool, shape (P,)
        err <= tol.
    """
    Nmax = BA.shape[1] - 1
    n = np.arange(Nmax + 1)
    cA = np.cumsum(BA[ia], axis=1)
    cB = np.cumsum(BB[ib], axis=1)
    tailA = np.maximum((pA + eA)[:, None] - cA * (1.0 - _MOMENT_RTOL), 0.0)
    tailB = np.maximum((pB + eB)[:, None] - cB * (1.0 - _MOMENT_RTOL), 0.0)
    rn = r1[:, None] ** n[None, :]
    trunc = rn * r1[:, None] * np.sqrt(tailA * tailB)  # bound after order n
    size = rn * np.sqrt(np.maximum(BA[ia], 0.0) * np.maximum(BB[ib], 0.0))
    csize = np.cumsum(size, axis=1)
    fixed = pA * eB + pB * eA + eA * eB
    total = trunc + (_MOMENT_RTOL + 64 * _EPS * n[None, :]) * csize + fixed[:, None]
    ok = (total <= tol[:, None]) & (n[None, :] <= order[:, None])
    N = np.where(ok.any(axis=1), np.argmax(ok, axis=1), order)
    terms = _mehler3.mehler_batch(HA, HB, np.ascontiguousarray(ia, dtype=np.intp), np.ascontiguousarray(ib, dtype=np.intp), K,
                                  np.ascontiguousarray(N, dtype=np.int32))
    # the truth is in [0, 1]: clipping the truncated series only brings it closer
    val = np.clip(terms.sum(axis=1), 0.0, 1.0)
    err = total[np.arange(N.size), N]
    return val, err, err <= tol


def _facets(polytope):
    """Outward unit normals (F, 3), offsets (F,) (a.x <= offset inside),
    tangent bases (F, 3, 2) and facet polygons (F, Vmax, 2), contiguous."""
    f = polytope.facets
    return tuple(np.ascontiguousarray(a, dtype=float) for a in (-polytope.A, -polytope.b, f.bases, f.polygons))


def pair_mass_plackett(mean_s, cov_s, poly_s, mean_t, cov_t, poly_t, cross, tol, marginals, r1):
    """P(x_s in A, x_t in B) by Plackett's identity over facet pairs, compiled
    (:mod:`trajrisk._ck3._plackett3`; the inner 2D pair masses by
    :mod:`trajrisk._ck._pair2d`).

    Parameters
    ----------
    mean_s, mean_t : ndarray, shape (M, 3)
    cov_s, cov_t : ndarray, shape (M, 3, 3), positive definite
    poly_s, poly_t : Polytope
    cross : ndarray, shape (M, 3, 3)
    tol : ndarray, shape (M,)
    marginals : tuple of 4 ndarray, shape (M,)
        (p_s, err_s, p_t, err_t).
    r1 : ndarray, shape (M,)
        Largest canonical correlation (the mesh is graded towards it).

    Returns
    -------
    p, err : ndarray, shape (M,)
        err: rigorous screening and skipping bounds plus the a-posteriori
        |K15 - G7| estimates and the inner kernels' errors.
    """
    na, oa, Ta, FA = _facets(poly_s)
    nb, ob, Tb, FB = _facets(poly_t)
    c = lambda x: np.ascontiguousarray(x, dtype=float)
    ps, pse, pt, pte = (c(x) for x in marginals)
    return _plackett3.plackett3_batch(c(mean_s), c(cov_s), na, oa, Ta, FA, c(mean_t), c(cov_t), nb, ob, Tb, FB, c(cross),
                                      c(tol), ps, pse, pt, pte, c(np.minimum(r1, 1.0 - 1e-15)))


def pair_masses(mean, cov, obstacles, s, t, l, m, cross, tol, pl, el, singular, progress=None, chunk: int = 8):
    """P(x_s in obstacle l, x_t in obstacle m) for a batch of (s, t, l, m), with error bounds.

    Pairs within reach of Mehler's expansion (:func:`mehler_order` at most
    MEHLER_ORDER: weak correlation) get it, certified; the other pairs of
    positive definite marginals get :func:`pair_mass_plackett`; pairs with
    a singular marginal covariance go to ``singular``. The Hermite moments
    are computed once per (step, obstacle), to the largest order its pairs
    need.

    Parameters
    ----------
    mean : ndarray, shape (T+1, 3); cov : ndarray, shape (T+1, 3, 3)
    obstacles : sequence of Polytope
    s, t, l, m : ndarray of int, shape (K,)
    cross : ndarray, shape (K, 3, 3)
        E[(x_s - m_s)(x_t - m_t)^T] per item.
    tol : ndarray, shape (K,)
        Target absolute error per item.
    pl, el : ndarray, shape (T+1, L)
        The masses p_{t,l} and their error bounds.
    singular : callable(idx) -> (p, err)
        The kernel for the items ``idx`` (ndarray of int) with a singular marginal.
    progress : callable(done, total), optional
        Called after each chunk of ``chunk`` Plackett (or singular) items
        of one obstacle pair (the Mehler items come first, in one batch).

    Returns
    -------
    p, err : ndarray, shape (K,)
    certified : ndarray of bool, shape (K,)
        Whether err is a proven bound (Mehler).
    """
    Kn = s.size
    p = np.zeros(Kn)
    err = np.zeros(Kn)
    cert = np.zeros(Kn, dtype=bool)
    # the whole error within tol, the marginals' part of it with it
    tol = kernel_target(tol, pl[s, l], el[s, l], pl[t, m], el[t, m])
    lam = np.linalg.eigvalsh(cov)
    pd_step = lam[:, 0] > RANK_TOL * np.maximum(lam[:, -1], 1e-300)
    ok = pd_step[s] & pd_step[t]
    idx = np.flatnonzero(ok)
    if idx.size:
        K, r1 = _whitened_cross(cov[s[idx]], cov[t[idx]], cross[idx])
        ps, pse = pl[s[idx], l[idx]], el[s[idx], l[idx]]
        pt, pte = pl[t[idx], m[idx]], el[t[idx], m[idx]]
        order = mehler_order(np.minimum(r1, 1.0), ps + pse, pt + pte, tol[idx])
        use = order <= MEHLER_ORDER
        mi = idx[use]
        if mi.size:
            # moments per (step, obstacle), to the largest order of its pairs
            key_s = s[mi] * len(obstacles) + l[mi]
            key_t = t[mi] * len(obstacles) + m[mi]
            uk, inv = np.unique(np.concatenate([key_s, key_t]), return_inverse=True)
            need = np.zeros(uk.size, dtype=int)
            np.maximum.at(need, inv, np.concatenate([order[use], order[use]]))
            Nmax = int(need.max())
            H = np.zeros((uk.size, _mehler3.n_moments(Nmax)))
            B = np.zeros((uk.size, Nmax + 1))
            st, ob = uk // len(obstacles), uk % len(obstacles)
            for o in np.unique(ob):
                for N in np.unique(need[ob == o]):
                    r = np.flatnonzero((ob == o) & (need == N))
                    h, b = hermite_moments(mean[st[r]], cov[st[r]], obstacles[o], pl[st[r], o], int(N))
                    H[r, : h.shape[1]] = h
                    B[r, : N + 1] = b
            p[mi], err[mi], cert[mi] = pair_mass_mehler(
                H, B, inv[: mi.size], ps[use], pse[use], H, B, inv[mi.size:], pt[use], pte[use], K[use], r1[use],
                tol[mi], order[use],
            )
    else:
        use = np.zeros(0, dtype=bool)
    # the rest per obstacle pair, in chunks of `chunk` items (the unit of progress)
    jobs = []
    strong = np.zeros(Kn, dtype=bool)
    strong[idx[~use]] = True
    for a in range(len(obstacles)):
        for b in range(len(obstacles)):
            for kind in (strong, ~ok):
                sel = np.flatnonzero(kind & (l == a) & (m == b))
                jobs += [(kind is strong, a, b, sel[k : k + chunk]) for k in range(0, sel.size, chunk)]
    if idx.size:
        pos = np.full(Kn, -1)
        pos[idx] = np.arange(idx.size)
    for done, (is_strong, a, b, i) in enumerate(jobs):
        if is_strong:
            j = pos[i]
            p[i], err[i] = pair_mass_plackett(mean[s[i]], cov[s[i]], obstacles[a], mean[t[i]], cov[t[i]], obstacles[b],
                                              cross[i], tol[i], (ps[j], pse[j], pt[j], pte[j]), r1[j])
        else:
            p[i], err[i] = singular(i)
        if progress is not None:
            progress(done + 1, len(jobs))
    return p, err, cert
