"""Joint Gaussian mass of two polygons as a 1D integral over the correlation.

The numpy kernel that the compiled one (trajrisk._ck) replaced, kept as a
reference for the tests (same algorithm: they agree to 1e-14). With x_s, x_t jointly Gaussian, scale
their cross-covariance C by lam in [0, 1]: at lam = 0 the two points are
independent and P(0) = p_s p_t; Plackett's identity (Plackett 1954,
"A reduction formula for normal multivariate integrals", Biometrika 41;
the route Genz 2004 takes for trivariate probabilities) gives

    dP/dlam = int_{A x B} grad_s^T C grad_t phi_lam(x_s, x_t) dx
            = sum_{i, j} (a_i^T C b_j) D_ij(lam),

the second line by the divergence theorem in each factor: a_i, b_j are the
outward unit normals of the edges e_i of A and f_j of B, and
D_ij = int_{e_i} int_{f_j} phi_lam is the density restricted to the product
of two edges. In the coordinates y = (a_i.x_s, b_j.x_t) (normal) and
w = (tau_i.x_s, sigma_j.x_t) (tangential), a rotation of each factor,

    D_ij = f_y(alpha_i, beta_j) P(w in [l_i, u_i] x [l_j, u_j] | y = (alpha_i, beta_j)),

a bivariate normal density times a bivariate normal rectangle probability,
both closed form (the rectangle by Owen's bivariate formula through Owen's
T at its corners). So P = p_s p_t + int_0^1 g(lam) dlam with g analytic on
[0, 1]: no 2D quadrature, and only the few edge pairs near the mass matter.

Quadrature, per edge pair, in the angle theta = asin(rho), rho = lam c_ij /
sqrt(var(b_j.x_t)) the correlation of the two normal coordinates (the
substitution of Drezner and Wesolowsky 1990 for the bivariate normal): there
f_y d lam = exp(-Q / 2) d theta / (2 pi |c_ij|), without the density's
1 / sqrt(1 - rho^2), which peaks as rho nears 1. Gauss-Kronrod on a mesh
graded towards theta_max = asin(rho(1)) (breaks lam = 1 - 2^-4k, mapped to
theta, down to about 1 - max(rho(1), the pair's canonical correlation)). Each interval first gets the (3, 7) rule
(weak correlation) or the (7, 15) rule; where |K - G| exceeds the
interval's share of the tolerance (and the estimates of the polygon pair
do not fit its budget together), the (3, 7) interval gets the (7, 15) rule,
a (7, 15) interval Patterson's (15, 31) extension of it (Patterson 1968: 16
nodes more, the 15 values reused), and a (15, 31) interval is halved, its
halves getting the (7, 15) rule and halved again where that fails. The
reported error is that a-posteriori estimate |value of the interval's rule
- value of the rule embedded in it| (the error of the embedded rule, far
larger than that of the value returned for an analytic g; on the demo with
its noise tripled, the (7, 15) value's true error was below the target on
all but 1 of 570 intervals where |K - G| was above it on 123), plus the
rigorous parts: edge
pairs skipped by the a-priori bound, nodes whose contribution is provably
negligible (bounded by the Frechet bounds of the rectangle probability
from its two 1D marginals), and the rounding of the closed forms.

Timings and accuracy: ``python benchmarks/bench_events.py`` and
``tests/test_plackett.py``.
"""

from __future__ import annotations


import numpy as np

from scipy.special import ndtr, owens_t

from trajrisk.gaussian._frames import EPS, TWO_PI, edge_frames
from trajrisk.screening import greedy_skip


# Gauss-Kronrod 7/15 on [-1, 1] (QUADPACK qk15; exactness checked in the tests)
_XGK = np.array([0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
                 0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
                 0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
                 0.207784955007898467600689403773245, 0.0])
_WGK = np.array([0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
                 0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
                 0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
                 0.204432940075298892414161999234649, 0.209482141084727828012999174891714])
_WG7 = np.array([0.0, 0.129484966168869693270611432679082, 0.0, 0.279705391489276667901467771423780,
                 0.0, 0.381830050505118944950369775488975, 0.0, 0.417959183673469387755102040816327])
X15 = np.concatenate([-_XGK[:-1], _XGK[::-1]])
W15 = np.concatenate([_WGK[:-1], _WGK[::-1]])
W7 = np.concatenate([_WG7[:-1], _WG7[::-1]])
# Gauss-Kronrod 3/7 (Kronrod 1965; exact to degree 11 and 5)
_XK7 = np.array([0.9604912687080202, 0.7745966692414834, 0.4342437493468026, 0.0])
_WK7 = np.array([0.1046562260264673, 0.2684880898683334, 0.4013974147759622, 0.4509165386584741])
X7 = np.concatenate([-_XK7[:-1], _XK7[::-1]])
W7K = np.concatenate([_WK7[:-1], _WK7[::-1]])
W3 = np.array([0.0, 5.0 / 9.0, 0.0, 8.0 / 9.0, 0.0, 5.0 / 9.0, 0.0])
# (nodes, Kronrod weights, embedded Gauss weights): the first rule of an
# interval is 0 (weak correlation) or 1; a failed rule-0 interval gets rule 1,
# a failed rule-1 interval Patterson's extension (below), a failed one of
# those is halved
RULES = ((X7, W7K, W3), (X15, W15, W7))
# Patterson's extension of the (7, 15) rule (Patterson 1968, "The optimum
# addition of points to quadrature formulae", Math. Comp. 22): the 16 nodes it
# adds (the roots of the degree-16 polynomial orthogonal to x^k, k < 16, under
# the weight prod_q (x - x_q) of the 15 nodes), their weights, and the weights
# of the 15 nodes (in X15's order) in the 31-point rule, exact to degree 47
# (mpmath at 60 digits; tests/test_plackett.py checks them)
_XP = np.array([0.998687109678466729790660660569463, 0.975383588208893369675287074951628,
                0.912204882783262878350584611171538, 0.807688939172437509088075575912030,
                0.667348098104300175431382116612425, 0.498636786552832004293429260084633,
                0.308579247910587778899587521987072, 0.104528273810780713400625068279575])
_WP = np.array([0.00363493119504988385607392732347918, 0.0210394462587267956070926169341904,
                0.0421935005845465944848499184710972, 0.0618219856454498564314590199459854,
                0.0778753471152459964211795041250391, 0.0902618021465586023101213541560353,
                0.0991968576674329124898489783893104, 0.104099955472697355014704207842270])
_WP15 = np.array([0.0113194684446834351074843376775744, 0.0315777062170458572737697651657310,
                  0.0523843708209826924724680377615850, 0.0703320464104006509350004236311265,
                  0.0844987653012430211951219873545639, 0.0951780299318306801211150008666745,
                  0.102214180005702743915914938969645, 0.104743213564805844727591962771386])
PX = np.concatenate([-_XP, _XP[::-1]])
PW = np.concatenate([_WP, _WP[::-1]])
PW15 = np.concatenate([_WP15[:-1], _WP15[::-1]])
# per stage (0: (3, 7), 1: (7, 15), 2: the 16 nodes Patterson's rule adds,
# 3: (7, 15) on a half) nodes, weights, embedded weights and the weights of
# the higher rule these nodes are part of, padded to 16 nodes by zero weights
# (padded nodes are never evaluated: a zero weight makes them negligible), so
# that intervals of every stage share one vectorized evaluation
_STAGES = ((X7, W7K, W3, 0.0 * W7K), (X15, W15, W7, PW15), (PX, PW, 0.0 * PW, 0.0 * PW), (X15, W15, W7, 0.0 * W15))
_RX, _RWK, _RWG, _RWP = (np.stack([np.pad(r[i], (0, 16 - r[0].size)) for r in _STAGES]) for i in range(4))
_RN = np.array([r[0].size for r in _STAGES])
_PAD_MAX = 400  # intervals up to which mixed rules share one padded evaluation

_LEVELS = 12  # bisections of an interval at most
_GRADE = 4.0  # initial breaks at lam = 1 - 2^(-GRADE k), mapped to theta (2D)
_K15_FROM = 1.5  # |K| above which the (7, 15) rule, not (3, 7), is tried first
_SCREEN_FRAC = 0.25  # share of tol for edge pairs skipped by the a-priori bound
_TARGET_FRAC = 0.4  # share of tol for the quadrature (error estimates and skipped nodes)
_SKIP_FRAC = 0.25  # share of an interval's target that negligible nodes may take
_TRUNC_FRAC = 0.05  # share of it for the truncation of the compiled kernel's tetrachoric series
_TET_TO, _TET_TAIL = 0.6, 1e-17  # the series' range of |rho| and least truncation bound (trajrisk._ck._bvn2d)


def _graded_mesh(one_minus_r, owner, grade):
    """Initial intervals of [0, 1] per edge (or facet) pair: breaks 0,
    1 - 2^-g, 1 - 2^-2g, ..., 1 with the last break about 1 - r_max
    (g = grade), where the integrand peaks as the correlation nears r_max.

    one_minus_r : ndarray, shape (N,), 1 - r_max per group (pair of
    polytopes, or edge pair); owner : ndarray, shape (E,), the group of each
    edge pair.
    Returns rows (M,) (edge pair of each interval), lo, hi (M,), and the
    number of intervals of each edge pair (E,).
    """
    D = np.clip(np.ceil(np.log2(1.0 / one_minus_r) / grade), 1, 40).astype(int)
    DE = D[owner]
    rows = np.repeat(np.arange(owner.size), DE)
    k = np.arange(rows.size) - np.repeat(np.cumsum(DE) - DE, DE)  # interval index within its edge pair
    lo = np.where(k == 0, 0.0, 1.0 - np.exp2(-grade * k.astype(float)))
    hi = np.where(k == DE[rows] - 1, 1.0, 1.0 - np.exp2(-grade * (k + 1.0)))
    return rows, lo, hi, DE


def _phi2(h, k, nh, nk, rho, s):
    """Bivariate normal CDF P(X <= h, Y <= k), correlation rho, s = sqrt(1 - rho^2) > 0,
    given nh = Phi(h), nk = Phi(k).

    Owen (1956), eq. 3.1: Phi2 = Phi(h)/2 + Phi(k)/2 - T(h, a_h) - T(k, a_k)
    - beta, a_h = (k - rho h) / (h s), a_k = (h - rho k) / (k s), beta = 1/2
    when h k < 0 and 0 otherwise (h = 0 is moved to 1e-300, the formula is
    continuous there). Where |h| or |k| > 9 the CDF is Phi of the other
    argument or 0 within Phi(-9) = 1e-19, and no Owen's T is evaluated.
    """
    out = np.where((h < -9.0) | (k < -9.0), 0.0, np.where(h > 9.0, nk, nh))
    mid = np.flatnonzero((np.abs(h) <= 9.0) & (np.abs(k) <= 9.0))
    if mid.size:
        hm, km, rm, sm = h[mid], k[mid], rho[mid], s[mid]
        hm = np.where(hm == 0.0, 1e-300, hm)  # Phi(1e-300) = Phi(0): nh, nk still apply
        km = np.where(km == 0.0, 1e-300, km)
        n = mid.size
        # one owens_t call for both terms
        T = owens_t(np.concatenate([hm, km]), np.concatenate([(km - rm * hm) / (hm * sm), (hm - rm * km) / (km * sm)]))
        out[mid] = 0.5 * (nh[mid] + nk[mid]) - (T[:n] + T[n:]) - np.where(hm * km < 0, 0.5, 0.0)
    return out


def _rect_mass(A1, B1, A2, B2, nA1, nB1, nA2, nB2, rho, s):
    """P(W1 in [A1, B1], W2 in [A2, B2]) for a standard bivariate normal of
    correlation rho (s = sqrt(1 - rho^2)), given the marginal CDFs nA1 =
    Phi(A1), ...: the four corner CDFs (absolute accuracy; the error, 1e-15
    per value, bounds their rounding and scipy's Owen's T)."""
    n = A1.size
    F = _phi2(np.concatenate([B1, A1, B1, A1]), np.concatenate([B2, B2, A2, A2]),
              np.concatenate([nB1, nA1, nB1, nA1]), np.concatenate([nB2, nB2, nA2, nA2]),
              np.tile(rho, 4), np.tile(s, 4))
    R = F[:n] - F[n : 2 * n] - F[2 * n : 3 * n] + F[3 * n :]
    return np.clip(R, 0.0, 1.0), 1e-15


def _min_quadratic(al, be, r):
    """min over rho in [0, |r|] of the bivariate normal quadratic form
    (al^2 - 2 rho s al be + be^2) / (1 - rho^2), s = sign(r): its value at
    rho = min(|r|, min(|al|, |be|) / max(|al|, |be|)) when s al be > 0
    (where it decreases, then increases), else at rho = 0."""
    b = np.sign(r) * be
    pos = al * b > 0
    big = np.maximum(np.abs(al), np.abs(b))
    rho = np.where(pos, np.minimum(np.abs(r), np.minimum(np.abs(al), np.abs(b)) / np.where(big > 0, big, 1.0)), 0.0)
    return (al * al - 2.0 * rho * np.abs(al * b) * pos + b * b) / (1.0 - rho * rho)


def std_pair_mass_plackett(zs, wt, K, tol, marginals):
    """P(z in zs, K z + u in wt) for z, u ~ N(0, I_2) independent.

    Parameters
    ----------
    zs : ndarray, shape (N, VA, 2)
        Whitened ccw polygon of x_s (z = L_s^-1 (x_s - m_s)).
    wt : ndarray, shape (N, VB, 2)
        Whitened ccw polygon of x_t in the conditional frame (y = K z + u).
    K : ndarray, shape (N, 2, 2)
    tol : ndarray, shape (N,)
        Absolute tolerance per value.
    marginals : tuple of 4 ndarray, shape (N,)
        (p_s, err_s, p_t, err_t): the two marginal masses and their error
        bounds (P(0) = p_s p_t).

    Returns
    -------
    p : ndarray, shape (N,)
    err : ndarray, shape (N,)
        Bound on the absolute error (see the module docstring).
    certified : ndarray of bool, shape (N,)
        True where no quadrature estimate is part of ``err`` (every edge
        pair screened by its rigorous a-priori bound).
    """
    N = zs.shape[0]
    a, tau, al, l1, u1, oka = edge_frames(zs)
    b, sig, be, l2, u2, okb = edge_frames(wt)
    # In this frame Cov(z) = I, Cov(y) = I + K K^T, Cov(z, y) = K^T.
    Ka = np.einsum("nij,naj->nai", K, a)
    Kt = np.einsum("nij,naj->nai", K, tau)
    KTb = np.einsum("nji,nbj->nbi", K, b)
    KTs = np.einsum("nji,nbj->nbi", K, sig)
    c = np.einsum("nak,nbk->nab", Ka, b)  # a^T C b
    v2 = np.broadcast_to((1.0 + np.sum(KTb * KTb, -1))[:, None, :], c.shape)  # var(b.y); var(a.z) = 1
    val = np.zeros(N)
    err = np.zeros(N)
    # A-priori bound per edge pair: in the angle theta = asin(rho), rho =
    # lam c / sqrt(v2) the correlation of (a.z, b.y), the integrand is
    # sign(c) exp(-Q / 2) R / (2 pi) (the density's 1 / sqrt(1 - rho^2)
    # cancels against d lam / d theta), so with R <= 1 the integral is at
    # most Theta exp(-Qmin / 2) / (2 pi), Theta = asin(|c| / sqrt(v2)).
    live = oka[:, :, None] & okb[:, None, :] & (c != 0)
    ln, la, lb = np.nonzero(live)
    cl_, v2l = c[ln, la, lb], v2[ln, la, lb]
    sv2 = np.sqrt(v2l)
    Qmin = _min_quadratic(al[ln, la], be[ln, lb] / sv2, cl_ / sv2)
    bound = np.zeros(c.shape)
    bound[ln, la, lb] = np.arcsin(np.minimum(np.abs(cl_) / sv2, 1.0)) * np.exp(-0.5 * Qmin) / TWO_PI
    skip = greedy_skip(bound.reshape(N, -1), _SCREEN_FRAC * tol).reshape(bound.shape)
    screened = np.sum(np.where(skip, bound, 0.0), axis=(1, 2))
    err += screened
    pi, ii, jj = np.nonzero(live & ~skip)
    # P(0) = p_s p_t
    ps, pse, pt, pte = marginals
    val += ps * pt
    err += pse * pt + pte * ps + pse * pte + 4 * EPS
    # a value is certified when no quadrature estimate enters its error
    certified = np.bincount(pi, minlength=N) == 0
    if pi.size == 0:
        return val, err, certified
    # edge-pair constants, one row per live edge pair (columns as unpacked in _interval_rule)
    E = np.stack([
        c[pi, ii, jj], v2[pi, ii, jj], al[pi, ii], be[pi, jj],
        np.einsum("ek,ek->e", Kt[pi, ii], sig[pi, jj]),  # cww = tau^T C sigma
        np.einsum("ek,ek->e", Kt[pi, ii], b[pi, jj]),  # cw1y2 = tau^T C b
        np.einsum("ek,ek->e", Ka[pi, ii], sig[pi, jj]),  # cw2y1 = a^T C sigma
        np.einsum("ek,ek->e", KTb[pi, jj], KTs[pi, jj]),  # cw2y2 = b^T Cov(y) sigma
        1.0 + np.einsum("ek,ek->e", KTs[pi, jj], KTs[pi, jj]),  # vw2 = var(sigma.y)
        l1[pi, ii], u1[pi, ii], l2[pi, jj], u2[pi, jj],
    ], axis=1)
    # per edge pair, the correlation of (a.z, b.y) at lam = 1 and the mesh
    # in theta = asin(lam r1), graded towards Theta = asin(r1)
    r1 = np.minimum(np.abs(E[:, 0]) / np.sqrt(E[:, 1]), 1.0)
    # graded by the larger of r1 and the pair's largest canonical correlation
    # |K| / sqrt(1 + |K|^2): near lam = 1 the rectangle probability of an edge
    # pair of moderate r1 changes at the pair's rate
    fro = np.sum(K * K, axis=(1, 2))
    detK = K[:, 0, 0] * K[:, 1, 1] - K[:, 0, 1] * K[:, 1, 0]
    kn = np.sqrt(0.5 * (fro + np.sqrt(np.maximum(fro * fro - 4.0 * detK * detK, 0.0))))  # spectral norm
    rp = kn / np.sqrt(1.0 + kn * kn)
    rows, lo, hi, DE = _graded_mesh(1.0 - np.maximum(r1, rp[pi]), np.arange(r1.size), _GRADE)
    lo, hi = np.arcsin(lo * r1[rows]), np.arcsin(hi * r1[rows])
    nE = np.bincount(pi, minlength=N)
    # quadrature error allowed per polygon pair: its share, with what the screening left of its own
    budget = _TARGET_FRAC * tol + (_SCREEN_FRAC * tol - screened)
    target = budget[pi[rows]] / (nE[pi[rows]] * DE[rows])
    spent = np.zeros(N)  # error estimates of the intervals accepted so far
    # the (7, 15) rule first where the polygon pair is strongly correlated
    stage = np.where(kn[pi[rows]] > _K15_FROM, 1, 0)
    part = np.zeros((rows.size, 4))  # stage 2's inputs: (7, 15) value, and the 15 nodes' part
    for level in range(_LEVELS + 3):  # stages 0 -> 1 -> 2, then at most _LEVELS bisections
        vK, est, nxt_part = _rules(E, rows, lo, hi, target, stage, part)
        # accept an interval whose estimate meets its share of the budget, and
        # every interval of a polygon pair whose estimates all together fit
        # in what is left of its budget (global acceptance, as in QUADPACK's qag)
        owner = pi[rows]
        fits = spent + np.bincount(owner, weights=est, minlength=N) <= budget
        acc = (est <= target) | fits[owner] | (level == _LEVELS + 2)
        if acc.any():
            val += np.bincount(owner[acc], weights=vK[acc], minlength=N)
            spent += np.bincount(owner[acc], weights=est[acc], minlength=N)
        if acc.all():
            break
        # failed intervals: the next rule on the same interval first, then halves
        up = ~acc & (stage <= 1)
        sp = ~acc & (stage >= 2)
        mid = 0.5 * (lo[sp] + hi[sp])
        lo = np.concatenate([lo[up], lo[sp], mid])
        hi = np.concatenate([hi[up], mid, hi[sp]])
        rows = np.concatenate([rows[up], np.tile(rows[sp], 2)])
        target = np.concatenate([target[up], np.tile(0.5 * target[sp], 2)])
        part = np.concatenate([nxt_part[up], np.zeros((2 * np.count_nonzero(sp), 4))])
        stage = np.concatenate([stage[up] + 1, np.full(2 * np.count_nonzero(sp), 3)])
    return val, err + spent, certified


def _rules(E, rows, lo, hi, target, stage, part):
    """Each interval's rule (``stage``), by :func:`_interval_rule`: its value,
    error estimate and, after the (7, 15) rule, what Patterson's extension
    would add to (its value, and the 15 nodes' part of the (15, 31) rule:
    value, node errors, sum of |g| w), as rows of ``part`` (M, 4), which a
    stage-2 interval takes. One evaluation with the rules padded to 16 nodes
    for small batches, where the call overhead dominates; one per stage for
    large ones, where the padded nodes' arithmetic would."""
    skip = _SKIP_FRAC * target
    # a stage-2 interval's nodes may take what the 15 nodes left of the skip budget
    skip = np.where(stage == 2, skip - np.minimum(part[:, 2], skip), skip)
    groups = [np.arange(rows.size)]
    if rows.size > _PAD_MAX and np.unique(stage).size > 1:
        groups = [np.flatnonzero(stage == r) for r in range(4)]
    s = np.empty((rows.size, 7))
    for i in groups:
        st = stage[i]
        s[i] = _interval_rule(E, rows[i], lo[i], hi[i], skip[i], _TRUNC_FRAC * target[i], _RX[st], _RWK[st], _RWG[st],
                              _RWP[st], _RN[st])
    v, vg, rerr, sgw = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
    p2 = stage == 2
    vK = np.where(p2, part[:, 1] + v, v)
    sg = np.where(p2, part[:, 3] + sgw, sgw)
    est = np.where(p2, np.abs(vK - part[:, 0]) + part[:, 2], np.abs(v - vg)) + rerr + 16 * EPS * sg
    nxt = np.column_stack([v, s[:, 4], s[:, 5], s[:, 6]])
    return vK, est, nxt


def _interval_rule(E, rows, lo, hi, budget, trunc, X, WK, WG, WP, n):
    """One rule's sums of int_lo^hi c f_y R dlam per interval.

    E holds the edge-pair constants (one row each), rows the edge pair of
    each interval; X, WK, WG, WP (M, 16) the nodes on [-1, 1], the rule's
    weights, the embedded rule's and those of the higher rule the nodes are
    part of (padded by zero weights), n (M,) its number of nodes (or (1, n)
    and n: one rule for all).
    Nodes whose contributions are provably pinned down (|c f_y| w times the
    width of the Frechet bounds max(0, P1 + P2 - 1) <= R <= min(P1, P2),
    P1 = P(w1 in I1), P2 = P(w2 in I2)) take the midpoint of those bounds,
    half their width as error, while these errors add up to at most
    ``budget`` (M,). The others' rectangle probabilities may err by
    trunc / (n |g| w) more each where the compiled kernel sums the
    tetrachoric series (|rho| < 0.6; at least 1e-17), ``trunc`` (M,) in all:
    that allowance is counted in their errors here too (the values here are
    Owen's formula's, within it).

    Returns
    -------
    sums : ndarray, shape (M, 7)
        The value, the embedded rule's value, the nodes' errors, sum |g| w,
        and the first, third and fourth of these with the weights WP.
    """
    half = 0.5 * (hi - lo)
    th = (0.5 * (hi + lo))[:, None] + half[:, None] * X  # (M, 16), theta = asin(rho)
    Er = E[rows]
    cE, v2, A_, B_ = Er[:, 0:1], Er[:, 1:2], Er[:, 2:3], Er[:, 3:4]
    r1 = np.abs(cE) / np.sqrt(v2)
    lam = np.sin(th) / r1
    cl = lam * cE
    det = v2 * np.cos(th) ** 2  # v2 - cl^2, without the cancellation near rho = 1
    Qf = (v2 * A_ * A_ - 2.0 * cl * A_ * B_ + B_ * B_) / det
    # c f_y d lam / d theta = sign(c) exp(-Q / 2) / (2 pi)
    g = np.sign(cE) * np.exp(-0.5 * Qf) / TWO_PI
    wk = half[:, None] * WK
    gw = np.abs(g) * wk
    thr = (budget / n)[:, None]
    R = np.zeros(lam.shape)
    Rerr = 0.5 * gw  # nodes skipped outright: R in [0, 1]
    cand = gw > thr
    mi, qi = np.nonzero(cand)
    if mi.size:
        _, v2m, al, be, cww, cw1y2, cw2y1, s22, vw2, l1, u1, l2, u2 = E[rows[mi]].T
        lm, clm, dm = lam[mi, qi], cl[mi, qi], det[mi, qi]
        # the conditional law of w given y = (alpha, beta): S_wy S_yy^-1 ...
        s12 = lm * cw1y2
        s21 = lm * cw2y1
        i11, i12, i22 = v2m / dm, -clm / dm, 1.0 / dm
        t1 = i11 * al + i12 * be
        t2 = i12 * al + i22 * be
        m1 = s12 * t2
        m2 = s21 * t1 + s22 * t2
        P11, P12 = s12 * i12, s12 * i22
        P21, P22 = s21 * i11 + s22 * i12, s21 * i12 + s22 * i22
        c11 = np.maximum(1.0 - P12 * s12, 1e-300)
        c12 = lm * cww - (P11 * s21 + P12 * s22)
        c22 = np.maximum(vw2 - (P21 * s21 + P22 * s22), 1e-300)
        # standardized limits, and cheap bounds first: R within the Frechet
        # bounds of the two interval masses P1, P2 (narrow where one is
        # nearly 0 or nearly 1)
        sd1, sd2 = np.sqrt(c11), np.sqrt(c22)
        A1 = np.clip((l1 - m1) / sd1, -40.0, 40.0)
        B1 = np.clip((u1 - m1) / sd1, -40.0, 40.0)
        A2 = np.clip((l2 - m2) / sd2, -40.0, 40.0)
        B2 = np.clip((u2 - m2) / sd2, -40.0, 40.0)
        nA1, nB1, nA2, nB2 = ndtr(np.stack([A1, B1, A2, B2]))
        P1, P2 = nB1 - nA1, nB2 - nA2
        Rhi = np.minimum(P1, P2) + 4e-16  # pads: rounding of the Phi differences
        Rlo = np.maximum(P1 + P2 - 1.0 - 4e-16, 0.0)
        Rb = Rhi - Rlo
        # greedy: per interval, skip the nodes of smallest |c f_y| w (Rhi - Rlo)
        # (taking R = the midpoint, error half that) while the errors so taken
        # stay within the budget
        B = gw.copy()
        B[mi, qi] *= Rb
        small = greedy_skip(0.5 * B, budget)[mi, qi]
        R[mi[small], qi[small]] = 0.5 * (Rhi + Rlo)[small]
        Rerr[mi, qi] = np.where(small, 0.5 * B[mi, qi], 0.0)
        full = ~small
        if full.any():
            f_ = np.flatnonzero(full)
            rho = np.clip(c12[f_] / (sd1[f_] * sd2[f_]), -1.0, 1.0)
            Rv, Re = _rect_mass(A1[f_], B1[f_], A2[f_], B2[f_], nA1[f_], nB1[f_], nA2[f_], nB2[f_],
                                rho, np.sqrt(np.maximum((1.0 - rho) * (1.0 + rho), 1e-300)))
            R[mi[f_], qi[f_]] = Rv
            gf = gw[mi[f_], qi[f_]]
            per_node = np.broadcast_to(trunc / n, (lam.shape[0],))[mi[f_]] / gf
            allow = np.where(np.abs(rho) < _TET_TO, np.maximum(per_node, _TET_TAIL), 0.0)
            Rerr[mi[f_], qi[f_]] = gf * (Re + allow)
    R = np.where(cand, R, 0.5)
    gR = g * R
    # a node's errors scale with its weight
    f = np.divide(WP, WK, out=np.zeros(np.broadcast_shapes(WP.shape, WK.shape)), where=WK > 0)
    return np.column_stack([np.sum(gR * wk, axis=1), np.sum(gR * (half[:, None] * WG), axis=1), np.sum(Rerr, axis=1),
                            np.sum(gw, axis=1), np.sum(gR * wk * f, axis=1), np.sum(Rerr * f, axis=1),
                            np.sum(gw * f, axis=1)])
