"""Event probabilities p_t and p_st of collision at each step and each pair of steps.

E_t = {position at step t lies in some obstacle}; p_t = P(E_t) and
p_st = P(E_s and E_t) (paper, Sec. III.C and Appendix). Obstacles are
disjoint, so both are sums over obstacles (pairs of obstacles) of Gaussian
masses from :mod:`trajrisk.gaussian`; what is screened out and how the
tolerance is shared is :mod:`trajrisk.screening`'s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np

from ._ck import moment_tables, std_pair_mass
from ._ck._events2d import whiten_pairs
from ._linalg import RANK_TOL
from ._validate import as_array
from .gaussian._pair2d import _polygon_pair_mass
from .gaussian._pair3d import pair_masses_3d
from .gaussian._polygon import _polygon_mass, polygon_mass_bound
from .gaussian._polytope3d import _polytope_mass_3d
from .pair_summary import PairAccumulator, PairSummary
from .screening import FLOOR, SEP_SHARE, kernel_tolerances, pair_bounds, screen_pairs

__all__ = ["EventProbabilities", "event_probabilities", "obstacle_masses", "resolve_tol", "Pairs", "DEFAULT_TOL"]

Pairs = Literal["none", "consecutive", "all"]


@dataclass(frozen=True, eq=False)
class EventProbabilities:
    """Collision probabilities per step and per pair of steps, with error bounds.

    Every value comes with a bound on its absolute error: the true value lies
    in ``[value - err, value + err]`` (and in [0, 1]). Pairs skipped by
    screening have value 0 and carry their screening upper bound as error.
    Whether the error bounds are proven or contain an a-posteriori estimate
    is recorded in ``certified_p`` and ``certified_pairs``.

    Attributes
    ----------
    p : ndarray, shape (T+1,)
        p_t = P(E_t).
    p_err : ndarray, shape (T+1,)
        Absolute error bound of each p_t.
    p_consecutive : ndarray, shape (T,)
        p_{t, t+1} = P(E_t and E_{t+1}); NaN when not computed
        (``pairs='none'``).
    p_consecutive_err : ndarray, shape (T,)
    p_pair : ndarray, shape (T+1, T+1) or None
        All p_st, symmetric, with p on the diagonal; None unless ``pairs='all'``.
    p_pair_err : ndarray, shape (T+1, T+1) or None
        Error bounds of ``p_pair`` (p_err on the diagonal); given exactly
        when ``p_pair`` is.
    seconds : float
        Wall time spent computing these values.
    stage_seconds : tuple of float
        Wall times at which p (first) and then the consecutive pairs
        (second, when computed) were done, within ``seconds``: what a bound
        that needs only those cost (the report's per-bound times).
    p_obstacle : ndarray, shape (T+1, L) or None
        The per-obstacle masses p_{t,l} = P(x_t in obstacle l) that sum to
        p (kept for the estimators and reports that need them).
    p_obstacle_err : ndarray, shape (T+1, L) or None
    certified_p : bool
        Whether every error bound of ``p`` is proven (not estimated).
    certified_pairs : bool
        The same for the pair probabilities.
    certified_consecutive : bool or None
        The same for the consecutive pairs alone (None: as ``certified_pairs``).
    tol : float or None
        The absolute tolerance the values were computed to (None when not
        computed by :func:`event_probabilities`).
    pair_summary : PairSummary or None
        For long plans, what the all-pairs bounds read from every p_st
        (sums, per-step sums, a spanning tree's weight) in place of the
        (T+1, T+1) matrices, which are then None.
    triples : TripleProbabilities or None
        Triple probabilities p_rst of some step triples
        (:func:`trajrisk.triples.triple_probabilities`), for the third-order
        bounds; None when not computed.
    """

    p: np.ndarray
    p_err: np.ndarray
    p_consecutive: np.ndarray
    p_consecutive_err: np.ndarray
    p_pair: np.ndarray | None = None
    p_pair_err: np.ndarray | None = None
    seconds: float = 0.0
    stage_seconds: tuple = ()
    p_obstacle: np.ndarray | None = None
    p_obstacle_err: np.ndarray | None = None
    certified_p: bool = True
    certified_pairs: bool = True
    certified_consecutive: bool | None = None
    tol: float | None = None
    pair_summary: PairSummary | None = None
    triples: object | None = None

    def __post_init__(self):
        # The bounds read both triangles of p_pair and trust the error bars:
        # inconsistent inputs would give bounds on the wrong side, silently.
        p = as_array(self.p, "p", ndim=1)
        n = p.shape[0]
        as_array(self.p_err, "p_err", shape=(n,), nonneg=True)
        c = np.asarray(self.p_consecutive, dtype=float)
        ce = np.asarray(self.p_consecutive_err, dtype=float)
        for name, arr in (("p_consecutive", c), ("p_consecutive_err", ce)):
            if arr.shape != (max(n - 1, 0),):
                raise ValueError(f"{name}: expected shape ({n - 1},), got {arr.shape}")
        if not (np.all(np.isnan(c)) and np.all(np.isnan(ce))):  # all NaN: not computed
            as_array(c, "p_consecutive")
            as_array(ce, "p_consecutive_err", nonneg=True)
        if (self.p_pair is None) != (self.p_pair_err is None):
            raise ValueError("p_pair_err: give it exactly when p_pair is given")
        if self.p_pair is not None:
            P = as_array(self.p_pair, "p_pair", shape=(n, n))
            as_array(self.p_pair_err, "p_pair_err", shape=(n, n), nonneg=True)
            if not np.array_equal(P, P.T):
                raise ValueError("p_pair: not symmetric")
            if not np.array_equal(np.diag(P), p):
                raise ValueError("p_pair: its diagonal must equal p")
        if (self.p_obstacle is None) != (self.p_obstacle_err is None):
            raise ValueError("p_obstacle_err: give it exactly when p_obstacle is given")
        if self.p_obstacle is not None:
            po = as_array(self.p_obstacle, "p_obstacle", ndim=2, nonneg=True)
            if po.shape[0] != n:
                raise ValueError(f"p_obstacle: expected {n} rows (one per step), got shape {po.shape}")
            as_array(self.p_obstacle_err, "p_obstacle_err", shape=po.shape, nonneg=True)

    def seconds_for(self, pairs: Pairs) -> float:
        """Wall time until the values of level ``pairs`` ('none',
        'consecutive' or 'all') were available."""
        stage = {"none": 0, "consecutive": 1}.get(pairs, 2)
        return self.stage_seconds[stage] if stage < len(self.stage_seconds) else self.seconds

    @property
    def steps(self) -> int:
        """Number of events T + 1."""
        return self.p.shape[0]

    @property
    def pairs(self) -> Pairs:
        """Which pairs are available: 'all', 'consecutive' or 'none'."""
        if self.p_pair is not None or self.pair_summary is not None:
            return "all"
        if self.p.shape[0] == 1 or np.all(np.isfinite(self.p_consecutive)):
            return "consecutive"
        return "none"

    @property
    def certified(self) -> bool:
        """Whether every error bound held is proven (none estimated)."""
        return self.certified_p and (self.certified_pairs or self.pairs == "none")

    @property
    def max_abs_error(self) -> float:
        """Largest error bound over all values held."""
        errs = [self.p_err.max(initial=0.0)]
        if self.pairs != "none":
            errs.append(self.p_consecutive_err.max(initial=0.0))
        if self.p_pair_err is not None:
            errs.append(self.p_pair_err.max(initial=0.0))
        if self.pair_summary is not None:
            errs.append(self.pair_summary.max_error)
        return float(max(errs))


# ---------------------------------------------------------------- computation
def _check_inputs(distribution, environment):
    """Type and dimension checks that name the argument (instead of an
    AttributeError or a broadcast error from deep inside numpy). Returns the
    step means (T+1, d) and covariances (T+1, d, d)."""
    for name, obj, attrs in (
        ("distribution", distribution, ("mean", "marginal_cov", "consecutive_cov")),
        ("environment", environment, ("obstacles", "workspace")),
    ):
        missing = [a for a in attrs if not hasattr(obj, a)]
        if missing:
            what = "a TrajectoryDistribution" if name == "distribution" else "an Environment"
            raise ValueError(f"{name}: expected {what}, got {type(obj).__name__}")
    mean = as_array(distribution.mean, "distribution.mean", ndim=2)
    T1, d = mean.shape
    cov = as_array(distribution.marginal_cov, "distribution.marginal_cov", shape=(T1, d, d))
    if environment.dim != d:
        raise ValueError(f"environment: has dimension {environment.dim} but the distribution has {d}")
    return mean, cov


def obstacle_masses(distribution, environment, floor: float = 0.0):
    """Per-step, per-obstacle collision probabilities p_{t,l} = P(x_t in obstacle l).

    The paper's p_{t,l} (Appendix, eq. P_tl with chi_obs), one kernel call
    for the whole (step, obstacle) batch in 2D; in 3D one call per obstacle,
    vectorized over steps.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        ``mean`` (T+1, d), ``marginal_cov`` (T+1, d, d).
    environment : Environment
        Disjoint convex obstacles of dimension d.
    floor : float
        In 2D, masses whose rigorous upper bound
        (:func:`trajrisk.gaussian.polygon_mass_bound`) is at most ``floor``
        are not integrated: value half the bound, error half the bound.
        0 (the default) integrates every mass.

    Returns
    -------
    p : ndarray, shape (T+1, L)
    err : ndarray, shape (T+1, L)
        Absolute error bounds.
    """
    mean, cov = _check_inputs(distribution, environment)
    p, err, _ = _obstacle_masses(mean, cov, environment, floor)
    return p, err


def _obstacle_masses(mean, cov, environment, floor):
    """:func:`obstacle_masses` on checked arrays; also returns whether every
    error bound is proven (2D: yes; 3D: the slicing quadrature's error is an
    estimate)."""
    T1, d = mean.shape
    L = len(environment.obstacles)
    if L == 0:
        return np.zeros((T1, 0)), np.zeros((T1, 0)), True
    if d == 2:
        m = np.repeat(mean, L, axis=0)
        S = np.repeat(cov, L, axis=0)
        V = np.tile(environment.padded_vertices, (T1, 1, 1))
        if floor > 0:
            ub = polygon_mass_bound(m, S, V)
            far = ub <= floor
            p = 0.5 * np.where(far, ub, 0.0)
            e = p.copy()
            if (~far).any():
                p[~far], e[~far] = _polygon_mass(m[~far], S[~far], V[~far])
        else:
            p, e = _polygon_mass(m, S, V)
        return p.reshape(T1, L), e.reshape(T1, L), True
    p = np.empty((T1, L))
    e = np.empty((T1, L))
    for j, ob in enumerate(environment.obstacles):
        # pieces of the fan below floor / 64 (at most 48 of them count for a box) are bounded, not integrated
        p[:, j], e[:, j] = _polytope_mass_3d(mean, cov, ob, skip=floor / 64)
    return p, e, False


#: Default absolute tolerance of each event probability, and its share of the
#: risk for rare collisions: tol = min(DEFAULT_TOL, RELATIVE_TOL * S1).
DEFAULT_TOL = 1e-10
RELATIVE_TOL = 1e-3
#: No value can be computed to better than a few ulps of the largest p_t.
_TOL_FLOOR_ULPS = 8.0


def resolve_tol(tol: float | None, p_hi: np.ndarray) -> float:
    """The absolute tolerance used for the event probabilities.

    ``None`` means min(DEFAULT_TOL, RELATIVE_TOL * S1) with S1 Boole's sum
    (relative accuracy for rare collisions); any tolerance is raised to
    what double precision can deliver, 8 ulps of the largest p_t.

    Parameters
    ----------
    tol : float or None
    p_hi : ndarray, shape (T+1,)
        Upper ends of the p_t.
    """
    S1 = float(np.sum(p_hi))
    if tol is None:
        tol = min(DEFAULT_TOL, RELATIVE_TOL * S1) if S1 > 0 else DEFAULT_TOL
    floor = _TOL_FLOOR_ULPS * np.finfo(float).eps * float(np.max(p_hi, initial=0.0))
    return max(float(tol), floor, np.finfo(float).tiny)


def event_probabilities(
    distribution, environment, pairs: Pairs = "all", tol: float | None = None, progress: Callable[[int, int], None] | None = None
) -> EventProbabilities:
    """p_t and p_st of the collision events E_t = {x_t in some obstacle}.

    Obstacles are disjoint, so p_t = sum_l p_{t,l} and
    p_st = sum_{l,m} p_{st,lm} (paper, Appendix). Every (step, obstacle) mass
    is computed in one batch; every (s, t, l, m) joint mass that survives
    screening (:mod:`trajrisk.screening`) in a few more batches (no loop
    over pairs of steps). Every p_st is within its error, and its error is
    at most ``tol`` unless a kernel could not meet its share.

    Parameters
    ----------
    distribution : TrajectoryDistribution
        ``mean``, ``marginal_cov``; ``consecutive_cov`` for
        ``pairs='consecutive'`` (``pair_cov`` is not touched then);
        ``pair_cov`` for ``pairs='all'``.
    environment : Environment
    pairs : {'all', 'consecutive', 'none'}
    tol : float, optional
        Target absolute error of each value; by default min(1e-10, 1e-3 x
        Boole's bound), so that rare risks keep relative accuracy. A
        tolerance below what double precision can deliver (8 ulps of the
        largest p_t) is raised to it (:func:`resolve_tol`; the value used
        is ``EventProbabilities.tol``).
    progress : callable(done, total), optional
        Called as the pair probabilities go: in 2D after each batch of
        obstacle pairs when there is more than one (long plans), in 3D after
        each chunk of step pairs of one obstacle pair.

    Returns
    -------
    EventProbabilities
    """
    t0 = time.perf_counter()
    if pairs not in ("all", "consecutive", "none"):
        raise ValueError(f"pairs: expected 'all', 'consecutive' or 'none', got {pairs!r}")
    mean, cov = _check_inputs(distribution, environment)
    if tol is not None:
        try:
            tol = float(tol)
        except (TypeError, ValueError):
            raise ValueError(f"tol: must be a positive number, got {tol!r}") from None
        if not (tol > 0 and np.isfinite(tol)):
            raise ValueError(f"tol: must be a positive number, got {tol}")
    T1 = mean.shape[0]
    T = T1 - 1
    # masses provably below FLOOR x tol are bounded, not integrated; a
    # default tol follows the risk, so it is known only after p: again if
    # it came out below the one assumed for the floor (rare collisions)
    assumed = DEFAULT_TOL if tol is None else tol
    pl, el, cert_p = _obstacle_masses(mean, cov, environment, FLOOR * assumed)
    resolved = resolve_tol(tol, np.minimum(pl.sum(axis=1) + el.sum(axis=1), 1.0))
    if resolved < assumed:
        pl, el, cert_p = _obstacle_masses(mean, cov, environment, FLOOR * resolved)
    tol = resolved
    p = np.clip(pl.sum(axis=1), 0.0, 1.0)
    p_err = el.sum(axis=1)
    seconds = lambda: time.perf_counter() - t0  # noqa: E731
    stages = (seconds(),)
    common = dict(p_obstacle=pl, p_obstacle_err=el, certified_p=cert_p, tol=tol)
    if pairs == "none":
        nan = np.full(T, np.nan)
        return EventProbabilities(p, p_err, nan, nan.copy(), seconds=stages[0], stage_seconds=stages, **common)

    if pairs == "all" and T1 > DENSE_STEPS:
        val, err, cert_pairs, summary = _streamed_pairs(distribution, mean, cov, environment, pl, el, p, p_err, tol, progress)
        return EventProbabilities(p, p_err, val, err, seconds=seconds(), stage_seconds=stages, pair_summary=summary,
                                  certified_pairs=cert_pairs, **common)
    # the consecutive pairs first, then (for 'all') the others: screening and
    # tolerances are per pair, so the values are those of one batch, and a
    # report learns what the chain bound alone would have cost
    s_idx = np.arange(T)
    cons = lambda s, t: np.asarray(distribution.consecutive_cov, dtype=float)[s]  # noqa: E731
    cval, cerr, cert_pairs = _pair_values(mean, cov, cons, environment, pl, el, p, p_err, s_idx, s_idx + 1, tol, progress)
    stages += (seconds(),)
    if pairs == "consecutive":
        return EventProbabilities(p, p_err, cval, cerr, seconds=stages[1], stage_seconds=stages, certified_pairs=cert_pairs,
                                  **common)
    s_idx, t_idx = np.triu_indices(T1, k=2)
    cross = lambda s, t: np.asarray(distribution.pair_cov, dtype=float)[s, t]  # noqa: E731
    val, err, cert_rest = _pair_values(mean, cov, cross, environment, pl, el, p, p_err, s_idx, t_idx, tol, progress)
    P = np.zeros((T1, T1))
    E = np.zeros((T1, T1))
    k = np.arange(T)
    P[s_idx, t_idx], P[k, k + 1] = val, cval
    E[s_idx, t_idx], E[k, k + 1] = err, cerr
    P = P + P.T
    E = E + E.T
    i = np.arange(T1)
    P[i, i] = p
    E[i, i] = p_err
    return EventProbabilities(p, p_err, cval, cerr, P, E, seconds=seconds(), stage_seconds=stages,
                              certified_pairs=cert_pairs and cert_rest, certified_consecutive=cert_pairs, **common)


_PAIR_CHUNK = 4096  # obstacle pairs per 2D kernel call (the unit of progress)
#: Plans with more positions than this get their all-pairs bounds from a
#: PairSummary, the pairs visited in blocks of _ROW_BLOCK rows (memory like T)
#: instead of the dense (T+1, T+1) matrices.
DENSE_STEPS = 2000
_ROW_BLOCK = 128


def _streamed_pairs(distribution, mean, cov, environment, pl, el, p, p_err, tol, progress):
    """Every pair of steps in blocks of rows, kept as a PairSummary, and the
    consecutive pairs. Returns (p_consecutive, err, certified, summary)."""
    T1 = mean.shape[0]
    acc = PairAccumulator(np.minimum(p + p_err, 1.0))
    cons, cons_err = np.zeros(T1 - 1), np.zeros(T1 - 1)
    certified = True
    blocks = range(0, T1 - 1, _ROW_BLOCK)
    for i, s0 in enumerate(blocks):
        s1 = min(s0 + _ROW_BLOCK, T1 - 1)
        rows = distribution.cov_rows(s0, s1)
        r, t_idx = np.nonzero(np.arange(T1)[None, :] > np.arange(s0, s1)[:, None])
        s_idx = r + s0
        val, err, cert = _pair_values(mean, cov, lambda s, t: rows[s - s0, t], environment, pl, el, p, p_err, s_idx, t_idx, tol)
        acc.add(s_idx, t_idx, val, err, (s0, s1))
        chain = t_idx == s_idx + 1
        cons[s_idx[chain]], cons_err[s_idx[chain]] = val[chain], err[chain]
        certified &= cert
        if progress is not None:
            progress(i + 1, len(blocks))
    return cons, cons_err, certified, acc.summary()


def _bounded(zs, wt, K, generic, marg, s, t, ll, mm, pair, npairs, tol):
    """The live obstacle pairs (l != m) of consecutive steps whose
    :func:`~trajrisk.screening.pair_bounds` is within SEP_SHARE of tol,
    shared equally among the step pair's obstacle pairs with l != m: (their
    indices, their bounds), or None. (Beyond consecutive steps the kernel
    tries the same bounds within its own share of tol.)"""
    k = np.flatnonzero((ll != mm) & (t == s + 1) & generic)
    if k.size == 0:
        return None
    ps, pse, pt, pte = (x[k] for x in marg)
    share = SEP_SHARE * tol / np.bincount(pair[k], minlength=npairs)[pair[k]]
    b = pair_bounds(zs[k], wt[k], K[k], ps + pse, pt + pte, share)
    ok = b <= share
    return (k[ok], b[ok]) if ok.any() else None


def _pair_values(mean, cov, cross_of, environment, pl, el, p, p_err, s_idx, t_idx, tol, progress=None):
    """Screened, batched p_st for the pairs (s_idx[k], t_idx[k]).

    ``cross_of(s, t)`` gives the cross-covariances of the step pairs (s[i], t[i]).
    Returns (value, err, certified) with value and err of shape (npairs,).
    """
    npairs = s_idx.size
    val = np.zeros(npairs)
    work = screen_pairs(np.minimum(p + p_err, 1.0), np.minimum(pl + el, 1.0), s_idx, t_idx, tol)
    err = work.err.copy()
    if work.pair.size == 0:
        return val, err, True
    pair, ll, mm, ktol = work.pair, work.obstacle_s, work.obstacle_t, work.tol
    s, t = s_idx[pair], t_idx[pair]
    cross = cross_of(s, t)
    v = np.empty(pair.size)
    e = np.empty(pair.size)
    c = np.empty(pair.size, dtype=bool)
    if mean.shape[1] == 2:
        verts = environment.padded_vertices
        marg = (pl[s, ll], el[s, ll], pl[t, mm], el[t, mm])
        # the generic pairs (nonsingular marginal and conditional covariances)
        # whitened in one compiled pass (one factor per step, one whitened
        # polygon per step and obstacle), then the compiled kernel in chunks;
        # the others by the driver, which handles every degenerate case
        zs, wt, K, generic, C, polys = whiten_pairs(mean, cov, verts, s, t, ll, mm, cross, RANK_TOL)
        nobs = verts.shape[0]
        # obstacle pairs that a rigorous bound puts within their share of tol
        # (disjoint obstacles at consecutive steps): their bound, no kernel
        sep = _bounded(zs, wt, K, generic, marg, s, t, ll, mm, pair, npairs, tol)
        if sep is not None:
            err += np.bincount(pair[sep[0]], weights=sep[1], minlength=npairs)
            keep = np.ones(pair.size, dtype=bool)
            keep[sep[0]] = False
            pair, ll, mm, s, t, cross = pair[keep], ll[keep], mm[keep], s[keep], t[keep], cross[keep]
            zs, wt, K, generic, C = zs[keep], wt[keep], K[keep], generic[keep], C[keep]
            marg = tuple(x[keep] for x in marg)
            v, e, c = v[keep], e[keep], c[keep]
            # what is left of tol, over the obstacle pairs left to the kernels
            ktol = kernel_tolerances(tol, err, pair)
        g = np.flatnonzero(generic)
        # one table of Hermite moments per step and obstacle, shared by the
        # weakly correlated pairs of every chunk (std_pair_mass's frames)
        ia, ib = s * nobs + ll, t * nobs + mm
        tables = moment_tables(polys, K[g], ktol[g], tuple(x[g] for x in marg), ia[g], ib[g])
        # chunks only for the progress callback (one call shares its pairs among the threads best)
        step = _PAIR_CHUNK if progress is not None else max(g.size, 1)
        chunks = range(0, g.size, step)
        for i, a in enumerate(chunks):
            k = g[a : a + step]
            frames = (tables, ia[k], ib[k], C[k])
            v[k], e[k], c[k] = std_pair_mass(zs[k], wt[k], K[k], ktol[k], tuple(x[k] for x in marg), frames=frames)
            if progress is not None and len(chunks) > 1:
                progress(i + 1, len(chunks))
        k = np.flatnonzero(~generic)
        if k.size:
            v[k], e[k], c[k] = _polygon_pair_mass(mean[s[k]], cov[s[k]], verts[ll[k]], mean[t[k]], cov[t[k]], verts[mm[k]],
                                                  cross[k], ktol[k], tuple(x[k] for x in marg))
    else:
        v, e, c = pair_masses_3d(mean, cov, environment.obstacles, s, t, ll, mm, cross, ktol, pl, el, progress)
    val += np.bincount(pair, weights=v, minlength=npairs)  # (np.add.at is 10x slower)
    err += np.bincount(pair, weights=e, minlength=npairs)
    # the joint mass is at most min(p_s, p_t): clip without losing validity
    val = np.minimum(val, np.minimum(p[s_idx] + p_err[s_idx], p[t_idx] + p_err[t_idx]))
    return val, err, bool(c.all())
