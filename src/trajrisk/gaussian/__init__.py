"""Exact Gaussian masses of convex polytopes, per step and per pair of steps.

Public kernels (all vectorized over a batch, each returning ``(p, err)``,
``err`` a bound on the absolute error):

* :func:`polygon_mass` -- P(x in P) for x ~ N(mean, cov) in 2D, exact up to
  rounding via Owen's T function on the whitened polygon (full relative
  accuracy far in the tail); :func:`std_polygon_mass` for N(0, I);
  :func:`polygon_mass_bound`, a cheap rigorous upper bound.
* :func:`polygon_pair_mass` -- P(x_s in P_l, x_t in P_m) for jointly
  Gaussian 2D points: Plackett's identity reduces it to p_s p_t plus a 1D
  integral over the correlation of closed-form terms.
* :func:`polytope_mass_3d`, :func:`polytope_pair_mass_3d` -- the same in 3D.
* :func:`polytope_mass`, :func:`polytope_pair_mass` dispatch by dimension.

These replace the paper's ``mvncdf`` of the constraint Gaussian
h = A x - b ~ N(A m - b, A X A^T) (Appendix, eqs. p_tl final and p_stlm
final): the same integrals, computed exactly instead of by a randomized
lattice rule. The methods and their error budgets are described in
``docs/design.md``.

Private modules, one idea each: ``_frames`` (2x2 algebra and polygon
operations), ``_owens`` (Owen's T with relative accuracy), ``_polygon``
(the polygon mass), ``_pair2d`` (the 2D pair driver; the kernel is the
compiled :mod:`trajrisk._ck`), ``_degenerate`` (masses under singular
laws), ``_polytope3d`` and ``_pair3d`` (3D, on the compiled
:mod:`trajrisk._ck3`).
"""

from __future__ import annotations

import numpy as np

from ._pair2d import polygon_pair_mass
from ._pair3d import polytope_pair_mass_3d
from ._polygon import polygon_mass, polygon_mass_bound, std_polygon_mass
from ._polytope3d import polytope_mass_3d

__all__ = [
    "polygon_mass",
    "std_polygon_mass",
    "polygon_mass_bound",
    "polygon_pair_mass",
    "polytope_mass",
    "polytope_pair_mass",
    "polytope_mass_3d",
    "polytope_pair_mass_3d",
]


def _dim(mean, name: str) -> int:
    d = np.shape(mean)[-1] if np.ndim(mean) == 2 else None
    if d not in (2, 3):
        raise ValueError(f"{name}: expected shape (N, 2) or (N, 3), got {np.shape(mean)}")
    return d


def polytope_mass(mean, cov, polytope):
    """P(x in polytope) by dimension: :func:`polygon_mass` in 2D (``polytope``
    a Polytope, or vertices (V, 2) or (N, V, 2)), :func:`polytope_mass_3d` in 3D.

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    if _dim(mean, "mean") == 2:
        return polygon_mass(mean, cov, getattr(polytope, "vertices", polytope))
    return polytope_mass_3d(mean, cov, polytope)


def polytope_pair_mass(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=1e-10, marginals=None):
    """P(x_s in P_s, x_t in P_t) by dimension: :func:`polygon_pair_mass` in
    2D, :func:`polytope_pair_mass_3d` in 3D (``marginals`` passed on).

    Returns
    -------
    p, err : ndarray, shape (N,)
    """
    if _dim(mean_s, "mean_s") == 2:
        vs = getattr(polytope_s, "vertices", polytope_s)
        vt = getattr(polytope_t, "vertices", polytope_t)
        return polygon_pair_mass(mean_s, cov_s, vs, mean_t, cov_t, vt, cross, tol=tol, marginals=marginals)
    return polytope_pair_mass_3d(mean_s, cov_s, polytope_s, mean_t, cov_t, polytope_t, cross, tol=tol, marginals=marginals)
