"""Step pairs whose joint mass is a product of bivariate normal rectangle
probabilities, in disguise: an exact reference for the pair kernels in 2D
and 3D at any canonical correlation, up to 0.99997.

In a frame u where both steps' covariances and their cross-covariance are
diagonal, with per-axis correlations r_c, two axis-aligned boxes have

    P(u_s in box_s, u_t in box_t) = prod_c P(a_c < X < b_c, a'_c < Y < b'_c; r_c).

Mapping step s by a general matrix A and step t by another, B
(x_s = A D_s u_s + o_s, x_t = B D_t u_t + o_t), leaves that mass unchanged
and hides the structure from the kernels: the boxes become parallelepipeds,
and the whitened cross-covariance a full matrix with singular values |r_c|.
Each factor is a 1D integral (scipy.integrate.quad, with breaks where the
conditional probability turns), accurate to about 1e-16 (checked against
mpmath at 30 digits).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate
from scipy.special import ndtr

from trajrisk.geometry import Polytope


def bvn_rect(a1: float, b1: float, a2: float, b2: float, r: float) -> tuple[float, float]:
    """P(a1 < X < b1, a2 < Y < b2) for standard normals of correlation r
    (|r| < 1), as int_a1^b1 phi(x) [Phi((b2 - r x)/s) - Phi((a2 - r x)/s)] dx,
    s = sqrt(1 - r^2); returns (value, quad's error estimate)."""
    s = math.sqrt((1.0 - r) * (1.0 + r))

    def f(x):
        return math.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi) * (ndtr((b2 - r * x) / s) - ndtr((a2 - r * x) / s))

    # the conditional probability turns within a few s / |r| of a2 / r and b2 / r
    pts = []
    if r != 0.0:
        for c in (a2 / r, b2 / r):
            pts += [c + d * s / abs(r) for d in (-3.0, 0.0, 3.0)]
    pts = sorted({p for p in pts if a1 < p < b1})
    v, e = integrate.quad(f, a1, b1, points=pts or None, epsabs=1e-17, epsrel=1e-13, limit=2000)
    return v, e


def _general_matrix(rng, d):
    q1, _ = np.linalg.qr(rng.normal(size=(d, d)))
    q2, _ = np.linalg.qr(rng.normal(size=(d, d)))
    return q1 @ np.diag(np.exp(rng.uniform(np.log(0.3), np.log(3.0), d))) @ q2


def _corners(lo, hi):
    d = len(lo)
    return np.array([[hi[c] if (k >> c) & 1 else lo[c] for c in range(d)] for k in range(2**d)])


def product_pair(seed: int, d: int):
    """One random pair in dimension d (2 or 3): about a third of the axes
    weakly correlated (|r| < 0.6), the others strongly (1 - |r| from 3e-5
    to 0.5); step t's box near where step s's box maps, so that the joint
    mass is not negligible.

    Returns
    -------
    args : tuple
        (mean_s (1, d), cov_s (1, d, d), P_s, mean_t, cov_t, P_t, cross
        (1, d, d)), the arguments of
        :func:`trajrisk.gaussian.polytope_pair_mass` but ``tol``.
    exact, exact_err : float
        The mass and a bound on its error (quad's estimates, summed).
    r : ndarray, shape (d,)
        The canonical correlations.
    """
    rng = np.random.default_rng(seed)
    ss, st = rng.uniform(0.5, 1.5, d), rng.uniform(0.5, 1.5, d)
    r = np.where(rng.uniform(size=d) < 0.3, rng.uniform(-0.6, 0.6, d),
                 rng.choice([-1.0, 1.0], d) * (1.0 - 10.0 ** rng.uniform(-4.5, -0.3, d)))
    los = rng.uniform(-3.0, 1.5, d)
    his = los + rng.uniform(0.2, 4.0, d)
    ctr = r * (los + his) / 2 + rng.normal(0.0, 0.7, d)
    half = rng.uniform(0.1, 2.0, d)
    lot, hit = ctr - half, ctr + half
    exact, exact_err = 1.0, 0.0
    for c in range(d):
        v, e = bvn_rect(los[c], his[c], lot[c], hit[c], r[c])
        exact *= v
        exact_err += e
    A, B = _general_matrix(rng, d), _general_matrix(rng, d)
    os_, ot = rng.normal(0.0, 1.0, d), rng.normal(0.0, 1.0, d)
    Ps = Polytope.from_vertices(_corners(los * ss, his * ss) @ A.T + os_)
    Pt = Polytope.from_vertices(_corners(lot * st, hit * st) @ B.T + ot)
    cov_s = A @ np.diag(ss * ss) @ A.T
    cov_t = B @ np.diag(st * st) @ B.T
    cross = A @ np.diag(r * ss * st) @ B.T
    args = (os_[None], cov_s[None], Ps, ot[None], cov_t[None], Pt, cross[None])
    return args, exact, exact_err + 4e-16, r


#: Tolerances the checks sweep: an estimate that is too small shows at some
#: tolerances only (where the interval it hides is accepted)
TOLS = (1e-13, 1e-12, 3e-12, 1e-11, 3e-11, 1e-10, 1e-9, 1e-8, 1e-7)


def check_product_pair(seed: int, d: int, tols=TOLS) -> float:
    """Assert that :func:`trajrisk.gaussian.polytope_pair_mass` is within
    its error bound of :func:`product_pair`'s exact mass, and that bound
    within ``tol``, at every tolerance; returns the largest
    |p - exact| / err seen."""
    from trajrisk.gaussian import polytope_pair_mass

    args, exact, exact_err, r = product_pair(seed, d)
    worst = 0.0
    for tol in tols:
        p, e = polytope_pair_mass(*args, tol=tol)
        assert abs(p[0] - exact) <= e[0] + exact_err, (seed, tol, r, abs(p[0] - exact), e[0])
        assert e[0] <= tol, (seed, tol, e[0])
        worst = max(worst, abs(p[0] - exact) / max(e[0], 1e-300))
    return worst
