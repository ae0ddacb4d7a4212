"""P(S_t) and P(S_{t-1} and S_t) of the step events, with error bounds.

S_t = {the path touches an obstacle during step t, [t, t+1]} (both ends
included). The union of the S_t is the continuous-time collision event, so
every bound of :mod:`trajrisk.bounds` evaluated on the
:class:`~trajrisk.events.EventProbabilities` built here bounds the
continuous-time risk. Given the instants the bridges of different steps are
independent, so P(S_t) = E[q_t] and P(S_{t-1} and S_t) = E[q_{t-1} q_t],
with q_t the probability that the bridge of step t touches the obstacles
given its ends. Everything below reduces them to half-planes, whose
expectations are 1D integrals of a closed form (:mod:`.halfplane`).

Upper values (:func:`.halfplane.line_crossing`): a bridge touching a
convex obstacle O touches every half-plane H that contains O, so
q_t <= c_H (the exact half-plane crossing) and P(S_t) <= min_H E[c_H],
the minimum over the facets' inner half-planes and, where the facets leave
more than 1e-6, the supporting half-planes at each vertex (inward normals
between the two facets' at 1/4, 1/2, 3/4); summed over the obstacles. Each
E[c_H] is a 1D integral of a closed form. P(S_{t-1} and S_t) from above:
the smaller of the two upper values.

Lower values, the larger of two kinds. From points of the path (the
bridge points are jointly Gaussian with the instants; :func:`.refine.refine`
at 4 points per step, :func:`.refine.subsample`), each computed by
:func:`~trajrisk.events.event_probabilities` with its error bounds:

* P(S_t) >= P(x(t + 1/4) in O or x(t + 3/4) in O) = p_a + p_b - p_ab, and
  >= P(x_t in O), P(x_{t+1} in O);
* P(S_{t-1} and S_t) >= P(x_t in O) (both steps contain t) and
  >= P(x(t - 1/4) in O and x(t + 1/4) in O).

From the facets, where the upper value exceeds 1e-5 (Bonferroni): the
bridge touches O if it touches H_j and never leaves another H_k, so
P(S_t) >= max_j (E[c_{H_j}] - sum_{k != j} E[c_{not H_k}]) (leaving H_k is
touching its closed complement); both bridges touch O if both touch H_j and
neither leaves another H_k, so P(S_{t-1} and S_t) >= E[c_{H_j} c'_{H_j}] -
the leaving terms of both steps, the first term bounded below by
:func:`.halfplane.line_pair_lower`. The facets win along walls; near a
vertex, where the path is outside two facets and the leaving terms are near
1, the points win.

Obstacles whose rigorous screening bound at a step is below ``tol`` (an
end within R of a facet's half-plane, or a bridge crossing a gap R at both
ends; R = 9 standard deviations) are not integrated; the bound is added to
the upper value.

What is proven and what is estimated: the reductions above, the closed
forms and the screening are proven. With ``error='proven'`` the 1D
integrals enter through their proven monotone brackets, and the values are
certified when the grid's event probabilities are; with
``error='estimated'`` (default: narrower) through the Gauss-Kronrod value
and its |Kronrod - Gauss| estimate, as for the discrete-time pairs
(``certified_p`` and ``certified_pairs`` False). The price of half-planes:
near a vertex the upper value exceeds P(S_t) (the bridge can cross a
supporting line beside the vertex without touching O), by up to 40% on
the demo's corner steps.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.special import ndtr

from ..events import EventProbabilities, event_probabilities
from .halfplane import line_crossing, line_pair_lower
from .lattice import LatticeRule, lattice_pair_lower, lattice_step_event_probabilities, lattice_upper
from .refine import refined_distribution, require_intra_step, subsample

__all__ = ["step_event_probabilities"]

_VERTEX_FRACTIONS = (0.25, 0.5, 0.75)
_VERTEX_FROM = 1e-6  # where the facets' bound is below, the vertices' half-planes are not tried
_FACET_FROM = 1e-5  # the facets' lower values are computed where the upper value exceeds this
_LATTICE_FROM = 1e-3  # method='hybrid': where the half-planes leave more, the lattice is tried


def _directions(ob):
    """Half-planes {n^T x >= h} containing the obstacle: (normals (D, 2), offsets (D,)),
    the facets' first (in facet order)."""
    A = np.asarray(ob.A, float)
    V = np.asarray(ob.vertices, float)
    prev = np.roll(A, 1, axis=0)  # vertex i joins facets i-1 and i
    ns = [A]
    for lam in _VERTEX_FRACTIONS:
        n = (1 - lam) * prev + lam * A
        ns.append(n / np.linalg.norm(n, axis=1)[:, None])
    N = np.concatenate(ns)
    h = (V @ N.T).min(axis=0)  # the supporting offsets: each half-plane contains every vertex
    h[: A.shape[0]] = np.minimum(h[: A.shape[0]], np.asarray(ob.b, float))
    return N, h


def _screen(m, X, W, ob, R):
    """Rigorous bound (T,) on P(the path touches ob in step t) (module notes)."""
    A = np.asarray(ob.A, float)
    b = np.asarray(ob.b, float)
    mu = b[None] - m @ A.T  # (T+1, M) distances of the means outside each facet
    sd = np.sqrt(np.maximum(np.einsum("mi,tij,mj->tm", A, X, A), 0.0))
    near = 0.0
    for mu_e, sd_e in ((mu[:-1], sd[:-1]), (mu[1:], sd[1:])):  # either end within R of step t
        with np.errstate(divide="ignore", invalid="ignore"):
            z = ndtr((R[:, None] - mu_e) / np.where(sd_e > 0, sd_e, 1.0))
        near = near + np.where(sd_e > 0, z, (mu_e <= R[:, None]).astype(float))
    s2 = np.einsum("mi,tij,mj->tm", A, W, A)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        tail = np.where(s2 > 0, np.exp(-2 * (R**2)[:, None] / np.where(s2 > 0, s2, 1.0)), 0.0)
    return np.minimum(near + tail, 1.0).min(axis=1)


def _moments(N, h, m, X, C):
    """Moments of the distances D = h - n^T x at the ends of steps.

    N (K, 2), h (K,), m (K, 2, 2) means of the two ends, X (K, 2, 2, 2) their
    covariances, C (K, 2, 2) their cross-covariance. Returns mean (K, 2), cov (K, 2, 2)."""
    mean = h[:, None] - np.einsum("ki,kei->ke", N, m)
    v0 = np.einsum("ki,kij,kj->k", N, X[:, 0], N)
    v1 = np.einsum("ki,kij,kj->k", N, X[:, 1], N)
    c = np.einsum("ki,kij,kj->k", N, C, N)
    cov = np.stack([np.stack([v0, c], -1), np.stack([c, v1], -1)], -2)
    return mean, cov


def _grid_lower(distribution, environment, tol, pairs=True):
    """Certified lower bounds from points of the path (module notes): for P(S_t),
    (T,), and for P(S_{t-1} and S_t), (T-1,); and whether they are certified."""
    T = distribution.mean.shape[0] - 1
    inst = event_probabilities(distribution, environment, pairs="none", tol=tol)
    q = subsample(refined_distribution(distribution, 4), np.stack([4 * np.arange(T) + 1, 4 * np.arange(T) + 3], 1).ravel())
    ev = event_probabilities(q, environment, pairs="consecutive" if pairs else "none", tol=tol)
    pl = np.maximum(inst.p - inst.p_err, 0.0)
    ql = np.maximum(ev.p - ev.p_err, 0.0).reshape(T, 2)
    cu = np.minimum(ev.p_consecutive + ev.p_consecutive_err, 1.0)
    cl = np.maximum(ev.p_consecutive - ev.p_consecutive_err, 0.0)
    # P(S_t) >= P(x(t + 1/4) or x(t + 3/4) in O) and >= P(x_t in O), P(x_{t+1} in O)
    union = ql[:, 0] + ql[:, 1] - cu[0::2] if pairs else np.maximum(ql[:, 0], ql[:, 1])
    single = np.maximum.reduce([union, pl[:-1], pl[1:]])
    if not pairs:
        return single, None, bool(inst.certified_p and ev.certified_p)
    # P(S_{t-1} and S_t) >= P(x_t in O) and >= P(x(t - 1/4) and x(t + 1/4) in O)
    pair = np.maximum(pl[1:-1], cl[1::2])
    return single, pair, bool(inst.certified_p and ev.certified_p and ev.certified_pairs)


def _upper(m, X, C, W, ob, ts, error):
    """Upper values (ts.size,) of P(the path touches ob during step t) for the steps ts,
    and the facets' upper values of E[c_H] (ts.size, facets).

    The smallest of E[c_H] over the half-planes H containing ob, and of
    E[c_H] E[c_H'] over the pairs whose products are bounds (module notes);
    the facets alone where they leave less than ``_VERTEX_FROM``."""
    if ts.size == 0:
        return np.zeros(0), np.zeros((0, np.asarray(ob.A).shape[0]))
    N, h = _directions(ob)
    nf = np.asarray(ob.A).shape[0]

    def values(rows, sel):
        D = N[sel].shape[0]
        tt = np.repeat(ts[rows], D)
        NN, hh = np.tile(N[sel], (rows.size, 1)), np.tile(h[sel], rows.size)
        ends = np.stack([tt, tt + 1], axis=1)
        mean, cov = _moments(NN, hh, m[ends], X[ends], C[tt])
        s2 = np.einsum("ki,kij,kj->k", NN, W[tt], NN)
        return _read(line_crossing(mean, cov, s2), error, "up").reshape(rows.size, D)

    u = values(np.arange(ts.size), slice(0, nf))
    facets = u
    out = u.min(axis=1)
    todo = np.flatnonzero(out > _VERTEX_FROM)
    if todo.size:
        u = np.concatenate([u[todo], values(todo, slice(nf, None))], axis=1)
        t_ = ts[todo]
        ok = _product_ok(N, W[t_], X[t_], X[t_ + 1], C[t_])
        prod = np.where(ok, u[:, :, None] * u[:, None, :], np.inf).reshape(todo.size, -1).min(axis=1)
        out[todo] = np.minimum(u.min(axis=1), prod)
    return out, facets


def _facet_lower(m, X, C, C2, W, ob, ts, error, want_pairs):
    """Facet (Bonferroni) lower values (module notes): of P(the path touches ob
    during step t) for the steps ts, (ts.size,), and of the pairs (t-1, t)
    with both steps in ts: (their t, values)."""
    A = np.asarray(ob.A, float)
    b = np.asarray(ob.b, float)
    nf = A.shape[0]
    tt = np.repeat(ts, 2 * nf)
    NN = np.tile(np.concatenate([A, A]), (ts.size, 1))
    hh = np.tile(np.concatenate([b, b]), ts.size)
    sign = np.tile(np.concatenate([np.ones(nf), -np.ones(nf)]), ts.size)
    ends = np.stack([tt, tt + 1], axis=1)
    mean, cov = _moments(NN, hh, m[ends], X[ends], C[tt])
    s2 = np.einsum("ki,kij,kj->k", NN, W[tt], NN)
    I = line_crossing(mean * sign[:, None], cov, s2)  # the complements: distances negated
    enter = _read(I, error, "lo").reshape(ts.size, 2 * nf)[:, :nf]
    leave = _read(I, error, "up").reshape(ts.size, 2 * nf)[:, nf:]
    single = (enter - (leave.sum(axis=1)[:, None] - leave)).max(axis=1)
    if not want_pairs:
        return single, np.zeros(0, int), np.zeros(0)
    k = np.flatnonzero(np.isin(ts - 1, ts))  # pairs (t-1, t), both in ts
    if k.size == 0:
        return single, np.zeros(0, int), np.zeros(0)
    tp = ts[k]
    prev = np.searchsorted(ts, tp - 1)
    t3 = np.repeat(tp, nf)
    NA, hb = np.tile(A, (tp.size, 1)), np.tile(b, tp.size)
    idx = np.stack([t3 - 1, t3, t3 + 1], axis=1)
    mean3 = hb[:, None] - np.einsum("ki,kei->ke", NA, m[idx])
    q = lambda M: np.einsum("ki,kij,kj->k", NA, M, NA)  # noqa: E731
    v = [q(X[idx[:, e]]) for e in range(3)]
    c01, c12, c02 = q(C[t3 - 1]), q(C[t3]), q(C2[t3 - 1])
    cov3 = np.stack([np.stack([v[0], c01, c02], -1), np.stack([c01, v[1], c12], -1),
                     np.stack([c02, c12, v[2]], -1)], -2)
    sa = np.einsum("ki,kij,kj->k", NA, W[t3 - 1], NA)
    sb = np.einsum("ki,kij,kj->k", NA, W[t3], NA)
    both = _read(line_pair_lower(mean3, cov3, sa, sb), error, "lo").reshape(tp.size, nf)
    lv = leave[prev] + leave[k]
    return single, tp, (both - (lv.sum(axis=1)[:, None] - lv)).max(axis=1)


def _union_lower(low1, low2, whole, fac, obstacles, W, X, C):
    """Lower values over all obstacles from the per-obstacle ones (Bonferroni):
    sum_i L_i - sum_{i<j} (bound on touching both i and j in the step), the
    bound the smallest product of two facets' upper values where the product
    is one (:func:`_product_ok`; opposite walls), else the smaller upper value;
    and never below the largest L_i. Returns (T,) and (T-1,)."""
    L, T = low1.shape
    if L == 0:
        return np.zeros(T), np.zeros(low2.shape[1])
    s1, s2 = low1.sum(axis=0), low2.sum(axis=0)
    for i in range(L):  # pairs of obstacles: few
        Ai = np.asarray(obstacles[i].A, float)
        for j in range(i + 1, L):
            Aj = np.asarray(obstacles[j].A, float)
            both = np.minimum(whole[i], whole[j])  # (T,)
            N = np.concatenate([Ai, Aj])
            ok = _product_ok(N, W, X[:-1], X[1:], C)[:, : Ai.shape[0], Ai.shape[0] :]
            prod = np.where(ok, fac[i][:, :, None] * fac[j][:, None, :], np.inf).reshape(T, -1).min(axis=1)
            both = np.minimum(both, prod)
            s1 = s1 - both
            s2 = s2 - np.minimum(both[:-1], both[1:])
    return np.maximum(s1, low1.max(axis=0)), np.maximum(s2, low2.max(axis=0))


def _product_ok(N, W, X0, X1, C):
    """(k, D, D): where P(touch H and touch H') <= E[c_H] E[c_H'] (module notes):
    n^T W n' <= 0 (the bridges' distance processes are negatively
    correlated), the end distances of H and of H' non-positively correlated
    with each other and non-negatively within each."""
    q = lambda M, a, b: np.einsum("di,kij,ej->kde", a, M, b)  # noqa: E731
    cross = (q(W, N, N) <= 0) & (q(X0, N, N) <= 0) & (q(X1, N, N) <= 0) & (q(C, N, N) <= 0)
    cross &= np.swapaxes(q(C, N, N) <= 0, 1, 2)
    within = np.einsum("di,kij,dj->kd", N, C, N) >= 0
    return cross & within[:, :, None] & within[:, None, :]


def _read(I, error, side):
    """The safe end of an Integral: 'up' or 'lo'."""
    if error == "proven":
        return I.up if side == "up" else I.lo
    return np.minimum(I.value + I.err, 1.0) if side == "up" else np.maximum(I.value - I.err, 0.0)


def step_event_probabilities(distribution, environment, pairs: str = "consecutive", tol: float = 1e-10,
                             error: str = "estimated", method: str = "halfplane", rule=None, rng=0) -> EventProbabilities:
    """The :class:`~trajrisk.events.EventProbabilities` of the step events S_0 .. S_{T-1} (module notes).

    Parameters
    ----------
    distribution : TrajectoryDistribution
        Of a model with a Brownian intra-step law (the ground robot).
    environment : Environment
        2D, disjoint convex obstacles.
    pairs : {'consecutive', 'none'}
        Whether to compute P(S_{t-1} and S_t).
    tol : float
        Obstacles whose rigorous bound at a step is below ``tol`` are not
        integrated (the bound is added to the upper value).
    error : {'estimated', 'proven'}
        Which error bound of the 1D integrals the values use (module notes).
    method : {'halfplane', 'hybrid', 'lattice'}
        'lattice': :func:`.lattice.lattice_step_event_probabilities` instead
        (tight at vertices, a statistical error estimate, about 100 times the
        cost); 'hybrid': half-planes, and where an obstacle's upper value at
        a step exceeds 1e-3 and its facets' lower value by more than 10%
        (near vertices) also the lattice's (:func:`.lattice.lattice_upper`,
        the smaller is kept), and for pairs of such steps the lattice's lower
        value of the pair (the larger kept): a statistical error there. ``rule`` (a
        :class:`.lattice.LatticeRule`) and ``rng`` are the lattice's.

    Returns
    -------
    EventProbabilities
        T events. ``p`` is the midpoint of [lower, upper] of P(S_t) and
        ``p_err`` half its width, so that the bounds read the safe ends;
        ``p_consecutive[t-1]`` likewise between the lower value of
        P(S_{t-1} and S_t) and the smaller of the two upper values.
    """
    if method == "lattice":
        return lattice_step_event_probabilities(distribution, environment, pairs=pairs, tol=tol,
                                                rule=LatticeRule() if rule is None else rule, rng=rng)
    if method not in ("halfplane", "hybrid"):
        raise ValueError(f"method: expected 'halfplane', 'hybrid' or 'lattice', got {method!r}")
    t0 = time.perf_counter()
    if pairs not in ("consecutive", "none"):
        raise ValueError(f"pairs: expected 'consecutive' or 'none' for the step events, got {pairs!r}")
    if error not in ("estimated", "proven"):
        raise ValueError(f"error: expected 'estimated' or 'proven', got {error!r}")
    loop = require_intra_step(distribution, "brownian")
    if environment.dim != 2:
        raise ValueError(f"environment: continuous-time step events are implemented in 2D, got dimension {environment.dim}")
    W = np.asarray(loop.law.bridge_cov, float)
    m = np.asarray(distribution.mean, float)
    X = np.asarray(distribution.marginal_cov, float)
    C = np.asarray(distribution.consecutive_cov, float)  # cov(t, t+1)
    T = m.shape[0] - 1
    lam = np.linalg.eigvalsh(X)[:, -1]
    R = 9.0 * (np.sqrt(np.maximum(np.maximum(lam[:-1], lam[1:]), 0.0))
               + np.sqrt(np.maximum(np.linalg.eigvalsh(W)[:, -1], 0.0)))
    up = np.zeros(T)
    rule = LatticeRule() if rule is None else rule
    hybrid_pairs = np.zeros(max(T - 1, 0))
    L = len(environment.obstacles)
    low1 = np.zeros((L, T))  # per obstacle: facets' lower value of P(touch it in step t)
    low2 = np.zeros((L, max(T - 1, 0)))  # ... in steps t-1 and t
    fac = []  # per obstacle: (T, facets) facet upper values (1 where not computed)
    whole = np.zeros((L, T))  # per obstacle: upper value of P(touch it in step t)
    want_pairs = pairs != "none" and T >= 2
    if want_pairs:
        P, S, Ab = distribution.position_map, distribution.state_cov, distribution.transition
        C2 = P @ S[:-2] @ np.swapaxes(Ab[:-1], 1, 2) @ np.swapaxes(Ab[1:], 1, 2) @ P.T  # cov(t-1, t+1)
    else:
        C2 = None
    for i, ob in enumerate(environment.obstacles):
        bound = _screen(m, X, W, ob, R)
        active = bound > tol
        up[~active] += bound[~active]
        ts = np.flatnonzero(active)
        u, uf = _upper(m, X, C, W, ob, ts, error)
        fu = np.ones((T, np.asarray(ob.A).shape[0]))
        fu[ts] = uf
        fac.append(fu)
        fl = np.zeros(ts.size)
        f = np.flatnonzero(u > _FACET_FROM)
        if f.size:
            fl[f], tp, fp = _facet_lower(m, X, C, C2, W, ob, ts[f], error, want_pairs)
            low1[i, ts] = np.maximum(fl, 0.0)
            low2[i, tp - 1] = np.maximum(fp, 0.0)
        if method == "hybrid":  # the lattice where the half-planes leave a gap: near vertices
            big = np.flatnonzero((u > _LATTICE_FROM) & (u - fl > 0.1 * u))
            if big.size:
                u[big] = np.minimum(u[big], lattice_upper(m, X, C, W, ob, ts[big], rule, rng))
                both = np.intersect1d(ts[big], ts[big] + 1)
                both = both[(both >= 1) & (both < T)]
                if both.size and want_pairs:
                    lp = lattice_pair_lower(distribution, W, ob, both, rule, rng)
                    hybrid_pairs[both - 1] = np.maximum(hybrid_pairs[both - 1], lp)
        up[ts] += u
        whole[i] = np.where(active, 0.0, bound)
        whole[i, ts] = u
    facet_single, facet_pairs = _union_lower(low1, low2, whole, fac, environment.obstacles, W, X, C)
    hybrid_pairs = np.maximum(hybrid_pairs, facet_pairs)
    up = np.minimum(up, 1.0)
    single, pair, g_cert = _grid_lower(distribution, environment, tol, want_pairs)
    lo = np.clip(np.maximum(single, facet_single), 0.0, up)
    p, p_err = 0.5 * (lo + up), 0.5 * (up - lo)
    certified = error == "proven" and g_cert
    if pairs == "none" or T < 2:
        nan = np.full(max(T - 1, 0), np.nan)
        return EventProbabilities(p, p_err, nan, nan.copy(), seconds=time.perf_counter() - t0, certified_p=certified,
                                  certified_pairs=certified)
    phi = np.minimum(up[:-1], up[1:])
    plo = np.clip(np.maximum(pair, hybrid_pairs), 0.0, phi)
    return EventProbabilities(p, p_err, 0.5 * (plo + phi), 0.5 * (phi - plo), seconds=time.perf_counter() - t0,
                              certified_p=certified, certified_pairs=certified)
