"""trajrisk.screening: the compiled pair bounds (a mass times a conditional
half-plane probability; a bivariate normal of two edge lines) are upper
bounds of the pair mass (against the pair driver and Monte Carlo), and
screening with them leaves every p_st within its error bound."""

import numpy as np
import pytest
import yaml

from trajrisk._ck._events2d import whiten_pairs
from trajrisk._linalg import RANK_TOL
from trajrisk.events import event_probabilities
from trajrisk.gaussian import polygon_mass, polygon_pair_mass
from trajrisk.geometry import Environment, Polytope
from trajrisk.scenario import bundled_path, bundled_scenario, parse_scenario
from trajrisk.screening import pair_bounds


def _random_joint(rng, n):
    """n random joint laws of (x_s, x_t) in 2D: means near the demo's obstacles, correlations up to 0.99."""
    mean_s = rng.uniform(0.1, 0.9, (n, 2))
    step = rng.normal(0, 0.05, (n, 2))
    out = []
    for k in range(n):
        L = rng.normal(0, 1, (4, 4)) * 0.03
        J = L @ L.T + 1e-5 * np.eye(4)
        rho = rng.uniform(0.0, 0.99)
        J[:2, 2:] *= rho
        J[2:, :2] *= rho
        w = np.linalg.eigvalsh(J)
        if w.min() <= 1e-9:
            J += (1e-9 - w.min()) * np.eye(4)
        out.append(J)
    J = np.array(out)
    return mean_s, mean_s + step, J[:, :2, :2], J[:, 2:, 2:], J[:, :2, 2:]


def _bounds(env, ll, mm, ms, mt, Ss, St, C):
    """pair_bounds of the obstacle pairs (ll, mm) under n joint laws, whitened as events.py does."""
    n = ms.shape[0]
    verts = env.padded_vertices
    mean, cov = np.concatenate([ms, mt]), np.concatenate([Ss, St])
    zs, wt, K, generic, _, _ = whiten_pairs(mean, cov, verts, np.arange(n), n + np.arange(n), ll, mm, C, RANK_TOL)
    assert generic.all()
    ps, es = polygon_mass(ms, Ss, verts[ll])
    pt, et = polygon_mass(mt, St, verts[mm])
    return pair_bounds(zs, wt, K, ps + es, pt + et)


def test_pair_bounds_are_above_the_pair_mass():
    env = bundled_scenario("demo").environment
    rng = np.random.default_rng(0)
    n = 400
    ms, mt, Ss, St, C = _random_joint(rng, n)
    L = len(env.obstacles)
    ll, mm = rng.integers(0, L, n), rng.integers(0, L, n)
    b = _bounds(env, ll, mm, ms, mt, Ss, St, C)
    verts = env.padded_vertices
    p, err = polygon_pair_mass(ms, Ss, verts[ll], mt, St, verts[mm], C, tol=1e-13)
    assert np.all(b >= p - err)
    # a useful bound: orders below min(p_s, p_t) for some disjoint pairs
    ps, _ = polygon_mass(ms, Ss, verts[ll])
    pt, _ = polygon_mass(mt, St, verts[mm])
    assert np.any((ll != mm) & (b < 1e-3 * np.minimum(ps, pt)) & (p > 0))


def test_pair_bounds_against_monte_carlo_on_close_obstacles():
    # two boxes 0.02 apart, a strongly correlated step across the gap: the bound holds by 4 SE
    env = Environment(Polytope.box([0, 0], [1, 1]), (Polytope.box([0.3, 0.3], [0.5, 0.5]), Polytope.box([0.52, 0.3], [0.7, 0.5])))
    S = np.array([[1e-3, 0], [0, 1e-3]])
    J = np.block([[S, 0.95 * S], [0.95 * S, S]])
    ms, mt = np.array([[0.48, 0.4]]), np.array([[0.53, 0.4]])
    b = _bounds(env, np.array([0]), np.array([1]), ms, mt, S[None], S[None], (0.95 * S)[None])[0]
    rng = np.random.default_rng(1)
    x = rng.multivariate_normal(np.concatenate([ms[0], mt[0]]), J, size=400_000)
    hit = env.obstacles[0].contains(x[:, :2]) & env.obstacles[1].contains(x[:, 2:])
    mc = hit.mean()
    assert mc > 1e-3  # a case where the bound has something to bound
    assert b >= mc - 4 * np.sqrt(mc * (1 - mc) / x.shape[0])


@pytest.mark.parametrize("noise", [1e-3, 3e-3])
def test_screening_keeps_every_pair_within_its_error(noise, monkeypatch):
    data = yaml.safe_load(bundled_path("demo").read_text())
    sc = parse_scenario(dict(data, noise={"Z": noise, "V": noise}))
    d, env = sc.distribution(), sc.environment
    ev = event_probabilities(d, env, pairs="consecutive")
    import trajrisk.events as E

    monkeypatch.setattr(E, "_bounded", lambda *a, **k: None)  # every obstacle pair to the kernels
    ref = event_probabilities(d, env, pairs="consecutive")
    a, r = ev.p_consecutive, ref.p_consecutive
    ea, er = ev.p_consecutive_err, ref.p_consecutive_err
    assert np.all(np.abs(a - r) <= ea + er)
    assert np.all(ea <= ev.tol)  # the screen spends at most its share of each pair's tol
    assert np.any(a != r)  # the screen skipped something (the test would hold trivially otherwise)
