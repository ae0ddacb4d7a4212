"""What information the bracket needs: the window bounds with exact inputs.

    python benchmarks/ideal_bounds.py [--samples N] [--quick] [--environments N] [--jobs N]

The third-order bounds (docs/design.md 4.6) read probabilities of at most
three steps. How close could a bound of their kind come with more? A Monte
Carlo of the collision indicators 1(E_t) of each sampled path gives
unbiased estimates of such bounds with *exact* inputs of any order, on the
same paths as the reference P(union E_t):

* ``U_k = sum_t P(W_t)``, W_t = E_t and none of E_{t-k}, ..., E_{t-1}: the
  window upper bound; its terms are probabilities of k + 1 steps. U_1 is
  the chain bound, U_2 ``window2`` (exact with the triples).
* ``L_k = sum_t [P(W_t) - sum_{s < t-k} P(W_t F_s)]``, F_s = E_s and not
  E_{s-1} the entries (F_0 = E_0): Bonferroni over the earlier entries, a
  lower bound (P(union) = sum_t P(W_t, no E_s for s < t - k), and the
  earlier hits are the union of the earlier entries); its terms are
  probabilities of k + 3 steps. ``window_lower1`` is L_1 with the four-step
  terms bounded from triples.

Path by path, sum_t 1(W_t) >= 1(union) >= sum_t 1(W_t) (1 - N_t), N_t the
number of entries before t - k, so each estimate is on its side of the
Monte Carlo estimate of the same paths, and the gaps have small errors.

And the tree-type upper bounds, in the breadth-first order of Hunter's tree
(on the exact pairs), each step v with parent a bounded by dropping all but
a few earlier events (``cherry`` keeps two):

* ``C3``: P(E_v, not E_a, not E_b) with the best earlier b for each v (the
  best that any choice of cherries can do with exact triples);
* ``C4t``: ``tree4`` with exact triples: four events kept,
  P(E_v, not E_a, not E_b, not E_c), the four-step term bounded from below
  by triples alone (Bonferroni, the best of its six forms; b, c among the
  grandparent and the TREE4_PARTNERS heaviest partners);
* ``C4``: the same with the exact four-step probability (b, then c, each
  the best earlier choice).

Cases: the demo, the demo with its noise tripled and the four safety-level
plans at 206 steps (against the bracket targets of
benchmarks/third_order_brackets.py: 3% above and 5% below, 10% each for
the tripled demo), then the random-environments experiment at 10 times the
default noise (against half of Hunter's mean absolute error), whose committed records
(``docs/random-environments-noise10-records.csv``) give Hunter's and the
best upper bound's errors. ``--quick``: the two demo cases only.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from third_order_brackets import cases  # the same cases (run from benchmarks/)
from trajrisk.bounds import BOUNDS
from trajrisk.bounds.third_order import TREE4_PARTNERS, _tree_plan
from trajrisk.events import EventProbabilities
from trajrisk.experiments import random_environments as rand_env

DOCS = Path(__file__).resolve().parent.parent / "docs"
WINDOWS = (1, 2, 3, 4, 6, 8, 12)
TREES = ("C3", "C4t", "C4")
CHUNK = 5000


def indicators(distribution, environment, n: int, rng):
    """Collision indicators (chunk, T+1) of n sampled paths, chunk by chunk."""
    rng = np.random.default_rng(rng)
    for a in range(0, n, CHUNK):
        x = distribution.sample(min(CHUNK, n - a), rng)
        hit = np.zeros(x.shape[:2], dtype=bool)
        for ob in environment.obstacles:
            hit |= ob.contains(x)
        yield hit


def path_sums(hit: np.ndarray, windows=WINDOWS) -> dict:
    """Per path: 1(union), and per window k the sums of 1(W_t) and of 1(W_t) (1 - N_t)."""
    n, T1 = hit.shape
    h = hit.astype(np.int32)
    ch = np.zeros((n, T1 + 1), dtype=np.int32)
    np.cumsum(h, axis=1, out=ch[:, 1:])  # ch[:, j] = hits before j
    F = h.copy()
    F[:, 1:] &= 1 - h[:, :-1]
    cf = np.zeros((n, T1 + 1), dtype=np.int32)
    np.cumsum(F, axis=1, out=cf[:, 1:])  # cf[:, j] = entries before j
    t = np.arange(T1)
    out = {"union": hit.any(axis=1).astype(float)}
    for k in windows:
        lo = np.maximum(t - k, 0)
        W = h * ((ch[:, t] - ch[:, lo]) == 0)
        out[f"U{k}"] = W.sum(axis=1).astype(float)
        out[f"L{k}"] = (W * (1 - cf[:, lo])).sum(axis=1).astype(float)
    return out


def _hunter_order(P2: np.ndarray):
    """Parent (-1 at a root) and breadth-first position of each step on
    Hunter's tree of the exact pair probabilities P2, as ``cherry`` and
    ``tree4`` order them."""
    n = P2.shape[0]
    i = np.arange(n - 1)
    ev = EventProbabilities(p=np.diag(P2).copy(), p_err=np.zeros(n), p_consecutive=P2[i, i + 1],
                            p_consecutive_err=np.zeros(n - 1), p_pair=P2, p_pair_err=np.zeros((n, n)))
    _, parent, _, _, pos = _tree_plan(ev, 0)
    return parent, pos


def tree_bounds(hit: np.ndarray, partners: int = TREE4_PARTNERS) -> dict:
    """The exact-input tree-type upper bounds C3, C4t and C4 (module docstring) of the paths ``hit`` (n, T+1)."""
    n, T1 = hit.shape
    X = hit.astype(np.float64)
    p = X.mean(axis=0)
    P2 = X.T @ X / n
    parent, pos = _hunter_order(P2)
    out = {"C3": 0.0, "C4t": 0.0, "C4": 0.0}
    for v in range(T1):
        a = parent[v]
        E = np.flatnonzero((pos < pos[v]) & (np.arange(T1) != a))
        if a < 0 or E.size == 0:
            term = p[v] if a < 0 else p[v] - P2[v, a]
            for key in out:
                out[key] += term
            continue
        base = hit[:, v] & ~hit[:, a]
        va = X[:, v] * X[:, a]
        pvab = va @ X[:, E] / n
        T3 = p[v] - P2[v, a] - P2[v, E] + pvab  # P(E_v, not E_a, not E_b) for each b in E
        j = int(np.argmin(T3))
        out["C3"] += max(T3[j], 0.0)
        # exact: the best b, then the best c
        keep = base & ~hit[:, E[j]]
        rest = np.delete(E, j)
        out["C4"] += min(T3[j], (keep[:, None] & ~hit[:, rest]).mean(axis=0).min()) if rest.size else T3[j]
        # triples only: b, c among the grandparent and the heaviest partners (as tree4)
        cand = set(E[np.argsort(-P2[v, E], kind="stable")][:partners].tolist())
        if parent[a] >= 0 and parent[a] in set(E.tolist()):
            cand.add(int(parent[a]))
        C = np.array(sorted(cand))
        k = np.searchsorted(E, C)
        best = T3[k].min()
        if C.size >= 2:
            XC = X[:, C]
            pvbc = (XC * X[:, v, None]).T @ XC / n
            pabc = (XC * X[:, a, None]).T @ XC / n
            pvb, pab, pbc = P2[v, C], P2[a, C], P2[np.ix_(C, C)]
            vab, vac = pvab[k][:, None], pvab[k][None, :]
            four = np.maximum.reduce([np.zeros_like(pvbc), vab + vac - P2[v, a], vab + pvbc - pvb[:, None],
                                      vac + pvbc - pvb[None, :], vab + pabc - pab[:, None], vac + pabc - pab[None, :],
                                      pvbc + pabc - pbc])
            T4 = T3[k][:, None] - np.maximum(pvb[None, :] - vac - pvbc + four, 0.0)
            np.fill_diagonal(T4, np.inf)
            best = min(best, T4.min())
        out["C4t"] += max(best, 0.0)
    return out


def exact_bounds(distribution, environment, n: int, rng, partners: int = TREE4_PARTNERS) -> dict:
    """Mean of each path sum, and the standard error of the union's and of
    each gap, and the tree-type bounds (C4t with ``partners`` heaviest partners)."""
    acc = defaultdict(list)
    hits = []
    for hit in indicators(distribution, environment, n, rng):
        hits.append(hit)
        for key, v in path_sums(hit).items():
            acc[key].append(v)
    cols = {key: np.concatenate(v) for key, v in acc.items()}
    u = cols["union"]
    res = {"truth": u.mean(), "se": u.std(ddof=1) / np.sqrt(u.size), "samples": u.size}
    for key, v in cols.items():
        if key != "union":
            res[key] = v.mean()
            res[key + "_se"] = (v - u).std(ddof=1) / np.sqrt(u.size)
    res.update(tree_bounds(np.concatenate(hits), partners))
    return res


def smallest_window(res: dict, kind: str, target: float):
    """The smallest window k whose exact bound meets the target (percent), or None."""
    for k in WINDOWS:
        gap = 100.0 * (res[f"{kind}{k}"] / res["truth"] - 1.0)
        if (kind == "U" and gap <= target) or (kind == "L" and -gap <= target):
            return k
    return None


def print_cases(samples: int, quick: bool, partners: int) -> None:
    print(f"Window bounds with exact inputs ({samples:.0e} paths each): gap to the Monte Carlo of the same paths, percent")
    print(f"{'case':26s} {'P(union)':>17s}  " + "  ".join(f"U_{k:<5d}" for k in WINDOWS) + "  | "
          + "  ".join(f"L_{k:<5d}" for k in WINDOWS) + "  | tree-type")
    for name, dist, env, (up, down) in cases(quick):
        t0 = time.perf_counter()
        r = exact_bounds(dist, env, samples, rng=0, partners=partners)
        gaps = lambda kind: "  ".join(f"{100 * (r[f'{kind}{k}'] / r['truth'] - 1):+6.1f}" for k in WINDOWS)  # noqa: E731
        trees = "  ".join(f"{key} {100 * (r[key] / r['truth'] - 1):+.1f}" for key in TREES)
        print(f"{name:26s} {r['truth']:.4f} +- {r['se']:.4f}  {gaps('U')}  | {gaps('L')}  | {trees}")
        ku, kl = smallest_window(r, "U", up), smallest_window(r, "L", down)
        say = lambda k, steps: f"window {k} ({steps} steps)" if k else f"more than window {WINDOWS[-1]}"  # noqa: E731
        print(f"{'':26s} upper within {up:g}%: {say(ku, ku + 1 if ku else 0)}; lower within {down:g}%: "
              f"{say(kl, kl + 3 if kl else 0)}   [{time.perf_counter() - t0:.0f} s]")


def _environment(args):
    i, samples, partners = args
    config = rand_env.Config.full(noise_scale=10.0)
    env, res, env_seed = rand_env.plan_one(config, i)
    r = exact_bounds(res.distribution, env, samples, rng=env_seed, partners=partners)
    return i, r


def print_environments(n_env: int, samples: int, jobs: int, partners: int) -> None:
    records = defaultdict(dict)
    with open(DOCS / "random-environments-noise10-records.csv") as f:
        for row in csv.DictReader(f):
            records[int(row["environment"])][row["bound"]] = float(row["value"])
    uppers = [b for b in next(iter(records.values())) if b in BOUNDS and BOUNDS[b].kind == "upper"]
    print(f"\nRandom environments at 10x noise ({n_env} of them, {samples:.0e} paths each; "
          f"the committed table's bounds from docs/random-environments-noise10-records.csv)")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs) as ex:
        results = dict(ex.map(_environment, [(i, samples, partners) for i in range(n_env)]))
    idx = sorted(results)
    mc = np.array([records[i]["monte_carlo"] for i in idx])
    truth = np.array([results[i]["truth"] for i in idx])
    hunter = 100 * np.mean(np.abs(np.array([records[i]["hunter"] for i in idx]) - mc))
    best = np.array([min(records[i][b] for b in uppers) for i in idx])
    print(f"  Monte Carlo mean {truth.mean():.4f} (the table's {mc.mean():.4f}); Hunter's MAE {hunter:.3f}, "
          f"the table's best upper {100 * np.mean(np.abs(best - mc)):.3f}, target (half Hunter's) {hunter / 2:.3f}")
    for k in WINDOWS:
        u = np.minimum(np.array([results[i][f"U{k}"] for i in idx]), 1.0)
        both = np.minimum(u - truth + mc, best)  # the better of the exact U_k and the table's best, against the table's MC
        print(f"  exact U_{k:<2d} ({k + 1:2d} steps): MAE {100 * np.mean(np.abs(u - truth)):6.3f}; with the table's best "
              f"upper {100 * np.mean(np.abs(both - mc)):6.3f}")
    for key in TREES:
        u = np.minimum(np.array([results[i][key] for i in idx]), 1.0)
        print(f"  exact {key:<4s}: MAE {100 * np.mean(np.abs(u - truth)):6.3f}")
    print(f"  [{time.perf_counter() - t0:.0f} s]")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000, help="paths per case (default 1e5)")
    ap.add_argument("--quick", action="store_true", help="the demo and the tripled demo only")
    ap.add_argument("--environments", type=int, default=100, help="random environments at 10x noise (default 100; 0: none)")
    ap.add_argument("--jobs", type=int, default=2, help="processes for the environments (default 2)")
    ap.add_argument("--partners", type=int, default=TREE4_PARTNERS,
                    help=f"C4t's heaviest partners per step (default tree4's, {TREE4_PARTNERS})")
    args = ap.parse_args(argv)
    if args.samples < 2:
        ap.error("--samples: must be at least 2")
    if args.environments < 0 or args.jobs < 1 or args.partners < 0:
        ap.error("--environments and --partners must be >= 0, --jobs >= 1")
    print_cases(args.samples, args.quick, args.partners)
    if not args.quick and args.environments:
        print_environments(args.environments, args.samples, args.jobs, args.partners)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
