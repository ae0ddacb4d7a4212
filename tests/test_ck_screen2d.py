"""Tests of the pair-mass bounds (``trajrisk._ck._screen2d``): the half-plane
bound of boxes against Owen's formula, the product bound against closed forms
and vertex brute force, both against the quadrature on random pairs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from trajrisk import _ck as CK
from trajrisk._ck import _screen2d as S2

from test_plackett import box
from test_ck_bvn2d import owen_upper
from test_ck_pair2d import marginals, rand_poly, random_pairs


pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


# ------------------------------------------------------------ half-plane screen
def test_halfplane_bound_of_boxes_is_owens_formula():
    # far boxes: the half-planes of smallest offset are {z1 >= a} and {y1 >= c},
    # y1 = K[0].z + u1, so the bound is P(z1 >= a, y1 / sd >= c / sd) with
    # correlation K[0, 0] / sd, sd = sqrt(1 + |K[0]|^2)
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, c = rng.uniform(2, 6, 2)
        K = rng.normal(size=(2, 2))
        zs = box(np.array([a, -0.5]), np.array([a + 1, 0.5]))[None]
        sd = np.sqrt(1 + K[0] @ K[0])
        wt = box(np.array([c * sd, -0.5]), np.array([c * sd + 2, 0.5]))[None]
        want = owen_upper(a, c, K[0, 0] / sd)
        got = S2.halfplane_bounds(zs, wt, K[None])[0]
        assert want <= got <= want * (1 + 1e-9) + 1e-14, (got, want)


def _screened_pairs(n, seed):
    """Pairs the screen is for: a polygon far in a tail of z met by a weak
    correlation, or two polygons on opposite sides along K."""
    rng = np.random.default_rng(seed)
    zs, wt, Ks = [], [], []
    for i in range(n):
        u = rng.normal(size=2)
        u /= np.linalg.norm(u)
        K = rng.normal(size=(2, 2)) * rng.uniform(0.2, 3)
        zs.append(rand_poly(rng, u * rng.uniform(3, 7), rng.uniform(0.3, 1.0)))
        side = -1.0 if i % 2 else 1.0  # half of them on the far side of K z's mean
        wt.append(rand_poly(rng, side * K @ u * rng.uniform(2, 5) + rng.normal(0, 1, 2), rng.uniform(0.5, 2.0)))
        Ks.append(K)
    return np.stack(zs), np.stack(wt), np.stack(Ks)


@pytest.mark.parametrize("seed", [1, 2])
def test_screen_agrees_with_the_quadrature(seed):
    zs, wt, K = _screened_pairs(60, seed)
    m = marginals(zs, wt, K)
    tol = np.full(len(K), 1e-10)
    ref, eref, _ = CK.plackett_pair_mass(zs, wt, K, np.full(len(K), 1e-13), m)
    ps, pse, pt, pte = m
    bound = np.minimum(S2.halfplane_bounds(zs, wt, K), S2.product_bounds(zs, wt, K, ps + pse, pt + pte))
    assert np.all(bound >= ref - eref)  # an upper bound
    p, e, cert = CK.std_pair_mass(zs, wt, K, tol, m)
    q, eq, _ = CK.std_pair_mass(zs, wt, K, tol, m, screen=False)
    assert np.all(np.abs(p - ref) <= e + eref) and np.all(np.abs(q - ref) <= eq + eref)
    assert np.all(e <= tol) and np.all(e >= 0)
    # where the screen answered: half the bound, with the other half (and its rounding) as a proven error
    fired = p != q
    assert fired.sum() >= 10 and (~fired).sum() >= 10  # both kinds of pair are tested
    assert np.all(cert[fired]) and np.all(2 * p[fired] <= bound[fired] + 1e-15)
    assert np.all(e[fired] >= p[fired])
    assert np.all(bound[fired] <= 2 * tol[fired] + 1e-15)


def test_random_pairs_screen_bounds_hold():
    for kmag in (0.05, 0.5, 3.0, 30.0):
        zs, wt, K = random_pairs(kmag, 40, seed=int(10 * kmag) + 77)
        ps, pse, pt, pte = m = marginals(zs, wt, K)
        ref, eref, _ = CK.plackett_pair_mass(zs, wt, K, np.full(len(K), 1e-13), m)
        assert np.all(S2.halfplane_bounds(zs, wt, K) >= ref - eref)
        assert np.all(S2.product_bounds(zs, wt, K, ps + pse, pt + pte) >= ref - eref)


def test_product_bound_closed_forms():
    rng = np.random.default_rng(8)
    for _ in range(20):
        zs, wt = (rand_poly(rng, rng.normal(0, 3, 2), rng.uniform(0.3, 2))[None] for _ in range(2))
        pa, pb = rng.uniform(0.01, 1, 2)
        # independent (K = 0): the smaller mass times the other polygon's best half-plane
        best = [min(ndtr(-h) for h in edge_offsets(P)) for P in (zs[0], wt[0])]
        want = min(pa * best[1], pb * best[0])
        got = S2.product_bounds(zs, wt, np.zeros((1, 2, 2)), [pa], [pb])[0]
        assert want <= got <= want * (1 + 1e-11)  # the rounding pads
        # with correlation (the second bound made void by a huge p_B): p_A times
        # min over B's edge lines of the largest P(m.u <= e - m.K z) over z in A,
        # attained at a vertex (no sampled point of A beats the vertices)
        K = rng.normal(size=(2, 2))
        got = S2.product_bounds(zs, wt, K[None], [pa], [1e300])[0]
        pts = rng.dirichlet(np.ones(zs.shape[1]), 200) @ zs[0]  # points of A (convex combinations)
        per_edge = []
        for h, m in zip(edge_offsets(wt[0]), edge_normals(wt[0])):
            at_vertices = ndtr(-h - zs[0] @ (K.T @ m)).max()
            assert np.all(ndtr(-h - pts @ (K.T @ m)) <= at_vertices * (1 + 1e-12))
            per_edge.append(pa * at_vertices)
        assert min(per_edge) <= got <= min(per_edge) * (1 + 1e-11)
        # and the other: z | y ~ N(G y, C), G = K^T (I + K K^T)^-1, C = I - G K
        G = K.T @ np.linalg.inv(np.eye(2) + K @ K.T)
        C = np.eye(2) - G @ K
        got = S2.product_bounds(zs, wt, K[None], [1e300], [pb])[0]
        per_edge = [pb * ndtr((-h - wt[0] @ (G.T @ n)) / np.sqrt(n @ C @ n)).max()
                    for h, n in zip(edge_offsets(zs[0]), edge_normals(zs[0]))]
        assert min(per_edge) <= got <= min(per_edge) * (1 + 1e-9)  # pads of ~1e-12 on arguments near -13


def edge_normals(P):
    E = np.roll(P, -1, axis=0) - P
    L = np.hypot(E[:, 0], E[:, 1])
    return np.stack([E[L > 0, 1], -E[L > 0, 0]], -1) / L[L > 0, None]


def edge_offsets(P):
    """-e for the edge lines {m.x <= e} of a ccw polygon (so that Phi(e) = ndtr(-(-e)))."""
    n = edge_normals(P)
    E = np.roll(P, -1, axis=0) - P
    V = P[np.hypot(E[:, 0], E[:, 1]) > 0]
    return -np.einsum("ij,ij->i", n, V)
