"""Error-free transformations over numpy arrays: sums and products of
doubles as unevaluated pairs hi + lo that hold them exactly (Dekker 1971,
"A floating-point technique for extending the available precision",
Numer. Math. 18; Knuth's two-sum), for the few quantities whose rounding
an ill-conditioned covariance would amplify (a 2x2 determinant, a facet's
residual at its vertices)."""

from __future__ import annotations

import numpy as np

__all__ = ["two_sum", "two_product", "det2_accurate"]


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
