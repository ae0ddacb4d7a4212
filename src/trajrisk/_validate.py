"""Input checks: each names the argument and the problem, in one line.

The one validator of the package: every layer checks its inputs with these
functions, so that a bad input gives ``ValueError("<name>: <problem>")``
instead of a traceback from deep inside numpy.
"""

from __future__ import annotations

import numpy as np

from ._linalg import PSD_TOL

__all__ = ["as_array", "per_step", "check_psd", "check_pd", "check_batch"]


def as_array(
    x,
    name: str,
    ndim: int | None = None,
    shape: tuple | None = None,
    tail: tuple | None = None,
    nonneg: bool = False,
) -> np.ndarray:
    """``x`` as a finite float array, else ValueError naming ``name``.

    Parameters
    ----------
    x : array_like
    name : str
        The argument's name, as the user knows it.
    ndim : int, optional
        Required number of dimensions.
    shape : tuple, optional
        Required shape.
    tail : tuple, optional
        Required trailing shape (e.g. ``(2, 2)`` for a stack of 2x2 matrices).
    nonneg : bool
        Require every entry >= 0.
    """
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers, got {type(x).__name__}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-dimensional array, got shape {arr.shape}")
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f"{name}: expected shape {tuple(shape)}, got {arr.shape}")
    if tail is not None and (arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tuple(tail)):
        raise ValueError(f"{name}: expected trailing shape {tuple(tail)}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name}: must be non-negative")
    return arr


def per_step(x, name: str, T: int, shape: tuple[int, int]) -> np.ndarray:
    """A matrix or a sequence of T matrices as an array of shape (T, *shape).

    A scalar means that multiple of the identity (square shapes only).
    """
    arr = as_array(x, name)
    if arr.ndim == 0:
        if shape[0] != shape[1]:
            raise ValueError(f"{name}: a scalar is only allowed for a square matrix, need shape {shape}")
        arr = arr * np.eye(shape[0])
    if arr.ndim == 2:
        arr = np.broadcast_to(arr, (T, *arr.shape))
    if arr.ndim != 3 or arr.shape[1:] != shape or arr.shape[0] != T:
        raise ValueError(
            f"{name}: expected shape {shape} or ({T}, {shape[0]}, {shape[1]}), got {np.shape(x)}"
        )
    return np.ascontiguousarray(arr)


def _symmetric(M: np.ndarray, name: str) -> None:
    scale = max(float(np.abs(M).max(initial=0.0)), 1e-300)
    asym = np.abs(M - np.swapaxes(M, -1, -2)).max(axis=(-1, -2))
    bad = np.flatnonzero(np.atleast_1d(asym > 1e-10 * scale))
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}]: not symmetric (asymmetry {np.atleast_1d(asym)[bad[0]]:.3g})")


def check_psd(M: np.ndarray, name: str) -> None:
    """Symmetric positive semidefinite up to rounding (eigenvalues above
    ``-PSD_TOL`` times the largest); M has shape (T, n, n)."""
    _symmetric(M, name)
    lam = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))
    scale = np.maximum(np.abs(lam).max(axis=-1), 1e-300)
    bad = np.flatnonzero(lam[:, 0] < -PSD_TOL * scale)
    if bad.size:
        t = bad[0]
        raise ValueError(f"{name}[{t}]: not positive semidefinite (smallest eigenvalue {lam[t, 0]:.3g})")


def check_pd(M: np.ndarray, name: str) -> None:
    """Symmetric positive definite; M has shape (T, n, n)."""
    _symmetric(M, name)
    lam = np.linalg.eigvalsh(M)
    scale = np.maximum(np.abs(lam).max(axis=-1), 1e-300)
    bad = np.flatnonzero(lam[:, 0] <= 1e-14 * scale)
    if bad.size:
        t = bad[0]
        raise ValueError(f"{name}[{t}]: not positive definite (smallest eigenvalue {lam[t, 0]:.3g})")


def check_batch(mean, cov, vertices, d: int, prefix: str = ""):
    """A batch of Gaussians and polytopes for the mass kernels.

    Returns ``mean`` (N, d), ``cov`` (N, d, d) symmetrized and ``vertices``
    (N, V, d) (a single (V, d) polytope is broadcast); in 2D the polygons
    must be counter-clockwise with positive area.
    """
    mean = as_array(mean, prefix + "mean", ndim=2, tail=(d,))
    N = mean.shape[0]
    cov = as_array(cov, prefix + "cov", ndim=3, tail=(d, d))
    if cov.shape[0] != N:
        raise ValueError(f"{prefix}cov: expected shape ({N}, {d}, {d}), got {cov.shape}")
    scale = max(1.0, float(np.abs(cov).max(initial=0.0)))
    if not np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-10, atol=1e-14 * scale):
        raise ValueError(f"{prefix}cov: not symmetric")
    vertices = as_array(vertices, prefix + "vertices", tail=(d,))
    if vertices.ndim == 2:
        vertices = np.broadcast_to(vertices, (N,) + vertices.shape)
    if vertices.ndim != 3 or vertices.shape[0] != N or vertices.shape[1] < d + 1:
        raise ValueError(f"{prefix}vertices: expected shape ({N}, V, {d}) with V >= {d + 1}, got {vertices.shape}")
    if d == 2:
        x, y = vertices[..., 0], vertices[..., 1]
        area2 = np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
        if np.any(area2 <= 0):
            i = int(np.flatnonzero(area2 <= 0)[0])
            raise ValueError(f"{prefix}vertices[{i}]: not a counter-clockwise polygon of positive area")
    return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2)), vertices
