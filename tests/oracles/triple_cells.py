"""An independent reference for the triple masses P(x_r in A, x_s in B, x_t in C).

Conditions on the *first* point (the kernel under test conditions on the
middle one, in polar coordinates): with x_r = m_r + L z,

    P = int_{A'} phi_2(z) P(x_s in B, x_t in C | z) dz,

the outer integral over the whitened polygon A' clipped to the square
[-R, R]^2 (R = 8.5: the Gaussian mass outside is below 4e-16), fanned into
triangles, each split uniformly into 4^k sub-triangles, each integrated by a
collapsed (Duffy) n x n Gauss-Legendre product rule; the inner pair masses
by the library's pair kernel at 1e-13. Two refinement levels give the
reference and its own error estimate (their difference).
"""

from __future__ import annotations

import numpy as np

from trajrisk.gaussian import polygon_pair_mass
from trajrisk.gaussian._frames import clip_halfplane

R = 8.5


def _subtriangles(tri, k):
    """Split triangles (m, 3, 2) uniformly into 4^k each."""
    for _ in range(k):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(x, axis=1) for x in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tri


def _rule(tri, n):
    """Collapsed Gauss-Legendre nodes (m * n^2, 2) and weights on triangles."""
    x, w = np.polynomial.legendre.leggauss(n)
    u, wu = (x + 1) / 2, w / 2
    U, V = np.meshgrid(u, u, indexing="ij")
    W = np.outer(wu, wu) * U
    p0, p1, p2 = tri[:, 0], tri[:, 1], tri[:, 2]
    pts = p0[:, None, None] + U[None, ..., None] * (p1 - p0)[:, None, None] + (U * V)[None, ..., None] * (p2 - p1)[:, None, None]
    det = np.abs((p1 - p0)[:, 0] * (p2 - p1)[:, 1] - (p1 - p0)[:, 1] * (p2 - p1)[:, 0])
    return pts.reshape(-1, 2), (det[:, None, None] * W[None]).reshape(-1)


def triple_mass_reference(mean3, cov6, A, B, C, k=3, n=8):
    """One triple: (value, error estimate) from levels k and k + 1."""
    m_r, S_r = mean3[0], cov6[0:2, 0:2]
    L = np.linalg.cholesky(S_r)
    Li = np.linalg.inv(L)
    Az = (Li @ (A - m_r).T).T
    P = Az[None]
    for nrm, c in (((1, 0), -R), ((-1, 0), -R), ((0, 1), -R), ((0, -1), -R)):
        P, _ = clip_halfplane(P, np.array([nrm], dtype=float), np.array([c], dtype=float))
    P = P[0]
    # distinct vertices of the clipped polygon, fanned from the first
    keep = np.r_[True, np.any(np.abs(np.diff(P, axis=0)) > 0, axis=1)]
    P = P[keep]
    if P.shape[0] > 1 and np.allclose(P[0], P[-1]):
        P = P[:-1]
    if P.shape[0] < 3:
        return 0.0, 0.0
    fan = np.stack([np.repeat(P[:1], P.shape[0] - 2, axis=0), P[1:-1], P[2:]], axis=1)
    Syr = cov6[2:6, 0:2]
    M = Syr @ Li.T
    Sc = cov6[2:6, 2:6] - M @ M.T
    Sc = 0.5 * (Sc + Sc.T)
    out = []
    for level in (k, k + 1):
        z, w = _rule(_subtriangles(fan, level), n)
        phi = np.exp(-0.5 * np.sum(z * z, axis=1)) / (2 * np.pi)
        mu = mean3[1:].reshape(4)[None] + z @ M.T
        N = z.shape[0]
        g, _ = polygon_pair_mass(mu[:, 0:2], np.broadcast_to(Sc[0:2, 0:2], (N, 2, 2)), B, mu[:, 2:4],
                                 np.broadcast_to(Sc[2:4, 2:4], (N, 2, 2)), C, np.broadcast_to(Sc[0:2, 2:4], (N, 2, 2)),
                                 tol=1e-13)
        out.append(float(np.sum(w * phi * g)))
    return out[1], abs(out[1] - out[0])
