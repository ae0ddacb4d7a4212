"""Compiled kernels (Cython), leaves of the event-probabilities layer.

:func:`std_pair_mass` -- the 2D pair mass P(z in A, K z + u in B) on
whitened polygons (the kernel behind :func:`trajrisk.gaussian.polygon_pair_mass`):
Mehler's series with a proven error bound for weakly correlated pairs
(``_mehler2d.pyx``), Plackett's identity with the bivariate normal CDF of
``_bvn2d.pyx`` for the others (``_plackett2d.pyx``), after the rigorous
bounds of ``_screen2d.pyx``; ``_pair2d.pyx`` chooses per pair, ``_work2d.pyx``
holds the scratch memory. ``_polygon2d.pyx`` is the polygon mass to absolute
accuracy (the triples' inner masses); ``_events2d.pyx`` holds the compiled
screening and whitening of the pair driver (:mod:`trajrisk.events`).
"""

from __future__ import annotations


from ._pair2d import _batch

__all__ = ["std_pair_mass", "plackett_pair_mass", "mehler_pair_mass"]


def std_pair_mass(zs, wt, K, tol, marginals, screen=True):
    """P(z in zs, K z + u in wt) for z, u ~ N(0, I_2) independent.

    Per pair Mehler's series where the largest canonical correlation
    r1 = |K|_2 / sqrt(1 + |K|_2^2) is at most 0.6 and the a-priori truncation
    bound meets the tolerance within 24 orders, Plackett's identity otherwise
    (``_pair2d.pyx``). With ``screen``, first two rigorous upper bounds:
    one mass times the other polygon's largest conditional half-plane
    probability, then P(n.z <= d, m.y <= e) (each polygon inside its edge
    line of smallest offset, a bivariate normal probability); where one is
    within twice the tolerance, half of it is the value and half the
    error, no quadrature (``pair_mass_screened``; it pays on pairs of
    distant steps, not inside the triple probabilities' nodes).

    Parameters
    ----------
    zs : ndarray, shape (N, VA, 2)
        Whitened ccw polygon of x_s (padded by repeating a vertex).
    wt : ndarray, shape (N, VB, 2)
        Whitened ccw polygon of x_t in the conditional frame (y = K z + u).
    K : ndarray, shape (N, 2, 2)
    tol : ndarray, shape (N,)
        Absolute tolerance per value.
    marginals : tuple of 4 ndarray, shape (N,)
        (p_s, err_s, p_t, err_t): the two marginal masses and their error bounds.
    screen : bool
        Try the two bounds first (default).

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error: rigorous where ``certified``, else
        rigorous parts plus a Gauss-Kronrod estimate.
    certified : ndarray of bool, shape (N,)
    """
    val, err, flag = _batch(3 if screen else 0, zs, wt, K, tol, marginals)
    return val, err, flag.astype(bool)


def plackett_pair_mass(zs, wt, K, tol, marginals):
    """:func:`std_pair_mass` by Plackett's identity for every pair (the
    compiled version of tests/oracles/plackett_numpy.py).

    Returns
    -------
    p, err : ndarray, shape (N,)
    certified : ndarray of bool, shape (N,)
        True where no edge pair needed the quadrature.
    """
    val, err, flag = _batch(1, zs, wt, K, tol, marginals)
    return val, err, flag.astype(bool)


def mehler_pair_mass(zs, wt, K, tol, marginals, nmax=64):
    """:func:`std_pair_mass` by Mehler's series for every pair, up to order
    ``nmax`` (<= 64).

    Returns
    -------
    p, err : ndarray, shape (N,)
        Rigorous error bound where ``converged``; undefined elsewhere.
    converged : ndarray of bool, shape (N,)
        The series met half the tolerance within ``nmax`` orders.
    """
    val, err, flag = _batch(2, zs, wt, K, tol, marginals, nmax)
    return val, err, flag.astype(bool)
