"""trajrisk.planning.belief: the causal loop, and the chain bound added up step by step,
against the loop and the event probabilities of evaluate."""

import numpy as np
import pytest
from scipy.special import ndtr

from trajrisk.bounds import compute_bounds
from trajrisk.closed_loop import Execution
from trajrisk.events import event_probabilities
from trajrisk.gaussian import polygon_mass
from trajrisk.geometry import Environment, Polytope
from trajrisk.models import ModelSpec
from trajrisk.planning.belief import Obstacles, _masses, causal_loop, extend, initial_masses
from trajrisk.planning.roadmap import path_plan, segment_obstacle_distances

UNIT = Polytope.box([0, 0], [1, 1])
ENV = Environment(UNIT, [
    Polytope.from_vertices([[0.30, 0.20], [0.45, 0.25], [0.40, 0.42]]),
    Polytope.box([0.55, 0.45], [0.75, 0.60]),
    Polytope.from_vertices([[0.20, 0.60], [0.35, 0.55], [0.32, 0.80], [0.18, 0.75]]),
])
# a path that passes close to all three obstacles
WAYPOINTS = np.array([[0.05, 0.05], [0.47, 0.20], [0.52, 0.45], [0.50, 0.62], [0.36, 0.52], [0.40, 0.90]])


def _whole_path(loop, plan, env, horizon=True, **kw):
    obs = Obstacles.of(env)
    st = plan.states
    T = plan.T
    n = loop.n
    m0 = initial_masses(obs, st[:1], np.zeros((1, 2, 2)))
    D = segment_obstacle_distances(env, st[1:], st[1:])
    ext = extend(loop, obs, np.zeros((1, 2 * n, 2 * n)), np.zeros((1, n, n)), m0, st[None], np.array([T]), D[None],
                 horizon=np.array([T]) if horizon else None, offset=np.array([0]), **kw)
    return m0, ext


@pytest.mark.parametrize("q, r", [(1.0, 1.0), (2.0, 0.5), (0.3, 4.0)])
def test_stationary_gain_is_the_riccati_fixed_point(q, r):
    loop = causal_loop(Execution(Q=q, R=r))
    # cost on x_{t+1}, A = B = I: h = q + h - h^2 / (h + r), so h^2 = q (h + r)
    h = 0.5 * (q + np.sqrt(q * q + 4 * q * r))
    np.testing.assert_allclose(loop.F, -h / (h + r) * np.eye(2), rtol=1e-13)
    # one step to go: H = Q, F = -(Q + R)^{-1} Q
    np.testing.assert_allclose(loop.F_to_go[0], -q / (q + r) * np.eye(2), rtol=1e-13)
    np.testing.assert_array_equal(loop.F_to_go[-1], loop.F)


def test_extend_with_the_horizon_is_the_loop_of_evaluate():
    ex = Execution(ModelSpec("ground_robot", {"Z": 2e-3, "V": np.diag([1e-3, 3e-3])}), Q=1.5, R=0.7)
    loop = causal_loop(ex)
    plan = path_plan(WAYPOINTS, 0.03)
    dist = ex.distribution(plan)
    m0, ext = _whole_path(loop, plan, ENV, record=True)
    S = ext.history[0][0]
    np.testing.assert_allclose(S, dist.state_cov, rtol=0, atol=1e-14 * np.abs(dist.state_cov).max())
    # the causal loop differs only in the last steps
    _, causal = _whole_path(loop, plan, ENV, horizon=False, record=True)
    Sc = causal.history[0][0]
    K = len(loop.F_to_go)
    np.testing.assert_allclose(Sc[: plan.T - K + 2], dist.state_cov[: plan.T - K + 2], rtol=0, atol=1e-18)
    assert np.abs(Sc[-1] - dist.state_cov[-1]).max() > 1e-3 * np.abs(dist.state_cov[-1]).max()


def test_the_sum_over_steps_is_the_chain_bound_of_evaluate():
    ex = Execution()
    loop = causal_loop(ex)
    plan = path_plan(WAYPOINTS, 0.02)
    ev = event_probabilities(ex.distribution(plan), ENV, pairs="consecutive")
    ref = compute_bounds(ev, ["hunter_chain", "boole"])
    assert 0.01 < ref["hunter_chain"] < 0.5 and ref["hunter_chain"] < 0.9 * ref["boole"]
    m0, ext = _whole_path(loop, plan, ENV, floor=0.0, pair_floor=0.0)
    chain = m0.hi.sum() + ext.s1[0] - ext.s2[0]
    # both are upper bounds of the same quantity from the same kernels; this one is never the smaller by more
    # than the kernels' errors, and with nothing screened the two agree to them
    assert ref["hunter_chain"] - 1e-9 <= chain <= ref["hunter_chain"] + 1e-8
    _, boole = _whole_path(loop, plan, ENV, pairs=False, floor=0.0)
    assert ref["boole"] - 1e-12 <= m0.hi.sum() + boole.s1[0] <= ref["boole"] + 1e-9
    assert np.all(boole.s2 == 0) and boole.kernel_pairs == 0
    # screening only raises it, by at most what it was allowed to
    _, screened = _whole_path(loop, plan, ENV, floor=1e-9, pair_floor=1e-6)
    loose = m0.hi.sum() + screened.s1[0] - screened.s2[0]
    assert chain - 1e-12 <= loose <= chain + plan.steps * (3 * 1e-9 + 1e-6)
    assert screened.kernel_pairs < ext.kernel_pairs and screened.kernel_masses < ext.kernel_masses


def test_edges_add_up_to_the_path():
    loop = causal_loop(Execution())
    obs = Obstacles.of(ENV)
    plan = path_plan(WAYPOINTS, 0.02)
    st, T = plan.states, plan.T
    D = segment_obstacle_distances(ENV, st[1:], st[1:])
    m0 = initial_masses(obs, st[:1], np.zeros((1, 2, 2)))
    z4, z2 = np.zeros((1, 4, 4)), np.zeros((1, 2, 2))
    whole = extend(loop, obs, z4, z2, m0, st[None], np.array([T]), D[None])
    k = 23
    first = extend(loop, obs, z4, z2, m0, st[None, : k + 1], np.array([k]), D[None, :k])
    second = extend(loop, obs, first.sigma, first.prior, first.masses, st[None, k:], np.array([T - k]), D[None, k:])
    np.testing.assert_allclose(first.s1 + second.s1, whole.s1, rtol=1e-14)
    np.testing.assert_allclose(first.s2 + second.s2, whole.s2, rtol=1e-14)
    np.testing.assert_array_equal(second.sigma, whole.sigma)
    np.testing.assert_allclose(np.concatenate([first.step_risk[0], second.step_risk[0]]), whole.step_risk[0],
                               rtol=1e-12, atol=1e-18)


def test_a_batch_of_uneven_paths_is_each_path_alone():
    loop = causal_loop(Execution())
    obs = Obstacles.of(ENV)
    rng = np.random.default_rng(3)
    starts = np.array([[0.05, 0.05], [0.5, 0.3], [0.1, 0.5], [0.47, 0.5]])
    ends = starts + rng.uniform(-0.1, 0.1, starts.shape)
    counts = np.array([3, 6, 1, 4])
    from trajrisk.planning.roadmap import segment_states

    states = segment_states(starts, ends, counts)
    D = segment_obstacle_distances(ENV, starts, ends)
    S0 = np.stack([np.diag([1e-4, 2e-4, 5e-5, 5e-5])] * 4)
    P0 = np.stack([np.eye(2) * 1e-4] * 4)
    m0 = initial_masses(obs, starts, S0[:, :2, :2])
    batch = extend(loop, obs, S0, P0, m0, states, counts, D)
    for i in range(4):
        one = extend(loop, obs, S0[i : i + 1], P0[i : i + 1], m0.take([i]), states[i : i + 1, : counts[i] + 1],
                     counts[i : i + 1], D[i : i + 1])
        np.testing.assert_allclose(one.s1, batch.s1[i : i + 1], rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(one.s2, batch.s2[i : i + 1], rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(one.sigma[0], batch.sigma[i], rtol=1e-13)


def test_screening_bound_is_an_upper_bound():
    rng = np.random.default_rng(7)
    obs = Obstacles.of(ENV)
    N = 400
    mean = rng.uniform(0, 1, (N, 2))
    mean = mean[~ENV.in_collision(mean)]
    A = rng.normal(size=(len(mean), 2, 2)) * rng.uniform(0.005, 0.05, (len(mean), 1, 1))
    cov = A @ np.swapaxes(A, 1, 2)
    D = segment_obstacle_distances(ENV, mean, mean)
    p, err, hi, _ = _masses(obs, mean, cov, D, floor=1.0)  # bound everything
    assert np.all(np.isnan(p))
    exact = np.stack([polygon_mass(mean, cov, obs.vertices[l])[0] for l in range(obs.L)], axis=1)
    assert np.all(hi >= exact)
    # the bound is Phi(-D / sigma_max)
    sig = np.sqrt(np.linalg.eigvalsh(cov)[:, -1])
    np.testing.assert_allclose(hi, ndtr(-D * (1 - 1e-12) / sig[:, None]), rtol=1e-9, atol=1e-300)


def test_threshold_prunes_only_what_provably_exceeds_it():
    loop = causal_loop(Execution())
    obs = Obstacles.of(ENV)
    rng = np.random.default_rng(11)
    starts = rng.uniform(0.05, 0.95, (60, 2))
    ends = starts + rng.uniform(-0.08, 0.08, starts.shape)
    ok = ~ENV.in_collision(starts) & ENV.segments_free(starts, ends)
    starts, ends = starts[ok], ends[ok]
    counts = np.full(len(starts), 4)
    from trajrisk.planning.roadmap import segment_states

    states = segment_states(starts, ends, counts)
    D = segment_obstacle_distances(ENV, starts, ends)
    S0 = np.broadcast_to(np.diag([1.2e-4, 1.2e-4, 4e-5, 4e-5]), (len(starts), 4, 4)).copy()
    P0 = np.broadcast_to(np.eye(2) * 1e-4, (len(starts), 2, 2)).copy()
    m0 = initial_masses(obs, starts, S0[:, :2, :2])
    full = extend(loop, obs, S0, P0, m0, states, counts, D)
    inc = full.s1 - full.s2
    threshold = np.full(len(starts), np.median(inc[inc > 1e-6]))
    cut = extend(loop, obs, S0, P0, m0, states, counts, D, threshold=threshold)
    assert cut.pruned.any() and not cut.pruned.all()
    assert np.all(inc[cut.pruned] > threshold[cut.pruned])
    keep = ~cut.pruned
    np.testing.assert_array_equal(cut.s2[keep], full.s2[keep])
    assert cut.kernel_pairs < full.kernel_pairs


def test_step_noise_of_the_ground_robot():
    loop = causal_loop(Execution(ModelSpec("ground_robot", {"Z": 3e-3, "V": 2e-3})))
    x0 = np.array([[0.0, 0.0], [0.5, 0.5]])
    x1 = np.array([[0.03, 0.04], [0.5, 0.52]])
    W, V = loop.step_noise(x0, x1)
    np.testing.assert_allclose(W, np.array([0.05, 0.02])[:, None, None] * 3e-3 * np.eye(2), rtol=1e-14)
    np.testing.assert_allclose(V, np.broadcast_to(2e-3 * np.eye(2), (2, 2, 2)))


def test_causal_loop_rejects_what_it_cannot_run():
    lin = ModelSpec("linear", {"A": np.eye(4), "B": np.eye(4)[:, :2], "C": np.eye(4)[:2], "W": 1e-4 * np.eye(4),
                               "V": 1e-4 * np.eye(2), "position": np.eye(4)[:2]})
    with pytest.raises(ValueError, match="execution: planning needs a model whose state is the position"):
        causal_loop(Execution(lin))
    with pytest.raises(ValueError, match="execution.Q: the planner needs one weight"):
        causal_loop(Execution(Q=np.stack([np.eye(2)] * 5)))
