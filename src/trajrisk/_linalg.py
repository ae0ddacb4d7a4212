"""Positive semidefinite matrices: the one place that decides rank and PSD-ness.

Two tolerances, both relative to the largest eigenvalue of the matrix:

* ``PSD_TOL``: an eigenvalue down to ``-PSD_TOL`` times the largest is
  rounding, not indefiniteness (a covariance built by sums and products of
  floating-point matrices);
* ``RANK_TOL``: an eigenvalue at most ``RANK_TOL`` times the largest counts
  as zero (the matrix is treated as exactly singular: its inverse square
  root would amplify rounding by more than 1e6).

What that drops is not always rounding: an eigenvalue between
``ROUNDING_TOL`` (16 eps; the eigensolver puts the zero eigenvalues of
rounded singular products within 2.2 eps of zero) and
``RANK_TOL`` times the largest is a real, thin direction of the law. The
masses computed on the singular law then count its effect
(:func:`dropped_eigenvalue`; ``gaussian._degenerate``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PSD_TOL", "RANK_TOL", "ROUNDING_TOL", "DROP_TAIL", "drop_radius", "psd_eig", "dropped_eigenvalue", "psd_factor", "pinv_psd"]

PSD_TOL = 1e-10
RANK_TOL = 1e-12
ROUNDING_TOL = 16.0 * np.finfo(float).eps
#: The probability left out where a mass brackets the dropped directions:
#: that they move x by more than the pad (``gaussian._degenerate``).
DROP_TAIL = 1e-20


def drop_radius(dropped, k: int) -> np.ndarray:
    """rho with P(|e| > rho) <= DROP_TAIL for e normal in R^k of covariance
    at most ``dropped`` times the identity: rho^2 = dropped times the
    chi-square quantile of k degrees of freedom."""
    from scipy.special import chdtri

    return np.sqrt(chdtri(k, DROP_TAIL) * np.maximum(np.asarray(dropped, dtype=float), 0.0))


def dropped_eigenvalue(lam: np.ndarray) -> np.ndarray:
    """The largest eigenvalue that counts as zero but is not rounding.

    Parameters
    ----------
    lam : ndarray, shape (..., n)
        Eigenvalues of symmetric PSD matrices, as computed (not clipped).

    Returns
    -------
    drop : ndarray, shape (...)
        The largest of those in (``ROUNDING_TOL``, ``RANK_TOL``] times the
        largest eigenvalue (0 where there is none): the variance of the
        thickest direction that the singular law leaves out.
    """
    lam = np.asarray(lam, dtype=float)
    top = np.maximum(np.abs(lam).max(axis=-1, keepdims=True), 1e-300)
    gone = (lam <= RANK_TOL * top) & (lam > ROUNDING_TOL * top)
    return np.max(np.where(gone, lam, 0.0), axis=-1)


def psd_eig(S: np.ndarray, name: str | None = None, dropped: bool = False):
    """Eigen-decomposition of symmetric PSD matrices with small eigenvalues
    clipped to zero.

    Parameters
    ----------
    S : ndarray, shape (..., n, n)
    name : str, optional
        When given, an eigenvalue below ``-PSD_TOL`` times the largest is an
        error naming it (for inputs); otherwise negative rounding is clipped
        (for matrices computed by differences, such as conditional
        covariances, whose rounding is relative to the terms, not the result).

    dropped : bool
        Also return :func:`dropped_eigenvalue` of each matrix.

    Returns
    -------
    lam : ndarray, shape (..., n)
        Ascending eigenvalues; those at most ``RANK_TOL`` times the largest
        (and negative rounding) are exactly 0.
    U : ndarray, shape (..., n, n)
        Orthonormal eigenvectors (columns).
    drop : ndarray, shape (...)
        With ``dropped`` only.
    """
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    lam, U = np.linalg.eigh(S)
    top = np.maximum(np.abs(lam).max(axis=-1, keepdims=True), 1e-300)
    bad = lam < -PSD_TOL * top
    if name is not None and np.any(bad):
        idx = np.argwhere(np.any(bad, axis=-1))[0]
        where = "" if S.ndim == 2 else f"[{', '.join(map(str, idx))}]"
        raise ValueError(f"{name}{where}: not positive semidefinite")
    drop = dropped_eigenvalue(lam) if dropped else None
    lam = np.where(lam > RANK_TOL * top, lam, 0.0)
    return (lam, U, drop) if dropped else (lam, U)


def psd_factor(S: np.ndarray) -> np.ndarray:
    """Factors L (..., n, r) with L L^T = S for PSD S (..., n, n), keeping the
    r = largest rank over the stack (eigendecomposition: exact for singular S).
    """
    lam, U = psd_eig(S)
    L = U * np.sqrt(lam)[..., None, :]
    keep = np.any(lam > 0, axis=tuple(range(lam.ndim - 1))) if lam.ndim > 1 else lam > 0
    return np.ascontiguousarray(L[..., keep])


def pinv_psd(S: np.ndarray) -> np.ndarray:
    """Moore-Penrose pseudo-inverse of a PSD matrix (..., n, n), with the
    eigenvalues that count as zero (``RANK_TOL``) inverted to zero."""
    lam, U = psd_eig(S)
    inv = np.where(lam > 0, 1.0 / np.where(lam > 0, lam, 1.0), 0.0)
    return (U * inv[..., None, :]) @ np.swapaxes(U, -1, -2)
