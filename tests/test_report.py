"""The report: every bound on the bundled demo and the example scenarios, checked
against Monte Carlo (fast: 2e4 samples; slow: 1e6 samples, 4 standard errors)."""


import numpy as np
import pytest

import trajrisk
from trajrisk.bounds import default_bounds
from trajrisk.scenario import bundled_path, load_scenario

SCENARIOS = [bundled_path(n) for n in ("demo", "rare", "corridor", "double_integrator")]


def _check_against_mc(report, n_se=4.0):
    mc = report.estimates["monte_carlo"]
    se = max(mc.std_error, np.sqrt(0.25 / mc.samples) * 1e-3)
    for b in report.bounds.values():
        if b.kind == "upper":
            assert b.value >= mc.value - n_se * se, (b.name, b.value, mc.value, se)
        else:
            assert b.value <= mc.value + n_se * se, (b.name, b.value, mc.value, se)


def _check_order(report):
    """The orders that hold on one set of inputs; the chain bound comes from its
    own (consecutive-only) computation, whose values may differ from the
    all-pairs ones within their error bounds, hence its tolerance."""
    v = {n: b.value for n, b in report.bounds.items()}
    lowers = [b.value for b in report.bounds.values() if b.kind == "lower"]
    uppers = [b.value for b in report.bounds.values() if b.kind == "upper"]
    slack = 2 * report.steps * report.events.max_abs_error
    assert max(lowers) <= min(uppers) + slack
    assert v["hunter"] <= v["kounias"] + 1e-15 <= v["boole"] + 2e-15
    assert v["hunter"] <= v["kwerel"] + 1e-15
    assert v["hunter"] <= v["hunter_chain"] + slack
    assert v["bonferroni"] <= v["dawson_sankoff"] + 1e-15


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_bounds_bracket_monte_carlo(path):
    report = trajrisk.evaluate(load_scenario(path), samples=20_000, rng=11)
    assert set(default_bounds()) == set(report.bounds)
    _check_order(report)
    _check_against_mc(report)


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_bounds_bracket_monte_carlo_1e6(path):
    report = trajrisk.evaluate(load_scenario(path), samples=1_000_000, rng=2024)
    _check_order(report)
    _check_against_mc(report)


def test_report_contract_and_selection():
    s = load_scenario(bundled_path("demo"))
    r = trajrisk.evaluate(s, bounds=["boole", "hunter_chain"], samples=0)
    assert list(r.bounds) == ["boole", "hunter_chain"]
    assert r.events.p_pair is None  # the chain bound never pays for all pairs
    d = r.to_dict()
    assert d["steps"] == s.plan.T + 1 and d["estimates"] == {}
    assert d["bounds"]["boole"]["kind"] == "upper"
    full = trajrisk.evaluate(s, samples=0)
    assert full.bounds["boole"].value == r.bounds["boole"].value
    assert full.bounds["hunter_chain"].value == r.bounds["hunter_chain"].value
    assert full.events.p_pair is not None
    assert "hunter" in full.table() and "boole" in full.table()
    with pytest.raises(ValueError, match="bounds: unknown bound 'x'"):
        trajrisk.evaluate(s, bounds=["x"], samples=0)


def test_importance_sampling_in_the_report_agrees_with_the_bounds():
    """On the rare scenario (about 9e-4) the mixture importance sampler lies
    between the best lower and upper bounds, with a far narrower interval than
    Monte Carlo of the same cost."""
    r = trajrisk.evaluate(load_scenario(bundled_path("rare")), samples=0, importance=20_000, rng=3)
    est = r.estimates["importance_sampling"]
    best_upper = min(b.value for b in r.bounds.values() if b.kind == "upper")
    best_lower = max(b.value for b in r.bounds.values() if b.kind == "lower")
    assert best_lower - 4 * est.std_error <= est.value <= best_upper + 4 * est.std_error
    assert est.std_error < 0.05 * est.value
    assert "importance_sampling" in r.to_dict()["estimates"]


RARE_PLAN = """
obstacles:
  - box: {low: [0.45, 0.59], high: [0.65, 0.75]}
plan:
  waypoints: [[0.05, 0.5], [0.95, 0.5]]
  step: 0.02
"""


def test_default_tolerance_follows_a_rare_risk():
    # a risk of about 2e-12: the default tol is relative to it, so the lower
    # bounds sit near the importance-sampling estimate (an absolute 1e-10
    # would leave them ten times below, silently)
    import yaml

    from trajrisk.scenario import parse_scenario

    sc = parse_scenario(yaml.safe_load(RARE_PLAN))
    r = trajrisk.evaluate(sc, samples=0, importance=20_000, rng=1)
    est = r.estimates["importance_sampling"]
    assert 1e-12 < est.value < 5e-12 and r.events.tol <= 1e-3 * r.bounds["boole"].value
    assert r.bounds["dawson_sankoff"].value >= 0.9 * est.value
    assert r.bounds["hunter"].value >= est.value - 4 * est.std_error
    assert r.warnings == ()
    coarse = trajrisk.evaluate(sc, samples=0, tol=1e-10, bounds=["boole", "dawson_sankoff"])
    assert coarse.bounds["dawson_sankoff"].value < 0.2 * est.value
    assert any(w.startswith("dawson_sankoff: its numerical error") for w in coarse.warnings)


def test_tolerance_below_double_precision_is_raised_and_memory_bounded():
    # a tolerance no double can meet is raised to 8 ulps of the largest p_t,
    # with a warning, and the adaptive quadrature's memory stays bounded
    import tracemalloc

    sc = trajrisk.load_scenario("rare")
    tracemalloc.start()
    r = trajrisk.evaluate(sc, samples=0, tol=1e-300, bounds=["boole", "hunter_chain"])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200 * 2**20
    assert r.events.tol == pytest.approx(8 * np.finfo(float).eps * r.events.p.max(), rel=1e-6)
    assert any(w.startswith("tol: 1e-300 is below what double precision can deliver") for w in r.warnings)
