"""Property tests of the third-order bounds (trajrisk.bounds.third_order) on
the enumerated probability spaces of test_bound_properties: p_t, p_st and the
triples p_rst the bounds ask for are exact sums over atoms."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from trajrisk.bounds import BOUNDS, compute_bounds
from trajrisk.triples import TripleProbabilities, unique_triples

from test_bound_properties import SETTINGS, check_valid, exact, make_events, spaces

THIRD = [n for n, b in BOUNDS.items() if b.triples is not None]


def exact_triples(B, w, idx):
    r, s, t = idx.T
    return ((B[r] & B[s] & B[t]) * w).sum(axis=1) if idx.size else np.zeros(0)


def with_triples(ev, B, w, keep=None, err=None, rng=None):
    """``ev`` with the exact triples of every third-order bound (a subset
    where ``keep`` is given; each value moved within ``err`` where given)."""
    import dataclasses

    idx = unique_triples(*[BOUNDS[n].triples(ev) for n in THIRD])
    if keep is not None:
        idx = idx[keep(idx.shape[0])]
    val = exact_triples(B, w, idx)
    e = np.zeros(idx.shape[0]) if err is None else err * (val + 1e-3 * w.sum())
    if err is not None:
        val = np.clip(val + e * rng.uniform(-1, 1, val.size), 0, 1)
    return dataclasses.replace(ev, triples=TripleProbabilities(idx, val, e))


def perturbed_events(p, P, scale, rng):
    """Events whose p_t and p_st lie anywhere within errors of relative size ``scale`` of the exact ones."""
    n = p.size
    S1 = p.sum()
    p_err = scale * (p + 1e-3 * S1) * rng.uniform(0, 1, n)
    P_err = np.triu(scale * (P + 1e-3 * S1) * rng.uniform(0, 1, (n, n)), 1)
    P_err = P_err + P_err.T
    np.fill_diagonal(P_err, p_err)
    rp = np.clip(p + p_err * rng.uniform(-1, 1, n), 0, 1)
    D = np.triu(rng.uniform(-1, 1, (n, n)), 1)
    rP = np.clip(P + P_err * (D + D.T), 0, 1)
    np.fill_diagonal(rP, rp)
    return make_events(rp, rP, p_err, P_err)


def check_third_order(b, S1):
    tol = 1e-12 * S1 + 1e-300
    assert b["cherry"] <= b["hunter"] + tol
    assert b["tree4"] <= b["cherry"] + tol
    assert b["window2"] <= b["hunter_chain"] + tol
    assert b["window_lower1"] >= b["bonferroni"] - tol


@SETTINGS
@given(spaces())
def test_third_order_bounds_hold_on_exact_inputs(space):
    B, w = space
    p, P, union = exact(B, w)
    b = compute_bounds(with_triples(make_events(p, P), B, w))
    check_valid(b, union, p.sum())
    check_third_order(b, p.sum())


@SETTINGS
@given(spaces(), st.data())
def test_third_order_bounds_hold_with_some_triples_and_perturbed_inputs(space, data):
    """Only a random subset of the triples (the others screened out), every
    value anywhere within its error bound: still valid for the true union."""
    B, w = space
    p, P, union = exact(B, w)
    S1 = p.sum()
    scale = data.draw(st.sampled_from([1e-1, 1e-3, 0.0]))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    frac = data.draw(st.sampled_from([0.0, 0.5, 1.0]))
    ev = with_triples(perturbed_events(p, P, scale, rng), B, w, keep=lambda k: rng.uniform(size=k) < frac, err=scale,
                      rng=rng)
    b = compute_bounds(ev)
    check_valid(b, union, S1)
    check_third_order(b, S1)


@SETTINGS
@given(spaces())
def test_third_order_bounds_without_triples_fall_back(space):
    """No triples at all: valid, and never better than with the exact ones."""
    B, w = space
    p, P, union = exact(B, w)
    ev = make_events(p, P)
    b0 = compute_bounds(ev, THIRD)
    b1 = compute_bounds(with_triples(ev, B, w), THIRD)
    check_valid(b0, union, p.sum())
    for name in THIRD:
        if BOUNDS[name].kind == "upper":
            assert b1[name] <= b0[name] + 1e-15, name
        else:
            assert b1[name] >= b0[name] - 1e-15, name


@SETTINGS
@given(st.integers(3, 9), st.data())
def test_window2_is_exact_for_events_of_runs(n, data):
    """Events that are runs of consecutive steps of one atom each: the
    union is the sum over atoms, and U_2, L_1 and KAT on the entries are exact."""
    m = data.draw(st.integers(1, 5))
    w = data.draw(arrays(np.float64, m, elements=st.floats(0.01, 1.0)))
    w = w / w.sum() * 0.5
    B = np.zeros((n, m), dtype=bool)
    for j in range(m):
        a = data.draw(st.integers(0, n - 1))
        b = data.draw(st.integers(a, n - 1))
        B[a : b + 1, j] = True
    p, P, union = exact(B, w)
    b = compute_bounds(with_triples(make_events(p, P), B, w), ["window2", "window_lower1", "kat_entries"])
    for name in b:  # one entry per atom: the entry events are disjoint
        assert abs(b[name] - union) <= 1e-12, name


@st.composite
def run_spaces(draw):
    """Atoms that are paths: each in collision over one to three runs of
    consecutive steps (re-entries make the triples matter)."""
    n = draw(st.integers(4, 12))
    m = draw(st.integers(2, 30))
    w = draw(arrays(np.float64, m, elements=st.floats(0.01, 1.0)))
    w = w / w.sum() * draw(st.sampled_from([0.9, 0.5, 1e-3]))
    B = np.zeros((n, m), dtype=bool)
    for j in range(m):
        for _ in range(draw(st.integers(1, 3))):
            a = draw(st.integers(0, n - 1))
            B[a : min(n, a + draw(st.integers(1, 4))), j] = True
    return B, w


def _entry_pairs_exact(B, w):
    """Exact P(F_s F_t) (n, n) of the entry events F_t = E_t and not E_{t-1}."""
    F = B.copy()
    F[1:] &= ~B[:-1]
    return (F * w) @ F.T.astype(float)


@SETTINGS
@given(st.one_of(spaces(), run_spaces()), st.data())
def test_entry_pair_upper_holds_and_refines_the_single_drop(space, data):
    """The upper ends of P(F_s F_t) from pairs and triples hold with the exact
    triples, with a random subset of them and with every value anywhere in
    its error bound; with the exact ones they are never above the
    single-drop bound P(E_s F_t) = p_st - p_{s,t-1,t} that they refine,
    where its triple is held (the pairs screened out by ENTRY_SCREEN ask
    for none: there they exceed it by at most that share of S1 in all)."""
    from trajrisk.bounds.entries import ENTRY_SCREEN, entry_pair_upper
    from trajrisk.triples import _keys

    B, w = space
    p, P, _ = exact(B, w)
    n = p.size
    s, t = np.triu_indices(n, 2)
    truth = _entry_pairs_exact(B, w)[s, t]
    tol = 1e-12 * p.sum() + 1e-300
    ev = with_triples(make_events(p, P), B, w)
    q = entry_pair_upper(ev, s, t)
    assert np.all(q >= truth - tol)
    Fb = B.copy()
    Fb[1:] &= ~B[:-1]
    single = (B * w) @ Fb.T.astype(float)  # P(E_s F_t)
    idx = ev.triples.index
    held = np.isin(_keys(s, t - 1, t, n), _keys(idx[:, 0], idx[:, 1], idx[:, 2], n))
    assert np.all(q[held] <= single[s, t][held] + tol)
    assert np.sum(np.maximum(q - single[s, t], 0.0)[~held]) <= ENTRY_SCREEN * p.sum() + tol
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    frac = data.draw(st.sampled_from([0.0, 0.5]))
    ev = with_triples(make_events(p, P), B, w, keep=lambda k: rng.uniform(size=k) < frac, err=1e-1, rng=rng)
    assert np.all(entry_pair_upper(ev, s, t) >= truth - tol)


@SETTINGS
@given(st.one_of(spaces(), run_spaces()))
def test_entry_screening_costs_at_most_its_share(space):
    """Pairs whose pair-only cap is negligible get no triples, and
    window_lower1 none for the steps whose term cannot be positive: each
    entry bound with only the triples it asks for is within ENTRY_SCREEN x
    S1 of its value with the triples of every pair."""
    import dataclasses

    from trajrisk.bounds import entries

    B, w = space
    p, P, _ = exact(B, w)
    ev = make_events(p, P)

    def exact_for(idx):
        return dataclasses.replace(ev, triples=TripleProbabilities(idx, exact_triples(B, w, idx), np.zeros(len(idx))))

    full = exact_for(entries._entry_pair_triples(*np.triu_indices(p.size, 2)))
    for name in ("window_lower1", "kat_entries"):
        own = exact_for(unique_triples(BOUNDS[name].triples(ev)))
        b_full, b = compute_bounds(full, [name])[name], compute_bounds(own, [name])[name]
        assert b >= b_full - entries.ENTRY_SCREEN * p.sum() - 1e-12 * p.sum(), name


@SETTINGS
@given(st.one_of(spaces(), run_spaces()), st.data())
def test_tree4_terms_hold_one_by_one(space, data):
    """Each term of the four-event tree bound is an upper end of P(E_v, no
    event earlier in its order), whose sum is the union: with the exact
    triples, with a random subset of them and with every value anywhere in
    its error bound, pairs and triples (a sharper check than the sum's)."""
    from trajrisk.bounds.third_order import _tree4_terms

    B, w = space
    p, P, _ = exact(B, w)
    tol = 1e-12 * p.sum() + 1e-300

    def first_hits(pos):
        earlier = pos[None, :] < pos[:, None]  # [v, u]: u before v
        clear = ~(earlier[:, :, None] & B[None, :, :]).any(axis=1)  # (n, m): no earlier event
        return ((B & clear) * w).sum(axis=1)

    term, pos = _tree4_terms(with_triples(make_events(p, P), B, w))
    assert np.all(term >= first_hits(pos) - tol)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    frac = data.draw(st.sampled_from([0.0, 0.5, 1.0]))
    ev = with_triples(perturbed_events(p, P, 1e-1, rng), B, w, keep=lambda k: rng.uniform(size=k) < frac, err=1e-1,
                      rng=rng)
    term, pos = _tree4_terms(ev)
    assert np.all(term >= first_hits(pos) - tol)


@SETTINGS
@given(st.one_of(spaces(), run_spaces()))
def test_tree4_screening_costs_at_most_its_share(space):
    """With only the triples it asks for, tree4 is within TREE4_SCREEN x S1
    of its value with the triples of every candidate."""
    import dataclasses

    from trajrisk.bounds import third_order

    B, w = space
    p, P, _ = exact(B, w)
    ev = make_events(p, P)

    def exact_for(idx):
        idx = unique_triples(idx)
        return dataclasses.replace(ev, triples=TripleProbabilities(idx, exact_triples(B, w, idx), np.zeros(len(idx))))

    full = compute_bounds(exact_for(third_order._tree4_triples(ev, screen=0.0)), ["tree4"])["tree4"]
    own = compute_bounds(exact_for(BOUNDS["tree4"].triples(ev)), ["tree4"])["tree4"]
    assert full - 1e-12 * p.sum() <= own <= full + third_order.TREE4_SCREEN * p.sum() + 1e-12 * p.sum()
