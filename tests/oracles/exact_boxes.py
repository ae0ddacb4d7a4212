"""Boxes under near-singular linear maps whose doubles are exact: x = A b +
o with b ~ N(0, D^2) and the box [lo, hi] in b, where A, D, o and the
corners are dyadic with few bits, so that the covariance A D^2 A^T and
the vertices A c + o are computed without rounding (checked with
fractions). The exact mass of the given doubles is then the product of
three 1D normal probabilities (mpmath): the reference for the whitening's
rounding in 3D, where the third row of A is a combination of the first two
plus 2^-k (condition numbers of the covariance up to about 16^k).
:func:`dyadic_pair` does the same for two steps of a joint law in 2D:
tests/oracles/product_pairs.py's construction with dyadic maps and
correlations 1 - 2^-j, whose exact mass of the given doubles is a product
of bivariate rectangle probabilities."""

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


def dyadic_pair(seed: int, k: int):
    """Two steps in 2D, x_s = A D_s u_s + o_s and x_t = B D_t u_t + o_t with
    u_s, u_t standard and per-axis correlations r_c (a third weak, the others
    1 - 2^-j, j up to 12), boxes in u; A and B dyadic, their second rows
    a multiple of the first plus 2^-k (covariance condition numbers up to
    about 16^k), every double exact. Returns (args of
    :func:`trajrisk.gaussian.polytope_pair_mass` but tol, exact mass, its
    error bound)."""
    from trajrisk.geometry import Polytope

    from .product_pairs import _corners, bvn_rect

    rng = np.random.default_rng(seed)

    def dy(d=2):
        A = rng.integers(-64, 65, (d, d)).astype(float) / 64
        A[-1] = A[0] * rng.integers(1, 3) / 2 + rng.integers(-3, 4, d) * 2.0**-k
        return A

    def frac(M):
        return [[Fraction(x) for x in row] for row in np.atleast_2d(M)]

    def prod(X, diag, Y):
        X, Y = frac(X), frac(Y)
        return [[sum(X[a][c] * Fraction(diag[c]) * Y[b][c] for c in range(2)) for b in range(2)] for a in range(2)]

    def image(M, corners, o):
        return [[sum(frac(M)[i][c] * Fraction(v[c]) for c in range(2)) + Fraction(o[i]) for i in range(2)] for v in corners]

    for _ in range(200):
        ss, st = rng.integers(8, 25, 2) / 16, rng.integers(8, 25, 2) / 16
        j = rng.integers(1, 13, 2)
        r = np.where(rng.uniform(size=2) < 0.3, rng.integers(-9, 10, 2) / 16, rng.choice([-1.0, 1.0], 2) * (1 - 2.0**-j))
        los = rng.integers(-48, 24, 2) / 16
        his = los + rng.integers(3, 64, 2) / 16
        ctr = np.round((r * (los + his) / 2 + rng.normal(0, 0.7, 2)) * 16) / 16
        half = rng.integers(2, 32, 2) / 16
        lot, hit = ctr - half, ctr + half
        A, B = dy(), dy()
        if np.linalg.det(A) == 0 or np.linalg.det(B) == 0:
            continue
        os_, ot = rng.integers(-64, 65, 2) / 64, rng.integers(-64, 65, 2) / 64
        mats = (prod(A, ss * ss, A), prod(B, st * st, B), prod(A, r * ss * st, B),
                image(A, _corners(los * ss, his * ss), os_), image(B, _corners(lot * st, hit * st), ot))
        if not all(Fraction(float(x)) == x for M in mats for row in M for x in row):
            continue
        exact, exact_err = 1.0, 4e-16
        for c in range(2):
            v, e = bvn_rect(los[c], his[c], lot[c], hit[c], r[c])
            exact *= v
            exact_err += e
        if exact < 1e-12:
            continue
        cs, ct, cx, Vs, Vt = (np.array([[float(x) for x in row] for row in M]) for M in mats)
        args = (os_[None], cs[None], Polytope.from_vertices(Vs), ot[None], ct[None], Polytope.from_vertices(Vt), cx[None])
        return args, exact, exact_err
    raise RuntimeError(f"seed {seed}: no exact case in 200 draws")
