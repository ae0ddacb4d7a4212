"""Input checks shared by the model layers: each names the argument and the problem."""

from __future__ import annotations

import numpy as np

__all__ = ["as_array", "per_step", "check_psd", "check_pd"]


def as_array(x, name: str, ndim: int | None = None) -> np.ndarray:
    """``x`` as a finite float array, else ValueError naming ``name``."""
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers, got {type(x).__name__}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-dimensional array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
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
    scale = max(np.abs(M).max(), 1e-300)
    asym = np.abs(M - np.swapaxes(M, -1, -2)).max(axis=(-1, -2))
    bad = np.flatnonzero(asym > 1e-10 * scale)
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}]: not symmetric (asymmetry {asym[bad[0]]:.3g})")


def check_psd(M: np.ndarray, name: str) -> None:
    """Symmetric positive semidefinite, up to rounding; M has shape (T, n, n)."""
    _symmetric(M, name)
    lam = np.linalg.eigvalsh(M)
    scale = np.maximum(np.abs(lam).max(axis=-1), 1e-300)
    bad = np.flatnonzero(lam[:, 0] < -1e-10 * scale)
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
