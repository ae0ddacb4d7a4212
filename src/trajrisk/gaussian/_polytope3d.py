"""The Gaussian mass of a convex 3D polytope.

Positive definite covariances: the compiled double fan of cones
(:func:`trajrisk._ck3.polytope_mass`): whitened, P = W - sum_f sign(h_f) B_f
over the facets, each facet's cone beyond its plane fanned again around the
foot of the origin, each edge term a 1D integral of a product of normal tail
probabilities (adaptive Gauss-Kronrod, relative accuracy about 1e-15 per
term, far into the tail). Singular covariances: the mass of the interval or
polygon that the Gaussian's line or plane cuts out (:mod:`._degenerate`).
"""

from __future__ import annotations

import numpy as np

from .._ck3 import polytope_mass as _fan_mass
from .._linalg import psd_eig
from .._validate import check_batch
from ..geometry import Polytope
from ._degenerate import degenerate_mass

__all__ = ["polytope_mass_3d", "as_polytope"]


def as_polytope(polytope, d: int) -> Polytope:
    """A :class:`~trajrisk.geometry.Polytope` of dimension ``d`` from a
    Polytope or its vertices (V, d)."""
    if isinstance(polytope, Polytope):
        if polytope.dim != d:
            raise ValueError(f"polytope: has dimension {polytope.dim}, expected {d}")
        return polytope
    return Polytope.from_vertices(polytope)


def polytope_mass_3d(mean, cov, polytope, skip: float = 0.0):
    """Gaussian mass of one convex 3D polytope for a batch of Gaussians.

    The paper's p_{t,l} (Appendix): the double fan of cones for positive
    definite covariances; for a singular one the exact mass of the section
    by the Gaussian's plane (rank 2), of the interval on its line (rank 1),
    or the indicator of the closed polytope (rank 0).

    Parameters
    ----------
    mean : array_like, shape (N, 3)
    cov : array_like, shape (N, 3, 3)
    polytope : Polytope or array_like, shape (V, 3)
        The polytope (or its vertices), shared by the batch.
    skip : float
        Pieces of the fan (a facet's cone, an edge's wedge) whose rigorous
        upper bound is at most ``skip`` are not integrated; their bound goes
        into the error.

    Returns
    -------
    p, err : ndarray, shape (N,)
        ``err`` bounds the absolute error; for positive definite covariances
        its quadrature part is QUADPACK's a-posteriori estimate per panel.
    """
    polytope = as_polytope(polytope, 3)
    mean, cov, _ = check_batch(mean, cov, polytope.vertices, 3)
    return _polytope_mass_3d(mean, cov, polytope, skip)


def _polytope_mass_3d(mean, cov, polytope, skip: float = 0.0):
    """:func:`polytope_mass_3d` on checked arrays."""
    N = mean.shape[0]
    p = np.zeros(N)
    err = np.zeros(N)
    lam, U, drop = psd_eig(cov, "cov", dropped=True)
    rank = np.count_nonzero(lam > 0, axis=1)
    full = rank == 3
    if full.any():
        p[full], err[full] = _fan_mass(mean[full], cov[full], polytope, skip)
    for r in range(3):
        i = np.flatnonzero(rank == r)
        if i.size:
            L = U[i][:, :, 3 - r:] * np.sqrt(lam[i][:, None, 3 - r:])
            A = np.broadcast_to(polytope.A, (i.size,) + polytope.A.shape)
            b = np.broadcast_to(polytope.b, (i.size,) + polytope.b.shape)
            # the thin directions the rank decision dropped are bracketed, not ignored
            p[i], err[i] = degenerate_mass(mean[i], L, A, b, drop[i])
    return p, err
