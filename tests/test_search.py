"""trajrisk.planning.search: the budgeted label search against every simple path of a small roadmap."""

import numpy as np
import pytest

from trajrisk.closed_loop import Execution
from trajrisk.geometry import Environment, Polytope
from trajrisk.planning.belief import Obstacles, causal_loop, extend, initial_masses
from trajrisk.planning.roadmap import build_roadmap, segment_states
from trajrisk.planning.search import label_search

UNIT = Polytope.box([0, 0], [1, 1])
ENV = Environment(UNIT, [Polytope.box([0.42, 0.30], [0.58, 0.62]), Polytope.box([0.2, 0.75], [0.3, 0.85])])
START, GOAL = np.array([0.1, 0.45]), np.array([0.9, 0.5])
KW = dict(floor=1e-14, pair_floor=1e-8, tol=1e-11)


@pytest.fixture(scope="module")
def small():
    rm = build_roadmap(ENV, START, GOAL, 12, 0.05, radius=0.35, rng=2)
    loop = causal_loop(Execution())
    obs = Obstacles.of(ENV)
    return rm, loop, obs


def _all_paths(rm, loop, obs, longest=np.inf):
    """Every simple path from vertex 0 to vertex 1 not longer than ``longest``, with its length and bound:
    a depth-first enumeration that carries each prefix's belief and bound (an independent driver of
    extend, edge by edge)."""
    n = loop.n
    h = np.linalg.norm(rm.points - rm.points[1], axis=1)
    m0 = initial_masses(obs, rm.points[:1], np.zeros((1, 2, 2)))
    stack = [(0, (), 0.0, float(m0.hi.sum()), np.zeros((1, 2 * n, 2 * n)), np.zeros((1, n, n)), m0)]
    out = []
    while stack:
        u, edges, g, r, S, P, m = stack.pop()
        if u == 1:
            out.append((edges, g, r))
            continue
        seen = {0} | {int(rm.target[e]) for e in edges}
        for e in range(rm.out(u).start, rm.out(u).stop):
            v = int(rm.target[e])
            if v in seen or g + rm.length[e] + h[v] > longest:
                continue
            st = segment_states(rm.points[[u]], rm.points[[v]], rm.steps[[e]])
            ext = extend(loop, obs, S, P, m, st, rm.steps[[e]], rm.clearance[[e]], **KW)
            stack.append((v, edges + (e,), g + rm.length[e], r + float(ext.s1[0] - ext.s2[0]), ext.sigma, ext.prior,
                          ext.masses))
    return out


def _check_against_every_path(rm, loop, obs, longest, quantiles):
    paths = _all_paths(rm, loop, obs, longest)
    L = np.array([p[1] for p in paths])
    R = np.array([p[2] for p in paths])
    order = np.argsort(L)
    # budgets between the risk of the shortest path and that of the safest: the constraint binds
    budgets = np.quantile(R[order[:40]], quantiles)
    assert R[order[0]] > budgets.max()
    for budget in budgets:
        res = label_search(rm, loop, obs, budget, lambda path: 0.0, risk_resolution=0.0, batch=4, **KW)
        feasible = R <= budget
        best = L[feasible].min()
        assert res.length == pytest.approx(best, rel=1e-12)
        k = int(np.flatnonzero(feasible & np.isclose(L, best, rtol=1e-12, atol=0))[0])
        assert res.risk == pytest.approx(R[k], rel=1e-9)
        assert res.risk <= budget
        assert res.path[0] == 0 and res.path[-1] == 1
    return R


def test_shortest_path_within_the_budget_is_found(small):
    rm, loop, obs = small
    _check_against_every_path(rm, loop, obs, 1.3, [0.2, 0.6])


@pytest.mark.slow
def test_shortest_path_within_the_budget_against_every_simple_path(small):
    rm, loop, obs = small
    R = _check_against_every_path(rm, loop, obs, np.inf, [0.1, 0.3, 0.6])
    assert len(R) > 150
    res = label_search(rm, loop, obs, 1.0, lambda path: 0.0, objective="risk", batch=4, **KW)
    assert res.risk == pytest.approx(R.min(), rel=2e-3)


def test_no_path_within_an_impossible_budget(small):
    rm, loop, obs = small
    res = label_search(rm, loop, obs, 1e-30, lambda path: 0.0, **KW)
    assert res.path is None and res.failures == [] and np.isinf(res.length)


def test_goal_paths_the_certificate_rejects_are_passed_over(small):
    rm, loop, obs = small
    first = label_search(rm, loop, obs, 0.5, lambda path: 0.0, risk_resolution=0.0, **KW)
    # reject the first (shortest) path: the search goes on to the next one
    reject = tuple(first.path)
    res = label_search(rm, loop, obs, 0.5, lambda path: 1.0 if tuple(path) == reject else 0.0,
                       risk_resolution=0.0, **KW)
    assert tuple(res.path) != reject and res.length >= first.length
    assert len(res.failures) == 1 and res.failures[0][1] == 1.0
    assert res.stats["certified"] >= 2
    # with a tighter internal budget, the certificate's budget stays the user's
    res = label_search(rm, loop, obs, first.risk * 0.999, lambda path: 0.4, certified_budget=0.5, **KW)
    assert res.path is not None and res.risk <= first.risk * 0.999 and res.certified == 0.4
