"""Triple probabilities: the 2D triple kernel (trajrisk.gaussian._triple2d)
and the triple driver (trajrisk.triples), against closed forms, Monte Carlo
and the independent cell quadrature of tests/oracles/triple_cells.py."""

import numpy as np
import pytest

import trajrisk
from trajrisk.events import event_probabilities
from trajrisk.gaussian import polygon_mass, polygon_pair_mass
from trajrisk.gaussian._triple2d import triple_masses
from trajrisk.triples import TripleProbabilities, triple_probabilities, unique_triples

from oracles.triple_cells import triple_mass_reference


def random_polygon(rng, center, size):
    """A random convex ccw polygon (3 to 5 vertices) around ``center``."""
    k = rng.integers(3, 6)
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    ang = ang + np.linspace(0, 0, k)
    r = size * rng.uniform(0.6, 1.0, k)
    P = center + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    from scipy.spatial import ConvexHull

    P = P[ConvexHull(P).vertices]
    out = np.empty((5, 2))
    out[: len(P)] = P
    out[len(P):] = P[-1]
    return out


def random_triple(rng):
    """Three correlated 2D points (a Gauss-Markov chain with random steps and
    correlation up to 0.99) and three polygons near their means."""
    rho = rng.choice([0.0, 0.3, 0.8, 0.95, 0.99])
    S0 = rng.normal(size=(2, 2))
    S0 = S0 @ S0.T + 0.2 * np.eye(2)
    A = rho * np.eye(2) + 0.05 * rng.normal(size=(2, 2))
    covs = [S0]
    for _ in range(2):
        Q = rng.normal(size=(2, 2))
        covs.append(A @ covs[-1] @ A.T + (1 - rho**2) * (Q @ Q.T * 0.3 + 0.2 * np.eye(2)))
    cov6 = np.zeros((6, 6))
    for i in range(3):
        cov6[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = covs[i]
    for i in range(3):
        for j in range(i + 1, 3):
            X = covs[i]
            for _ in range(j - i):
                X = A @ X
            cov6[2 * j : 2 * j + 2, 2 * i : 2 * i + 2] = X
            cov6[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = X.T
    mean3 = rng.normal(size=(3, 2)) * 0.5
    polys = [random_polygon(rng, mean3[i] + rng.normal(size=2) * 1.2, rng.uniform(0.5, 2.0)) for i in range(3)]
    return mean3, cov6, polys


def batch(items):
    mean3 = np.stack([m for m, _, _ in items])
    cov6 = np.stack([c for _, c, _ in items])
    A, B, C = (np.stack([p[i] for _, _, p in items]) for i in range(3))
    return mean3, cov6, A, B, C


def sample_mass(mean3, cov6, polys, n, rng):
    """Monte Carlo of one triple: (estimate, standard error)."""
    X = rng.multivariate_normal(mean3.reshape(6), cov6, size=n, method="cholesky")
    hit = np.ones(n, dtype=bool)
    for i, P in enumerate(polys):
        e = np.roll(P, -1, axis=0) - P
        x = X[:, 2 * i : 2 * i + 2]
        cr = e[None, :, 0] * (x[:, None, 1] - P[None, :, 1]) - e[None, :, 1] * (x[:, None, 0] - P[None, :, 0])
        hit &= np.all(cr >= 0, axis=1)
    p = hit.mean()
    return p, np.sqrt(max(p, 1.0 / n) * (1 - p) / n)


def test_independent_points_factorize():
    rng = np.random.default_rng(1)
    items = [random_triple(rng) for _ in range(6)]
    mean3, cov6, A, B, C = batch(items)
    for k in range(3):  # no correlation between the three points
        for j in range(3):
            if j != k:
                cov6[:, 2 * k : 2 * k + 2, 2 * j : 2 * j + 2] = 0.0
    p, err = triple_masses(mean3, cov6, A, B, C, np.full(6, 1e-9))
    prod = np.ones(6)
    for k, P in enumerate((A, B, C)):
        prod *= polygon_mass(mean3[:, k], cov6[:, 2 * k : 2 * k + 2, 2 * k : 2 * k + 2], P)[0]
    assert np.all(np.abs(p - prod) <= err + 1e-15)
    assert np.all(err <= 1e-8)


def test_a_deterministic_point_gives_indicator_times_pair():
    rng = np.random.default_rng(2)
    mean3, cov6, polys = random_triple(rng)
    cov6 = cov6.copy()
    cov6[2:4, :] = 0.0
    cov6[:, 2:4] = 0.0
    B = np.array([[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0], [-50.0, 50.0]])
    p, err = triple_masses(mean3[None], cov6[None], polys[0][None], B[None], polys[2][None], np.array([1e-10]))
    q, _ = polygon_pair_mass(mean3[None, 0], cov6[None, 0:2, 0:2], polys[0][None], mean3[None, 2], cov6[None, 4:6, 4:6],
                             polys[2][None], cov6[None, 0:2, 4:6])
    assert abs(p[0] - q[0]) <= err[0] + 1e-14


def test_triples_against_monte_carlo_quick():
    rng = np.random.default_rng(3)
    items = [random_triple(rng) for _ in range(5)]
    p, err = triple_masses(*batch(items), np.full(5, 1e-8))
    for (m, c, polys), v in zip(items, p):
        mc, se = sample_mass(m, c, polys, 40_000, rng)
        assert abs(v - mc) <= 5 * se


@pytest.mark.slow
def test_triples_against_monte_carlo_50():
    """50 random triples, 1e6 samples each: within 5 standard errors."""
    rng = np.random.default_rng(4)
    items = [random_triple(rng) for _ in range(50)]
    p, err = triple_masses(*batch(items), np.full(50, 1e-8))
    z = []
    for (m, c, polys), v in zip(items, p):
        mc, se = sample_mass(m, c, polys, 1_000_000, rng)
        z.append((v - mc) / se)
    assert np.max(np.abs(z)) <= 5.0, np.round(z, 2)


@pytest.mark.slow
def test_triple_error_bounds_against_the_cell_reference_20():
    """20 random triples: |value - reference| within the stated error (plus
    the reference's own error estimate)."""
    rng = np.random.default_rng(5)
    items = [random_triple(rng) for _ in range(20)]
    refs = [triple_mass_reference(m, c, *polys, k=3, n=10) for m, c, polys in items]
    assert max(e for _, e in refs) <= 1e-9  # the reference is far finer than the tolerances checked
    for tol in (1e-5, 1e-7):
        p, err = triple_masses(*batch(items), np.full(20, tol))
        assert np.all(err <= 2 * tol)
        for (ref, ref_err), v, e in zip(refs, p, err):
            assert abs(v - ref) <= e + ref_err + 1e-14, (v, ref, e)


# ------------------------------------------------------------------ the driver
def test_lookup_and_validation():
    tp = TripleProbabilities(np.array([[0, 1, 2], [1, 2, 4]]), np.array([0.1, 0.2]), np.array([0.01, 0.0]))
    lo, hi = tp.lookup(np.array([1, 0, 0]), np.array([2, 1, 2]), np.array([4, 2, 3]))
    assert np.allclose(lo, [0.2, 0.09, 0.0]) and np.allclose(hi, [0.2, 0.11, 1.0])
    with pytest.raises(ValueError, match="index"):
        TripleProbabilities(np.array([[1, 0, 2]]), np.array([0.1]), np.array([0.0]))
    with pytest.raises(ValueError, match="err"):
        TripleProbabilities(np.array([[0, 1, 2]]), np.array([0.1]), np.array([-1.0]))
    assert unique_triples([[2, 1, 0], [0, 1, 2], [0, 0, 1]]).tolist() == [[0, 1, 2]]


def test_demo_triples_against_monte_carlo():
    """The demo's consecutive triples, summed over obstacles, against a Monte
    Carlo of the collision indicators (5 standard errors)."""
    s = trajrisk.load_scenario("demo")
    d, env = s.distribution(), s.environment
    ev = event_probabilities(d, env, pairs="all")
    t = np.arange(2, d.steps)
    tri = triple_probabilities(d, env, ev, np.stack([t - 2, t - 1, t], axis=1))
    assert tri.index.shape[0] > 0 and tri.err.sum() <= 1e-3 * ev.p.sum()
    n = 50_000
    X = d.sample(n, rng=0)
    hit = env.in_collision(X.reshape(-1, 2)).reshape(n, d.steps)
    r, q, u = tri.index.T
    mc = (hit[:, r] & hit[:, q] & hit[:, u]).mean(axis=0)
    se = np.sqrt(np.maximum(mc, 1 / n) * (1 - mc) / n)
    assert np.all(np.abs(tri.value - mc) <= 5 * se + tri.err)
    PU = np.minimum(ev.p_pair + ev.p_pair_err, 1.0)
    assert np.all(tri.value <= np.minimum(PU[r, q], PU[q, u]) + 1e-15)
