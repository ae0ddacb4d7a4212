"""Error-free transformations over numpy arrays: sums and products of
doubles as unevaluated pairs hi + lo that hold them exactly (Dekker 1971,
"A floating-point technique for extending the available precision",
Numer. Math. 18; Knuth's two-sum), for the few quantities whose rounding
an ill-conditioned covariance would amplify (a 2x2 determinant, the
conditional covariance of two strongly correlated steps, a facet's residual
at its vertices). ``trajrisk._ck._dd`` holds the same transformations for C
scalars in the compiled kernels; ``det2_accurate`` and its compiled twin
``_ck._inline2d.chol_l22`` agree bit for bit."""

from __future__ import annotations

import numpy as np

__all__ = ["two_sum", "two_product", "det2_accurate", "schur2_accurate", "solve2_accurate"]


def two_sum(a, b):
    """a + b = s + e exactly, elementwise (Knuth)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def two_product(a, b):
    """a b = p + e exactly, elementwise (Veltkamp's split into 26-bit
    halves; exact barring over- and underflow)."""
    p = a * b
    c = 134217729.0 * a  # 2^27 + 1
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def det2_accurate(a, d, b, c):
    """a d - b c elementwise, within 2 ulps of its value plus 3 eps^2 |a d|
    (the products error-free, so no cancellation between them: Kahan's 2x2
    determinant without a fused multiply-add). The arguments are scaled by
    a power of 2 (exactly) so that the products neither over- nor underflow."""
    s = np.maximum(np.maximum(np.abs(a), np.abs(d)), np.maximum(np.abs(b), np.abs(c)))
    k = np.frexp(np.where(s > 0, s, 1.0))[1]
    a, d, b, c = (np.ldexp(x, -k) for x in (a, d, b, c))
    p1, e1 = two_product(a, d)
    p2, e2 = two_product(b, c)
    return np.ldexp((p1 - p2) + (e1 - e2), 2 * k)


def _dd_add(ah, al, bh, bl):
    s, e = two_sum(ah, bh)
    e = e + (al + bl)
    hi = s + e
    return hi, e - (hi - s)


def _dd_mul_d(ah, al, b):
    p, e = two_product(ah, b)
    e = e + al * b
    hi = p + e
    return hi, e - (hi - p)


def schur2_accurate(cov_s, cov_t, cross):
    """The conditional covariance C = S_t - S_ts S_s^-1 S_st of stacks of
    2x2 blocks (S_st = cross), each entry within a few ulps of its value.

    In double precision the difference loses digits in proportion to
    |S_t| / |C|, which grows like 1 / (1 - r^2) as the steps' canonical
    correlation r nears 1 (consecutive steps of fine plans), times the
    blocks' own conditioning. Here S_ts adj(S_s) S_st and det(S_s) are
    summed in double-double (error-free products of pairs, then the
    third factor), so that only the final quotient and difference round.

    Parameters
    ----------
    cov_s, cov_t, cross : ndarray, shape (N, 2, 2)

    Returns
    -------
    C : ndarray, shape (N, 2, 2), symmetric
    """
    s11, s21, s22 = cov_s[:, 0, 0], cov_s[:, 1, 0], cov_s[:, 1, 1]
    # adj(S_s), symmetric: [[s22, -s21], [-s21, s11]]
    adj = ((0, 0, s22), (0, 1, -s21), (1, 0, -s21), (1, 1, s11))
    dh, dl = two_product(s11, s22)
    ph, pl = two_product(s21, s21)
    dh, dl = _dd_add(dh, dl, -ph, -pl)  # det(S_s)
    C = np.empty_like(cov_t)
    for i, j in ((0, 0), (0, 1), (1, 1)):
        nh, nl = np.zeros(len(s11)), np.zeros(len(s11))
        for a, b, w in adj:
            xh, xl = two_product(cross[:, a, i], cross[:, b, j])
            xh, xl = _dd_mul_d(xh, xl, w)
            nh, nl = _dd_add(nh, nl, xh, xl)
        # S_t - N / det, the quotient in double-double (one correction)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = nh / dh
            rh, rl = _dd_mul_d(dh, dl, q)
            rh, rl = _dd_add(nh, nl, -rh, -rl)
            q2 = (rh + rl) / dh
        qh, ql = two_sum(q, q2)
        ch, cl = _dd_add(cov_t[:, i, j], np.zeros(len(s11)), -qh, -ql)
        C[:, i, j] = ch + cl
    C[:, 1, 0] = C[:, 0, 1]
    return C


def solve2_accurate(a1, a2, m1, m2, l11, l21, l22):
    """(y1, y2) = L^-1 (a - m) elementwise for L = [[l11, 0], [l21, l22]].
    Where L is ill-conditioned (8 l22 < l11 + |l21|) compensated: the
    differences and the product l21 y1 error-free and y1's own rounding
    carried into y2, so that each is within a few ulps of its value however
    small l22 is (plain double loses digits like (l11 + |l21|) / l22 in y2,
    at most 8 where it is used here). The whitening of the pairs
    (``gaussian._pair2d``); bit for bit the compiled ``_ck._inline2d.solve2``."""
    d1, e1 = two_sum(a1, -m1)
    d2, e2 = two_sum(a2, -m2)
    y1 = d1 / l11
    q, qe = two_product(y1, l11)
    r1 = (((d1 - q) - qe) + e1) / l11
    p, pe = two_product(l21, y1)
    n, ne = two_sum(d2, -p)
    y2 = (n + (((ne + e2) - pe) - l21 * r1)) / l22
    with np.errstate(invalid="ignore", divide="ignore"):
        p1 = (a1 - m1) / l11
        p2 = ((a2 - m2) - l21 * p1) / l22
    well = 8.0 * l22 >= l11 + np.abs(l21)
    return np.where(well, p1, y1), np.where(well, p2, y2)
