"""The third-order bounds (trajrisk.bounds.third_order) in the pipeline: on
the demo with its triples, in the report and its JSON, and their fallbacks."""

import json

import pytest

import trajrisk
from trajrisk.bounds import BOUNDS, compute_bounds, default_bounds
from trajrisk.events import event_probabilities

THIRD = ["cherry", "tree4", "window2", "window_lower1"]


@pytest.fixture(scope="module")
def demo_report():
    s = trajrisk.load_scenario("demo")
    return trajrisk.evaluate(s, bounds=list(BOUNDS), samples=100_000, rng=3)


def test_registered_with_references_and_not_default():
    for name in THIRD:
        b = BOUNDS[name]
        assert b.triples is not None and b.reference
        assert name not in default_bounds()


def test_demo_bracket_and_orderings(demo_report):
    v = {n: b.value for n, b in demo_report.bounds.items()}
    mc = demo_report.estimates["monte_carlo"]
    lo, hi = mc.ci95
    assert v["cherry"] <= v["hunter"] + 1e-15
    assert v["tree4"] <= v["cherry"] + 1e-15
    assert v["window2"] <= v["hunter_chain"] + 1e-15
    assert v["window_lower1"] >= v["bonferroni"] - 1e-15
    for n in THIRD:
        if BOUNDS[n].kind == "upper":
            assert v[n] >= lo
        else:
            assert v[n] <= hi
        assert not demo_report.bounds[n].certified  # the triples' quadrature error is estimated
    # the triples close most of the bracket the pairs leave on the demo
    assert v["cherry"] < v["hunter"] and v["window_lower1"] > v["kuai_alajaji_takahara"]


def test_best_bounds_in_report_table_and_json(demo_report):
    up, up_name = demo_report.best_upper
    low, low_name = demo_report.best_lower
    uppers = {n: b.value for n, b in demo_report.bounds.items() if b.kind == "upper"}
    lowers = {n: b.value for n, b in demo_report.bounds.items() if b.kind == "lower"}
    assert up == min(uppers.values()) and uppers[up_name] == up
    assert low == max(lowers.values()) and lowers[low_name] == low
    d = json.loads(json.dumps(demo_report.to_dict()))
    assert d["best_upper"] == {"value": up, "bound": up_name}
    assert d["best_lower"] == {"value": low, "bound": low_name}
    table = demo_report.table()
    assert "best_upper" in table and f"({low_name})" in table


def test_without_triples_the_bounds_fall_back_to_their_parents():
    s = trajrisk.load_scenario("demo")
    ev = event_probabilities(s.distribution(), s.environment, pairs="all")
    b = compute_bounds(ev)
    assert b["window2"] <= b["hunter_chain"] and b["cherry"] <= b["hunter"] and b["tree4"] <= b["cherry"]
    assert b["window_lower1"] >= b["bonferroni"]
    assert 0 <= b["window_lower1"] <= b["cherry"]


def test_cli_bounds_all_json(tmp_path, capsys):
    from trajrisk.cli import main

    assert main(["evaluate", "demo", "--json", "--samples", "0", "--bounds", "window2,hunter_chain"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["bounds"]) == {"window2", "hunter_chain"}
    assert d["best_upper"]["bound"] == "window2" and d["best_lower"] is None


@pytest.mark.slow
def test_entry_bounds_on_the_demo_with_its_noise_tripled():
    """Risk about 0.41: the entry bounds, whose P(F_s F_t) read the triples
    (s-1, s, t) beside (s, t-1, t), stay below Monte Carlo and within 10% of
    it (with (s, t-1, t) alone they were 17% below); the cherry tree within
    10% above."""
    import yaml

    from trajrisk.scenario import bundled_path, parse_scenario

    data = yaml.safe_load(bundled_path("demo").read_text())
    s = parse_scenario(dict(data, noise={"Z": 3.0e-3, "V": 3.0e-3}))
    rep = trajrisk.evaluate(s, bounds=list(BOUNDS), samples=100_000, rng=5)
    mc = rep.estimates["monte_carlo"]
    lo, hi = mc.ci95
    low, low_name = rep.best_lower
    up, _ = rep.best_upper
    assert low_name in ("kat_entries", "window_lower1")
    assert low <= hi and low >= 0.9 * mc.value
    assert up >= lo and up <= 1.1 * mc.value
