"""Tests of the compiled polygon mass to absolute accuracy
(``trajrisk._ck._polygon2d``): branch for branch the numpy function of
tests/oracles/cell_pairs.py, and its accuracy where edges are bounded."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from trajrisk._ck import _polygon2d as G2

from oracles.cell_pairs import _fast_std_polygon_mass
from test_ck_pair2d import rand_poly


pytestmark = pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")


# ------------------------------------------------------------ polygon masses
def test_compiled_polygon_masses_are_the_numpy_ones():
    # branch for branch the numpy function of the oracle (origin inside, outside,
    # on an edge, at a vertex; far edges), and within error of the accurate mass
    from trajrisk.gaussian import std_polygon_mass

    rng = np.random.default_rng(12)
    W = np.stack([rand_poly(rng, rng.normal(0, 4, 2), rng.uniform(0.1, 3)) for _ in range(3000)])
    sq = np.array([[0, -1], [2, -1], [2, 1], [0, 1.0]])
    tri = np.array([[0, 0], [2, 0], [0, 2.0]])
    pad = lambda P: np.concatenate([P, np.repeat(P[-1:], 7 - len(P), axis=0)])  # noqa: E731
    W = np.concatenate([W, np.stack([pad(sq), pad(tri), pad(sq - [1, 0]), pad(sq + [20, 0])])])
    a, ea = _fast_std_polygon_mass(W)
    b, eb = G2.std_polygon_masses(W)
    assert np.all(np.abs(a - b) <= 1e-15) and np.allclose(ea, eb, rtol=0, atol=1e-18)
    ref, eref = std_polygon_mass(W)
    assert np.all(np.abs(b - ref) <= eb + eref)
    # boxes in closed form: the origin on an edge, and inside
    band = ndtr(1) - ndtr(-1)
    assert b[-4] == pytest.approx((ndtr(2) - 0.5) * band, abs=1e-15)
    assert b[-2] == pytest.approx(band * band, abs=1e-15)


@pytest.mark.parametrize("accuracy", [1e-12, 1e-8, 1e-4])
def test_polygon_masses_to_an_accuracy(accuracy):
    # edges whose bound 2 Q(h) is within the accuracy are bounded, not integrated
    from trajrisk.gaussian import std_polygon_mass

    rng = np.random.default_rng(int(-np.log10(accuracy)))
    W = np.stack([rand_poly(rng, rng.normal(0, 4, 2), rng.uniform(0.1, 3)) for _ in range(2000)])
    p, e = G2.std_polygon_masses(W, accuracy)
    ref, eref = std_polygon_mass(W)
    assert np.all(np.abs(p - ref) <= e + eref)
    assert np.all(e <= 1e-14 + 7 * accuracy)
    full, _ = G2.std_polygon_masses(W)
    assert np.any(p != full)  # something was bounded


def test_threaded_polygon_masses_are_the_same(monkeypatch):
    # shared among threads from 2 x POLYGONS_PER_THREAD polygons on, with the
    # same values; per-polygon accuracies follow their rows; a failure in a
    # worker thread is raised in the caller; too few stay in the calling thread
    import threading

    from trajrisk import _ck as CK

    rng = np.random.default_rng(5)
    W = np.stack([rand_poly(rng, rng.normal(0, 3, 2), rng.uniform(0.1, 3)) for _ in range(3 * CK.POLYGONS_PER_THREAD)])
    acc = 10.0 ** rng.uniform(-14, -3, len(W))
    one = G2.std_polygon_masses(W, acc)
    calls = []
    inner = CK._polygon_masses

    def counted(w, a):
        calls.append(threading.current_thread())  # (idents are reused; thread objects are not)
        return inner(w, a)

    monkeypatch.setattr(CK, "_polygon_masses", counted)
    for n in (1, 2, 3):
        calls.clear()
        got = CK.std_polygon_masses(W, acc, threads=n)
        assert len(calls) == n and len(set(calls)) == n
        assert all(np.array_equal(a, b) for a, b in zip(one, got))
    calls.clear()
    CK.std_polygon_masses(W[: CK.POLYGONS_PER_THREAD], acc[: CK.POLYGONS_PER_THREAD], threads=4)
    assert calls == [threading.current_thread()]

    def failing(w, a):
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("worker failed")
        return inner(w, a)

    monkeypatch.setattr(CK, "_polygon_masses", failing)
    with pytest.raises(RuntimeError, match="worker failed"):
        CK.std_polygon_masses(W, acc, threads=2)
    with pytest.raises(ValueError, match="w: expected shape"):
        CK.std_polygon_masses(W[:, :, :1])
