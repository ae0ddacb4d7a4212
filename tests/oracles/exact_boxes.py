"""Boxes under near-singular linear maps whose doubles are exact: x = A b +
o with b ~ N(0, D^2) and the box [lo, hi] in b, where A, D, o and the
corners are dyadic with few bits, so that the covariance A D^2 A^T and
the vertices A c + o are computed without rounding (checked with
fractions). The exact mass of the given doubles is then the product of
three 1D normal probabilities (mpmath): the reference for the whitening's
rounding in 3D, where the third row of A is a combination of the first two
plus 2^-k (condition numbers of the covariance up to about 16^k)."""

from __future__ import annotations

from fractions import Fraction

import mpmath as mp
import numpy as np


def dyadic_parallelepiped(seed: int, k: int):
    """(mean (3,), cov (3, 3), vertices (8, 3), exact mass)."""
    rng = np.random.default_rng(seed)
    for _ in range(100):
        A = rng.integers(-64, 65, (3, 3)).astype(float) / 64
        A[2] = A[0] * rng.integers(1, 3) / 2 + A[1] * rng.integers(-2, 3) / 2 + rng.integers(-3, 4, 3) * 2.0**-k
        s = rng.integers(4, 33, 3) / 16.0
        lo = rng.integers(-96, 32, 3) / 16.0
        hi = lo + rng.integers(1, 96, 3) / 16.0
        o = rng.integers(-64, 65, 3) / 64.0
        if abs(np.linalg.det(A)) == 0:
            continue
        C = np.array([[hi[c] if (j >> c) & 1 else lo[c] for c in range(3)] for j in range(8)])
        Af = [[Fraction(x) for x in r] for r in A]
        cov = [[sum(Af[i][c] * Fraction(s[c]) ** 2 * Af[j][c] for c in range(3)) for j in range(3)] for i in range(3)]
        V = [[sum(Af[i][c] * Fraction(C[v][c]) for c in range(3)) + Fraction(o[i]) for i in range(3)] for v in range(8)]
        covd = np.array([[float(x) for x in r] for r in cov])
        Vd = np.array([[float(x) for x in r] for r in V])
        exact = all(Fraction(covd[i, j]) == cov[i][j] for i in range(3) for j in range(3))
        exact = exact and all(Fraction(Vd[v, i]) == V[v][i] for v in range(8) for i in range(3))
        if exact:
            with mp.workdps(30):
                P = mp.mpf(1)
                for c in range(3):
                    P *= mp.ncdf(mp.mpf(hi[c]) / s[c]) - mp.ncdf(mp.mpf(lo[c]) / s[c])
            return o, covd, Vd, float(P)
    raise RuntimeError(f"seed {seed}: no exact case in 100 draws")
