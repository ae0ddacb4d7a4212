"""Tests of trajrisk.bounds: hand-computed worked examples and API."""

import numpy as np
import pytest

from trajrisk.bounds import BOUNDS, available_bounds, compute_bounds, pairs_needed
from trajrisk.events import EventProbabilities

PAPER_NAMES = ["boole", "kwerel", "kounias", "hunter", "hunter_chain", "frechet", "bonferroni", "dawson_sankoff"]


def events_from(p, pairs, p_err=None, pair_err=None, consecutive=None, consecutive_err=None, with_pairs=True):
    p = np.asarray(p, float)
    n = p.size
    P = np.diag(p)
    E = np.zeros((n, n)) if pair_err is None else None
    for (s, t), v in pairs.items():
        P[s, t] = P[t, s] = v
    if pair_err is not None:
        E = np.zeros((n, n))
        for (s, t), v in pair_err.items():
            E[s, t] = E[t, s] = v
    p_err = np.zeros(n) if p_err is None else np.asarray(p_err, float)
    np.fill_diagonal(E, p_err)
    i = np.arange(n - 1)
    c = P[i, i + 1] if consecutive is None else np.asarray(consecutive, float)
    ce = E[i, i + 1] if consecutive_err is None else np.asarray(consecutive_err, float)
    return EventProbabilities(
        p=p, p_err=p_err, p_consecutive=c, p_consecutive_err=ce,
        p_pair=P if with_pairs else None, p_pair_err=E if with_pairs else None,
    )


# --------------------------------------------------------------------------- example A
# Four events, exact inputs (no error).
# p = (0.35, 0.3, 0.2, 0.1)
# p01 = 0.1, p02 = 0.02, p03 = 0.07, p12 = 0.08, p13 = 0.01, p23 = 0.03
EX_A = dict(p=[0.35, 0.3, 0.2, 0.1], pairs={(0, 1): 0.1, (0, 2): 0.02, (0, 3): 0.07, (1, 2): 0.08, (1, 3): 0.01, (2, 3): 0.03})


def expected_a():
    S1 = 0.35 + 0.3 + 0.2 + 0.1  # 0.95
    S2 = 0.1 + 0.02 + 0.07 + 0.08 + 0.01 + 0.03  # 0.31
    # Kounias row sums: r0 = 0.1+0.02+0.07 = 0.19, r1 = 0.1+0.08+0.01 = 0.19,
    # r2 = 0.02+0.08+0.03 = 0.13, r3 = 0.07+0.01+0.03 = 0.11; max = 0.19
    r_max = 0.1 + 0.08 + 0.01
    # Kruskal on weights: 0.1 (0-1), 0.08 (1-2), 0.07 (0-3); tree 3-0-1-2
    tree = 0.1 + 0.08 + 0.07  # 0.25
    chain = 0.1 + 0.08 + 0.03  # 0.21
    # Dawson-Sankoff: 2 S2 / S1 = 0.62 / 0.95 = 0.65..., so k - 1 = 0, k = 1
    k = 1
    # alpha_i = p_i + row sum i
    a = [0.35 + 0.19, 0.3 + 0.19, 0.2 + 0.13, 0.1 + 0.11]  # 0.54, 0.49, 0.33, 0.21
    p = [0.35, 0.3, 0.2, 0.1]
    de_caen = 0.35**2 / 0.54 + 0.3**2 / 0.49 + 0.2**2 / 0.33 + 0.1**2 / 0.21
    # KAT: m_i = a_i / p_i = 1.543, 1.633, 1.65, 2.1 -> floor 1, 1, 1, 2
    m = [0.54 / 0.35, 0.49 / 0.3, 0.33 / 0.2, 0.21 / 0.1]
    kk = [1, 1, 1, 2]
    th = [m[i] - kk[i] for i in range(4)]
    kat = sum(p[i] * ((1 - th[i]) / kk[i] + th[i] / (kk[i] + 1)) for i in range(4))
    return {
        "boole": S1,
        "kwerel": S1 - 2 / 4 * S2,  # 0.795
        "kounias": S1 - r_max,  # 0.76
        "hunter": S1 - tree,  # 0.70
        "hunter_chain": S1 - chain,  # 0.74
        "frechet": 0.35,
        "bonferroni": S1 - S2,  # 0.64
        "dawson_sankoff": 2 / (k + 1) * S1 - 2 / (k * (k + 1)) * S2,  # = S1 - S2
        "de_caen": de_caen,
        "kuai_alajaji_takahara": kat,
    }


# --------------------------------------------------------------------------- example B
# Three strongly overlapping events with error bounds, and p_consecutive given
# separately with its own errors.
EX_B = dict(
    p=[0.5, 0.4, 0.45], p_err=[0.01, 0.02, 0.0],
    pairs={(0, 1): 0.3, (0, 2): 0.35, (1, 2): 0.3},
    pair_err={(0, 1): 0.01, (0, 2): 0.01, (1, 2): 0.05},
    consecutive=[0.3, 0.3], consecutive_err=[0.02, 0.01],
)


def expected_b():
    p_hi = [0.5 + 0.01, 0.4 + 0.02, 0.45 + 0.0]  # 0.51, 0.42, 0.45
    p_lo = [0.5 - 0.01, 0.4 - 0.02, 0.45 - 0.0]  # 0.49, 0.38, 0.45
    S1_hi = p_hi[0] + p_hi[1] + p_hi[2]  # 1.38
    S1_lo = p_lo[0] + p_lo[1] + p_lo[2]  # 1.32
    # pair lower ends: max over the pair and consecutive intervals
    lo01 = max(0.3 - 0.01, 0.3 - 0.02)  # 0.29
    lo12 = max(0.3 - 0.05, 0.3 - 0.01)  # 0.29
    lo02 = 0.35 - 0.01  # 0.34
    # pair upper ends: min of the intervals and of p_hi of both events
    hi01 = min(0.3 + 0.01, 0.3 + 0.02, 0.51, 0.42)  # 0.31
    hi12 = min(0.3 + 0.05, 0.3 + 0.01, 0.42, 0.45)  # 0.31
    hi02 = min(0.35 + 0.01, 0.51, 0.45)  # 0.36
    S2_lo = lo01 + lo02 + lo12  # 0.92
    S2_hi = hi01 + hi02 + hi12  # 0.98
    # Kounias row sums (lower): 0.63, 0.58, 0.63
    r_max = lo01 + lo02
    tree = lo02 + lo01  # the two heaviest edges, 0.34 + 0.29 (tie with 0-1 / 1-2)
    chain = lo01 + lo12
    # Dawson-Sankoff: 2 * 0.98 / 1.32 = 1.48..., k - 1 = 1, k = 2
    k = 2
    a = [p_lo[0] + hi01 + hi02, p_lo[1] + hi01 + hi12, p_lo[2] + hi02 + hi12]  # 1.16, 1.0, 1.12
    de_caen = p_lo[0] ** 2 / a[0] + p_lo[1] ** 2 / a[1] + p_lo[2] ** 2 / a[2]
    m = [a[0] / p_lo[0], a[1] / p_lo[1], a[2] / p_lo[2]]  # 2.37, 2.63, 2.49 -> floor 2
    th = [m[0] - 2, m[1] - 2, m[2] - 2]
    # the KAT formula as printed: theta p^2/(alpha + (1-theta) p) + (1-theta) p^2/(alpha - theta p)
    kat = sum(
        th[i] * p_lo[i] ** 2 / (a[i] + (1 - th[i]) * p_lo[i]) + (1 - th[i]) * p_lo[i] ** 2 / (a[i] - th[i] * p_lo[i])
        for i in range(3)
    )
    return {
        "boole": 1.0,  # min(1, 1.38)
        "kwerel": S1_hi - 2 / 3 * S2_lo,  # 0.7666...
        "kounias": S1_hi - r_max,  # 0.75
        "hunter": S1_hi - tree,  # 0.75
        "hunter_chain": S1_hi - chain,  # 0.80
        "frechet": p_lo[0],  # 0.49
        "bonferroni": S1_lo - S2_hi,  # 0.34
        "dawson_sankoff": 2 / (k + 1) * S1_lo - 2 / (k * (k + 1)) * S2_hi,  # 0.5533...
        "de_caen": de_caen,
        "kuai_alajaji_takahara": kat,
    }


@pytest.mark.parametrize("example, expected", [(EX_A, expected_a), (EX_B, expected_b)], ids=["A", "B"])
def test_worked_examples(example, expected):
    got = compute_bounds(events_from(**example))
    want = expected()
    assert set(want) <= set(got)
    for name, value in want.items():
        assert abs(got[name] - value) <= 1e-15, (name, got[name], value)


def test_worked_example_b_by_hand():
    # example B's bounds from the library against the numbers worked out by
    # hand in the comments above (S1 = 1.38 at the upper ends, 0.88 at the
    # lower ends; S2 = 0.92 at the lower ends, 0.98 at the upper ends)
    got = compute_bounds(events_from(**EX_B))
    assert got["boole"] == 1.0
    assert got["kwerel"] == pytest.approx(1.38 - 0.92 * 2 / 3, abs=1e-14)
    assert got["kounias"] == pytest.approx(0.75, abs=1e-14)
    assert got["hunter"] == pytest.approx(0.75, abs=1e-14)
    assert got["hunter_chain"] == pytest.approx(0.80, abs=1e-14)
    assert got["frechet"] == pytest.approx(0.49, abs=1e-14)
    assert got["bonferroni"] == pytest.approx(0.34, abs=1e-14)
    assert got["dawson_sankoff"] == pytest.approx(0.88 - 0.98 / 3, abs=1e-14)


def test_registry_names_and_kinds():
    for name in PAPER_NAMES + ["de_caen", "kuai_alajaji_takahara"]:
        assert name in BOUNDS
        assert BOUNDS[name].name == name
    kinds = {n: BOUNDS[n].kind for n in BOUNDS}
    assert {n for n in PAPER_NAMES if kinds[n] == "upper"} == {"boole", "kwerel", "kounias", "hunter", "hunter_chain"}
    assert BOUNDS["boole"].needs == "p" and BOUNDS["frechet"].needs == "p"
    assert BOUNDS["hunter_chain"].needs == "consecutive"
    assert all(BOUNDS[n].reference for n in BOUNDS)


def test_pairs_needed():
    assert pairs_needed(["boole", "frechet"]) == "none"
    assert pairs_needed(["boole", "hunter_chain"]) == "consecutive"
    assert pairs_needed(["boole", "hunter"]) == "all"
    assert pairs_needed([]) == "none"
    assert pairs_needed() == "all"
    with pytest.raises(KeyError):
        pairs_needed(["nope"])


def test_consecutive_only_events():
    ev = events_from(**EX_A, with_pairs=False)
    assert set(available_bounds(ev)) == {"boole", "hunter_chain", "frechet"}
    got = compute_bounds(ev)
    assert got["hunter_chain"] == pytest.approx(0.74, abs=1e-15)
    with pytest.raises(ValueError, match="pair"):
        compute_bounds(ev, ["hunter"])
    with pytest.raises(KeyError):
        compute_bounds(ev, ["nope"])


def test_p_only_events():
    ev = EventProbabilities(p=np.array([0.1, 0.2]), p_err=np.zeros(2), p_consecutive=np.full(1, np.nan), p_consecutive_err=np.full(1, np.nan))
    assert set(available_bounds(ev)) == {"boole", "frechet"}
    assert compute_bounds(ev) == pytest.approx({"boole": 0.3, "frechet": 0.2})
    with pytest.raises(ValueError):
        compute_bounds(ev, ["hunter_chain"])


def test_single_event_all_bounds_equal_p():
    ev = events_from(p=[0.3], pairs={})
    got = compute_bounds(ev)
    assert set(got) == set(BOUNDS)
    for name, v in got.items():
        assert v == pytest.approx(0.3, abs=1e-15), name


def test_zero_probabilities():
    ev = events_from(p=[0.0, 0.0, 0.0], pairs={})
    assert all(v == 0.0 for v in compute_bounds(ev).values())


def test_hunter_on_a_forest():
    # two disconnected components {0, 1}, {2, 3}: csgraph drops zero edges;
    # the forest 0-1, 2-3 carries the whole weight.
    ev = events_from(p=[0.2, 0.2, 0.1, 0.1], pairs={(0, 1): 0.15, (2, 3): 0.05})
    got = compute_bounds(ev)
    assert got["hunter"] == pytest.approx(0.6 - 0.2, abs=1e-15)
    assert got["hunter_chain"] == pytest.approx(0.6 - 0.2, abs=1e-15)
    # the union here may be as small as 0.25 (nested events): 0.2 + 0.1 - ... ; lower bounds
    assert got["dawson_sankoff"] <= got["hunter"]


def test_upper_bounds_clip_at_one_and_lower_at_zero():
    # five events of 0.5 overlapping by 0.3 pairwise: S1 = 2.5, S2 = 10 * 0.3 = 3
    ev = events_from(p=[0.5] * 5, pairs={(s, t): 0.3 for s in range(5) for t in range(s + 1, 5)})
    got = compute_bounds(ev)
    assert got["boole"] == 1.0
    assert got["bonferroni"] == 0.0
    assert all(0.0 <= v <= 1.0 for v in got.values())


def test_tiny_probabilities_keep_relative_accuracy():
    # events with p ~ 1e-200: no underflow to nonsense
    p = np.array([1e-200, 2e-200, 3e-200])
    ev = events_from(p=p, pairs={(0, 1): 5e-201, (1, 2): 1e-200, (0, 2): 1e-201})
    got = compute_bounds(ev)
    assert got["boole"] == pytest.approx(6e-200, rel=1e-14)
    assert got["hunter"] == pytest.approx(6e-200 - 1.5e-200, rel=1e-14)
    assert 0 < got["de_caen"] <= got["kuai_alajaji_takahara"] <= got["hunter"]


def test_large_matrix_of_1001_events():
    rng = np.random.default_rng(0)
    n = 1001
    p = rng.uniform(0, 1e-3, n)
    P = np.minimum(p[:, None], p[None, :]) * rng.uniform(0, 1, (n, n))
    P = np.triu(P, 1)
    P = P + P.T
    np.fill_diagonal(P, p)
    ev = EventProbabilities(p=p, p_err=np.zeros(n), p_consecutive=P[np.arange(n - 1), np.arange(1, n)],
                            p_consecutive_err=np.zeros(n - 1), p_pair=P, p_pair_err=np.zeros((n, n)))
    out = compute_bounds(ev)  # vectorized: runs in milliseconds (benchmarks/run.py times it)
    assert all(0.0 <= v <= 1.0 for v in out.values())


def test_hunter_keeps_edges_lighter_than_1e_8():
    # scipy's dense csgraph input masks values within 1e-8 of zero; the
    # implementation must not lose these edges.
    ev = events_from(p=[1e-12] * 3, pairs={(0, 1): 1e-12, (0, 2): 1e-12, (1, 2): 1e-12})
    got = compute_bounds(ev)
    assert got["hunter"] == pytest.approx(1e-12, rel=1e-14)


@pytest.mark.slow
def test_bounds_bracket_monte_carlo_on_a_ground_robot():
    """End to end: event probabilities of an LQG-tracked plan, every lower
    bound below and every upper bound above a Monte Carlo estimate (4 SE)."""
    from trajrisk.closed_loop import closed_loop_distribution
    from trajrisk.estimators import monte_carlo
    from trajrisk.events import event_probabilities
    from trajrisk.geometry import Environment, Polytope
    from trajrisk.plans import Plan
    from trajrisk.models import ground_robot

    plan = Plan.from_waypoints([[0.1, 0.1], [0.5, 0.8], [0.9, 0.9]], steps=40)
    system = ground_robot(plan, Z=1e-3, V=1e-3)
    dist = closed_loop_distribution(system, plan)
    # polygons beside the two legs of the plan, ~2.5 position sd away
    d = 0.03
    t1, n1 = np.array([0.4, 0.7]) / np.hypot(0.4, 0.7), np.array([0.7, -0.4]) / np.hypot(0.4, 0.7)
    t2, n2 = np.array([0.4, 0.1]) / np.hypot(0.4, 0.1), np.array([-0.1, 0.4]) / np.hypot(0.4, 0.1)
    c1, c2 = np.array([0.3, 0.45]), np.array([0.7, 0.85])
    env = Environment(Polytope.box([0, 0], [1, 1]), [
        Polytope.from_vertices([c1 + d * n1 - 0.05 * t1, c1 + d * n1 + 0.05 * t1, c1 + (d + 0.05) * n1 + 0.08 * t1,
                                c1 + (d + 0.06) * n1 - 0.03 * t1]),
        Polytope.from_vertices([c2 + d * n2 - 0.04 * t2, c2 + d * n2 + 0.06 * t2, c2 + (d + 0.04) * n2]),
    ])
    ev = event_probabilities(dist, env, pairs="all")
    b = compute_bounds(ev)
    mc = monte_carlo(dist, env, samples=400_000, rng=0)
    assert 1e-3 < mc.value < 0.5, mc
    assert b["hunter"] < b["boole"] and b["dawson_sankoff"] > b["frechet"]  # the pairs matter here
    for name, v in b.items():
        if BOUNDS[name].kind == "upper":
            assert v >= mc.value - 4 * mc.std_error, (name, v, mc)
        else:
            assert v <= mc.value + 4 * mc.std_error, (name, v, mc)
