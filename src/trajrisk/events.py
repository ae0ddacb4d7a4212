"""Event probabilities p_t and p_st of collision at each step and each pair of steps.

E_t = {position at step t lies in some obstacle}; p_t = P(E_t) and
p_st = P(E_s and E_t) (paper, Sec. III.C and Appendix). Obstacles are
disjoint, so both are sums over obstacles (pairs of obstacles) of exact
Gaussian masses from :mod:`trajrisk.gaussian`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np

from ._plackett import greedy_skip
from .gaussian import _polygon_mass, _polygon_pair_mass, polygon_mass_bound, polytope_mass, polytope_pair_mass

__all__ = ["EventProbabilities", "event_probabilities", "obstacle_masses", "Pairs"]

Pairs = Literal["none", "consecutive", "all"]


def _checked(x, name: str, ndim: int, shape: tuple | None = None, nonneg: bool = False) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != ndim or (shape is not None and arr.shape != shape):
        raise ValueError(f"{name}: expected shape {shape if shape is not None else f'{ndim}-d'}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"{name}: error bounds must be non-negative")
    return arr


@dataclass(frozen=True, eq=False)
class EventProbabilities:
    """Collision probabilities per step and per pair of steps, with error bounds.

    Every value comes with a bound on its absolute error: the true value lies
    in ``[value - err, value + err]`` (and in [0, 1]). For p_t and for screened
    pairs the bound is rigorous; for computed pairs its quadrature part is an
    a-posteriori (Gauss-Kronrod) estimate
    (see :func:`trajrisk.gaussian.polygon_pair_mass`). Pairs skipped by
    screening have value 0 and carry their screening upper bound as error.

    Attributes
    ----------
    p : ndarray, shape (T+1,)
        p_t = P(E_t).
    p_err : ndarray, shape (T+1,)
        Absolute error bound of each p_t.
    p_consecutive : ndarray, shape (T,)
        p_{t, t+1} = P(E_t and E_{t+1}); always computed unless ``pairs='none'``
        (then NaN).
    p_consecutive_err : ndarray, shape (T,)
    p_pair : ndarray, shape (T+1, T+1) or None
        All p_st, symmetric, with p on the diagonal; None unless ``pairs='all'``.
    p_pair_err : ndarray, shape (T+1, T+1) or None
        Error bounds of ``p_pair`` (p_err on the diagonal).
    seconds : float
        Wall time spent computing these values.
    """

    p: np.ndarray
    p_err: np.ndarray
    p_consecutive: np.ndarray
    p_consecutive_err: np.ndarray
    p_pair: np.ndarray | None = None
    p_pair_err: np.ndarray | None = None
    seconds: float = 0.0

    def __post_init__(self):
        # The bounds read both triangles of p_pair and trust the error bars:
        # inconsistent inputs would give bounds on the wrong side, silently.
        p = _checked(self.p, "p", 1)
        n = p.shape[0]
        _checked(self.p_err, "p_err", 1, (n,), nonneg=True)
        c = np.asarray(self.p_consecutive, dtype=float)
        ce = np.asarray(self.p_consecutive_err, dtype=float)
        for name, arr in (("p_consecutive", c), ("p_consecutive_err", ce)):
            if arr.shape != (max(n - 1, 0),):
                raise ValueError(f"{name}: expected shape ({n - 1},), got {arr.shape}")
        if not (np.all(np.isnan(c)) and np.all(np.isnan(ce))):  # all NaN: not computed
            _checked(c, "p_consecutive", 1)
            _checked(ce, "p_consecutive_err", 1, nonneg=True)
        if (self.p_pair is None) != (self.p_pair_err is None):
            raise ValueError("p_pair_err: give it exactly when p_pair is given")
        if self.p_pair is not None:
            P = _checked(self.p_pair, "p_pair", 2, (n, n))
            _checked(self.p_pair_err, "p_pair_err", 2, (n, n), nonneg=True)
            if not np.array_equal(P, P.T):
                raise ValueError("p_pair: not symmetric")
            if not np.array_equal(np.diag(P), p):
                raise ValueError("p_pair: its diagonal must equal p")

    @property
    def steps(self) -> int:
        """Number of events T + 1."""
        return self.p.shape[0]

    @property
    def pairs(self) -> Pairs:
        """Which pairs are available: 'all', 'consecutive' or 'none'."""
        if self.p_pair is not None:
            return "all"
        if self.p_consecutive.size and np.all(np.isfinite(self.p_consecutive)):
            return "consecutive"
        return "consecutive" if self.p.shape[0] == 1 else "none"

    @property
    def max_abs_error(self) -> float:
        """Largest error bound over all values held."""
        errs = [self.p_err.max(initial=0.0)]
        if self.p_consecutive_err.size and np.all(np.isfinite(self.p_consecutive_err)):
            errs.append(self.p_consecutive_err.max())
        if self.p_pair_err is not None:
            errs.append(self.p_pair_err.max(initial=0.0))
        return float(max(errs))


# ---------------------------------------------------------------- computation
def _padded_vertices(environment) -> np.ndarray:
    """Obstacle vertices (L, V, d), padded by repeating the last vertex (the
    kernels' convention: zero-length edges contribute nothing)."""
    obs = environment.obstacles
    V = max(len(o.vertices) for o in obs)
    out = np.empty((len(obs), V, environment.dim))
    for i, o in enumerate(obs):
        k = len(o.vertices)
        out[i, :k] = o.vertices
        out[i, k:] = o.vertices[-1]
    return out


def _step_arrays(distribution):
    mean = np.asarray(distribution.mean, dtype=float)
    cov = np.asarray(distribution.marginal_cov, dtype=float)
    if mean.ndim != 2:
        raise ValueError(f"distribution.mean: expected shape (T+1, d), got {mean.shape}")
    T1, d = mean.shape
    if cov.shape != (T1, d, d):
        raise ValueError(f"distribution.marginal_cov: expected shape ({T1}, {d}, {d}), got {cov.shape}")
    return mean, cov


def obstacle_masses(distribution, environment, floor: float = 0.0):
    """Per-step, per-obstacle collision probabilities p_{t,l} = P(x_t in obstacle l).

    The paper's p_{t,l} (Appendix, eq. P_tl with chi_obs), one kernel call
    for the whole (step, obstacle) batch (2D; in 3D one call per obstacle,
    vectorized over steps).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        ``mean`` (T+1, d), ``marginal_cov`` (T+1, d, d).
    environment : Environment
        Disjoint convex obstacles of dimension d.
    floor : float
        In 2D, masses whose rigorous upper bound (:func:`trajrisk.gaussian.
        polygon_mass_bound`: one edge line separates the polygon from the mean)
        is at most ``floor`` are not integrated: value half the bound, error
        half the bound. 0 (the default) integrates every mass exactly.

    Returns
    -------
    p : ndarray, shape (T+1, L)
    err : ndarray, shape (T+1, L)
        Absolute error bounds.
    """
    mean, cov = _step_arrays(distribution)
    T1, d = mean.shape
    if environment.dim != d:
        raise ValueError(f"environment: has dimension {environment.dim} but the distribution has {d}")
    L = len(environment.obstacles)
    if L == 0:
        return np.zeros((T1, 0)), np.zeros((T1, 0))
    verts = _padded_vertices(environment)
    if d == 2:
        m = np.repeat(mean, L, axis=0)
        S = np.repeat(cov, L, axis=0)
        V = np.tile(verts, (T1, 1, 1))
        # inputs checked once (_check_inputs, the environment): the kernel
        # behind polygon_mass without re-validation
        if floor > 0:
            ub = polygon_mass_bound(m, S, V)
            far = ub <= floor
            p = 0.5 * np.where(far, ub, 0.0)
            e = p.copy()
            if (~far).any():
                p[~far], e[~far] = _polygon_mass(m[~far], S[~far], V[~far])
        else:
            p, e = _polygon_mass(m, S, V)
        return p.reshape(T1, L), e.reshape(T1, L)
    p = np.empty((T1, L))
    e = np.empty((T1, L))
    for j, ob in enumerate(environment.obstacles):
        p[:, j], e[:, j] = polytope_mass(mean, cov, ob)
    return p, e


def _check_inputs(distribution, environment) -> None:
    """Type and dimension checks that name the argument (instead of an
    AttributeError or a broadcast error from deep inside numpy)."""
    for name, obj, attrs in (
        ("distribution", distribution, ("mean", "marginal_cov", "consecutive_cov")),
        ("environment", environment, ("obstacles", "workspace")),
    ):
        missing = [a for a in attrs if not hasattr(obj, a)]
        if missing:
            what = "a TrajectoryDistribution" if name == "distribution" else "an Environment"
            raise ValueError(f"{name}: expected {what}, got {type(obj).__name__}")
    d = np.shape(distribution.mean)[-1]
    if environment.workspace.dim != d:
        raise ValueError(f"environment: has dimension {environment.workspace.dim} but the distribution has {d}")


def event_probabilities(
    distribution, environment, pairs: Pairs = "all", tol: float = 1e-10, progress: Callable[[int, int], None] | None = None
) -> EventProbabilities:
    """p_t and p_st of the collision events E_t = {x_t in some obstacle}.

    Obstacles are disjoint, so p_t = sum_l p_{t,l} and
    p_st = sum_{l,m} p_{st,lm} (paper, Appendix). Every (step, obstacle) mass
    is computed in one batch; every (s, t, l, m) joint mass that survives
    screening in one more batch (no loop over pairs of steps).

    Screening (DESIGN.md sec. 3): p_{st,lm} <= min(p_{s,l}, p_{t,m}) and
    p_st <= min(p_s, p_t). A pair of steps whose upper bound is <= tol / 4
    is skipped whole; within a live step pair, the obstacle pairs with the
    smallest upper bounds are skipped while the sum of their bounds stays
    <= tol / 4 (greedy screening). A skipped value is 0 and its upper bound
    (computed from p + err, so it is an upper bound of the true mass) goes
    into the error (at most tol / 4 per step pair); the n live obstacle pairs
    of a step pair are each asked for an absolute error of tol / (2 n). So every p_st is within its err, and err <= tol unless
    a kernel could not meet its share. In 2D, an obstacle mass p_{t,l} whose
    rigorous upper bound (one edge line separating the polygon from the mean,
    :func:`trajrisk.gaussian.polygon_mass_bound`) is below 1e-20 tol is not
    integrated: value and error are half that bound.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        ``mean``, ``marginal_cov``; ``consecutive_cov`` for
        ``pairs='consecutive'`` (``pair_cov`` is not touched then);
        ``pair_cov`` for ``pairs='all'``.
    environment : Environment
    pairs : {'all', 'consecutive', 'none'}
    tol : float
        Target absolute error of each value.
    progress : callable(done, total), optional
        Called as the 3D pair probabilities go, after each chunk of 8 step
        pairs of one obstacle pair (0.1 to 10 s each at tol 1e-10, see
        benchmarks/bench_3d.py; 2D takes milliseconds and does not call it).

    Returns
    -------
    EventProbabilities
    """
    t0 = time.perf_counter()
    if pairs not in ("all", "consecutive", "none"):
        raise ValueError(f"pairs: expected 'all', 'consecutive' or 'none', got {pairs!r}")
    _check_inputs(distribution, environment)
    try:
        tol = float(tol)
    except (TypeError, ValueError):
        raise ValueError(f"tol: must be a positive number, got {tol!r}") from None
    if not (tol > 0 and np.isfinite(tol)):
        raise ValueError(f"tol: must be a positive number, got {tol}")
    mean, cov = _step_arrays(distribution)
    T1, d = mean.shape
    # masses provably below tol * 1e-20 are not integrated (their bound goes
    # into the error): nothing at the requested accuracy can depend on them
    pl, el = obstacle_masses(distribution, environment, floor=_FLOOR * tol)
    p = np.clip(pl.sum(axis=1), 0.0, 1.0)
    p_err = el.sum(axis=1)
    T = T1 - 1
    if pairs == "none":
        nan = np.full(T, np.nan)
        return EventProbabilities(p, p_err, nan, nan.copy(), seconds=time.perf_counter() - t0)

    if pairs == "consecutive":
        s_idx = np.arange(T)
        t_idx = s_idx + 1
    else:
        s_idx, t_idx = np.triu_indices(T1, k=1)
    val, err = _pair_values(distribution, environment, pl, el, p, p_err, s_idx, t_idx, pairs, tol, progress)
    if pairs == "consecutive":
        return EventProbabilities(p, p_err, val, err, seconds=time.perf_counter() - t0)
    P = np.zeros((T1, T1))
    E = np.zeros((T1, T1))
    P[s_idx, t_idx] = val
    E[s_idx, t_idx] = err
    P = P + P.T
    E = E + E.T
    i = np.arange(T1)
    P[i, i] = p
    E[i, i] = p_err
    k = np.arange(T)
    return EventProbabilities(p, p_err, P[k, k + 1].copy(), E[k, k + 1].copy(), P, E, seconds=time.perf_counter() - t0)


_FLOOR = 1e-20  # obstacle masses below _FLOOR * tol are bounded, not integrated
_PAIR_CHUNK = 2048  # obstacle pairs per kernel call
_STEP_CHUNK_3D = 8  # step pairs per 3D kernel call


def _pair_values(distribution, environment, pl, el, p, p_err, s_idx, t_idx, pairs, tol, progress=None):
    """Screened, batched p_st for the pairs (s_idx[k], t_idx[k]); (value, err)."""
    npairs = s_idx.size
    val = np.zeros(npairs)
    err = np.zeros(npairs)
    L = pl.shape[1]
    if npairs == 0 or L == 0:
        return val, err
    up_step = np.minimum(p + p_err, 1.0)  # upper bounds of the true p_t
    up_obs = np.minimum(pl + el, 1.0)
    u_pair = np.minimum(up_step[s_idx], up_step[t_idx])
    skip_pair = u_pair <= 0.25 * tol
    err[skip_pair] = u_pair[skip_pair]
    live = np.flatnonzero(~skip_pair)
    if live.size == 0:
        return val, err
    # obstacle pairs of the live step pairs: (k, l, m)
    u = np.minimum(up_obs[s_idx[live]][:, :, None], up_obs[t_idx[live]][:, None, :])  # (n, L, L)
    # greedy screening: skip the smallest upper bounds of each step pair
    # while their sum stays <= tol / 4
    skip = greedy_skip(u.reshape(live.size, L * L), np.full(live.size, 0.25 * tol)).reshape(u.shape)
    err[live] += np.sum(np.where(skip, u, 0.0), axis=(1, 2))
    kk, ll, mm = np.nonzero(~skip)
    if kk.size == 0:
        return val, err
    # share the remaining tolerance among the live obstacle pairs of each step pair
    nlive = np.sum(~skip, axis=(1, 2))
    ktol = 0.5 * tol / nlive[kk]
    pair = live[kk]
    s, t = s_idx[pair], t_idx[pair]
    mean, cov = _step_arrays(distribution)
    if pairs == "consecutive":
        cross = np.asarray(distribution.consecutive_cov, dtype=float)[s]
    else:
        cross = np.asarray(distribution.pair_cov, dtype=float)[s, t]
    d = mean.shape[1]
    if d == 2:
        verts = _padded_vertices(environment)
        v = np.empty(kk.size)
        e = np.empty(kk.size)
        # in chunks: the kernel's work arrays grow with batch x cells x nodes
        # (about 800 MB for one batch of the 206-step demo)
        for a in range(0, kk.size, _PAIR_CHUNK):
            c = slice(a, a + _PAIR_CHUNK)
            # the arrays were checked once (_check_inputs, the environment):
            # the kernel behind polygon_pair_mass, without re-validation
            v[c], e[c] = _polygon_pair_mass(
                mean[s[c]], cov[s[c]], verts[ll[c]], mean[t[c]], cov[t[c]], verts[mm[c]], cross[c], ktol[c],
                (pl[s[c], ll[c]], el[s[c], ll[c]], pl[t[c], mm[c]], el[t[c], mm[c]]),
            )
    else:
        obs = environment.obstacles
        v = np.empty(kk.size)
        e = np.empty(kk.size)
        # 3D: per obstacle pair (at most L^2), vectorized over steps in chunks
        # of _STEP_CHUNK_3D step pairs (the unit of progress)
        jobs = []
        for a in range(L):
            for b in range(L):
                sel = np.flatnonzero((ll == a) & (mm == b))
                jobs += [(a, b, sel[k : k + _STEP_CHUNK_3D]) for k in range(0, sel.size, _STEP_CHUNK_3D)]
        for done, (a, b, sel) in enumerate(jobs):
            v[sel], e[sel] = polytope_pair_mass(
                mean[s[sel]], cov[s[sel]], obs[a], mean[t[sel]], cov[t[sel]], obs[b], cross[sel], tol=ktol[sel]
            )
            if progress is not None:
                progress(done + 1, len(jobs))
    np.add.at(val, pair, v)
    np.add.at(err, pair, e)
    # the joint mass is at most min(p_s, p_t): clip without losing validity
    val = np.minimum(val, u_pair)
    return val, err
