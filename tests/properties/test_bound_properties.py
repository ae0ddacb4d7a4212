"""Property tests of trajrisk.bounds on enumerated discrete probability spaces.

A random space has a few dozen atoms with probabilities w (plus a "no event"
atom) and 3 to 12 events, each a random set of atoms; then p_t, p_st and the
union are exact sums over atoms.
"""

import os

import numpy as np
from hypothesis import given, settings, HealthCheck
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from trajrisk.bounds import BOUNDS, compute_bounds
from trajrisk.events import EventProbabilities

# The number of examples is the hypothesis profile's (tests/conftest.py: 60 in
# the fast suite, 1000 with -m slow); TRAJRISK_HYPOTHESIS_EXAMPLES=5000 for a stress run.
_N = os.environ.get("TRAJRISK_HYPOTHESIS_EXAMPLES")
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow], **({"max_examples": int(_N)} if _N else {}))


@st.composite
def spaces(draw):
    n = draw(st.integers(3, 12))
    m = draw(st.integers(3, 40))
    w = draw(arrays(np.float64, m, elements=st.floats(0.0, 1.0)))
    if w.sum() == 0.0:
        w[0] = 1.0
    # mass of the atoms that lie in some event may be tiny (rare events)
    mass = draw(st.sampled_from([1.0, 0.5, 1e-2, 1e-6, 1e-12]))
    w = w / w.sum() * mass
    density = draw(st.sampled_from([0.1, 0.3, 0.6, 0.9]))
    u = draw(arrays(np.float64, (n, m), elements=st.floats(0.0, 1.0)))
    B = u < density
    return B, w


def exact(B, w):
    """p (n,), p_pair (n, n), union."""
    p = B.astype(float) @ w
    P = (B * w) @ B.T.astype(float)
    P = (P + P.T) / 2
    np.fill_diagonal(P, p)
    union = float(w[B.any(axis=0)].sum())
    return p, P, union


def make_events(p, P, p_err=None, P_err=None, c=None, c_err=None):
    n = p.size
    i = np.arange(n - 1)
    p_err = np.zeros(n) if p_err is None else p_err
    P_err = np.zeros((n, n)) if P_err is None else P_err
    c = P[i, i + 1] if c is None else c
    c_err = P_err[i, i + 1] if c_err is None else c_err
    return EventProbabilities(p=p, p_err=p_err, p_consecutive=c, p_consecutive_err=c_err, p_pair=P, p_pair_err=P_err)


def check_valid(values, union, S1):
    tol = 1e-12 * S1 + 1e-300
    for name, v in values.items():
        assert 0.0 <= v <= 1.0, name
        if BOUNDS[name].kind == "upper":
            assert v >= union - tol, (name, v, union)
        else:
            assert v <= union + tol, (name, v, union)


def check_orderings(b, S1):
    tol = 1e-12 * S1 + 1e-300
    assert b["hunter"] <= b["kounias"] + tol
    assert b["hunter"] <= b["kwerel"] + tol
    assert b["hunter"] <= b["hunter_chain"] + tol
    assert b["kounias"] <= b["boole"] + tol
    assert b["bonferroni"] <= b["dawson_sankoff"] + tol
    assert b["de_caen"] <= b["kuai_alajaji_takahara"] + tol


@SETTINGS
@given(spaces())
def test_bounds_hold_on_exact_inputs(space):
    B, w = space
    p, P, union = exact(B, w)
    b = compute_bounds(make_events(p, P))
    assert set(b) == set(BOUNDS)
    S1 = p.sum()
    check_valid(b, union, S1)
    check_orderings(b, S1)


@SETTINGS
@given(spaces(), st.data())
def test_widened_bounds_hold_under_perturbed_inputs(space, data):
    """Report each value anywhere within its stated error: every bound must
    still hold for the true union."""
    B, w = space
    p, P, union = exact(B, w)
    n = p.size
    scale = data.draw(st.sampled_from([1e-1, 1e-3, 1e-8]))
    # errors relative to the values, plus a small absolute part
    unit = lambda shape: data.draw(arrays(np.float64, shape, elements=st.floats(0.0, 1.0)))
    sign = lambda shape: data.draw(arrays(np.float64, shape, elements=st.floats(-1.0, 1.0)))
    S1 = p.sum()
    p_err = scale * (p + 1e-3 * S1) * unit(n)
    P_err = scale * (P + 1e-3 * S1) * unit((n, n))
    P_err = np.triu(P_err, 1)
    P_err = P_err + P_err.T
    np.fill_diagonal(P_err, p_err)
    rp = np.clip(p + p_err * sign(n), 0, 1)
    D = np.triu(sign((n, n)), 1)
    rP = np.clip(P + P_err * (D + D.T), 0, 1)
    np.fill_diagonal(rP, rp)
    i = np.arange(n - 1)
    c_err = scale * (P[i, i + 1] + 1e-3 * S1) * unit(n - 1)
    rc = np.clip(P[i, i + 1] + c_err * sign(n - 1), 0, 1)
    ev = make_events(rp, rP, p_err, P_err, rc, c_err)
    b = compute_bounds(ev)
    check_valid(b, union, S1)
    check_orderings(b, S1)


@SETTINGS
@given(spaces())
def test_error_widening_is_monotone(space):
    """Adding error never tightens a bound."""
    B, w = space
    p, P, union = exact(B, w)
    n = p.size
    b0 = compute_bounds(make_events(p, P))
    err = 1e-3 * p.sum()
    E = np.full((n, n), err)
    b1 = compute_bounds(make_events(p, P, np.full(n, err), E))
    for name in b0:
        if BOUNDS[name].kind == "upper":
            assert b1[name] >= b0[name] - 1e-15, name
        else:
            assert b1[name] <= b0[name] + 1e-15, name


@settings(deadline=None)
@given(st.floats(0.0, 20.0), st.floats(0.0, 200.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_dawson_sankoff_monotone_for_fixed_k_and_optimal_k(S1, S2, d1, d2):
    """The claim behind the error widening: each member is increasing in S1,
    decreasing in S2, and the formula's k is the best integer."""
    from trajrisk.bounds.lower import _dawson_sankoff_value

    ks = np.arange(1, 400, dtype=float)
    L = lambda a, b: 2 / (ks + 1) * a - 2 / (ks * (ks + 1)) * b
    assert np.all(L(S1 + d1, S2) >= L(S1, S2))
    assert np.all(L(S1, S2 + d2) <= L(S1, S2))
    if S1 > 0 and 2 * S2 / S1 < 390:
        best = min(1.0, max(0.0, L(S1, S2).max()))
        assert abs(_dawson_sankoff_value(S1, S2) - best) <= 1e-12 * max(1.0, S1)

