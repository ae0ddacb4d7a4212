"""The exact Gaussian mass of a convex polygon for the given double inputs,
at 40 digits (mpmath): whiten in high precision, fan from the origin, one
Owen's T per edge end by quadrature (Owen 1956). The reference for the
rounding of the whitening, which the parallelogram products cannot be
(their doubles are rounded images of the product's box), and the boxes
under ill-conditioned maps that make it large."""

from __future__ import annotations

import mpmath as mp
import numpy as np

DPS = 40


def _owens_t(h, a):
    f = lambda x: mp.exp(-h * h * (1 + x * x) / 2) / (1 + x * x)  # noqa: E731
    return mp.quad(f, [0, a]) / (2 * mp.pi) if a != 0 else mp.mpf(0)


def polygon_mass_mp(mean, cov, verts) -> float:
    """P(x in polygon) for x ~ N(mean, cov): mean (2,), cov (2, 2) SPD,
    verts (V, 2) counter-clockwise, all read as the doubles they are."""
    with mp.workdps(DPS):
        m = [mp.mpf(float(x)) for x in mean]
        s11, s21, s22 = (mp.mpf(float(cov[i][j])) for i, j in ((0, 0), (1, 0), (1, 1)))
        l11 = mp.sqrt(s11)
        l21 = s21 / l11
        l22 = mp.sqrt(s22 - l21**2)
        Z = []
        for v in verts:
            z1 = (mp.mpf(float(v[0])) - m[0]) / l11
            Z.append((z1, (mp.mpf(float(v[1])) - m[1] - l21 * z1) / l22))
        tot, ang, hs = mp.mpf(0), mp.mpf(0), []
        tiny = mp.mpf(10) ** (8 - DPS)  # a line through the origin, to the working precision
        for i in range(len(Z)):
            a, b = Z[i], Z[(i + 1) % len(Z)]
            L = mp.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2)
            if L == 0:
                continue
            tx, ty = (b[0] - a[0]) / L, (b[1] - a[1]) / L
            h = a[0] * ty - a[1] * tx  # > 0: the origin on the inner side
            if abs(h) <= tiny:
                hs.append(0)
                continue
            hs.append(h)
            ang += mp.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
            t1, t2 = a[0] * tx + a[1] * ty, b[0] * tx + b[1] * ty
            tot += mp.sign(h) * (_owens_t(abs(h), t2 / abs(h)) - _owens_t(abs(h), t1 / abs(h)))
        # W: 1 inside, 0 outside, the interior angle / 2 pi on the boundary
        W = 1 if all(h > 0 for h in hs) else (0 if any(h < 0 for h in hs) else ang / (2 * mp.pi))
        return float(W - tot)


def ill_conditioned_parallelogram(seed: int, spread: float = 1000.0):
    """A box in a frame of independent axes, mapped by a matrix of singular
    values in [1 / spread, spread] (condition numbers of the covariance up
    to spread^4): (mean (2,), cov (2, 2), vertices (4, 2) ccw)."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-6, 2, 2)
    hi = lo + rng.uniform(0.05, 6, 2)
    s = rng.uniform(0.3, 2, 2)
    Q1, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    Q2, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    A = Q1 @ np.diag(np.exp(rng.uniform(-np.log(spread), np.log(spread), 2))) @ Q2
    o = rng.normal(0, 1, 2)
    V = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]) * s @ A.T + o
    e1, e2 = V[1] - V[0], V[2] - V[1]
    if e1[0] * e2[1] - e1[1] * e2[0] < 0:
        V = V[::-1].copy()
    cov = A @ np.diag(s * s) @ A.T
    return o, 0.5 * (cov + cov.T), V
