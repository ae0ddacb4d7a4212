"""End-to-end timing of event_probabilities with the compiled 2D pair kernel
(trajrisk._ck), against the p_t-only call (``pairs='none'``) and, optionally,
against the kernel of another git revision, all in the same run.

    python benchmarks/bench_ck_pair2d.py [--quick] [--against REV] [--rounds N]

Workloads: ``hard`` and ``cluttered`` of benchmarks/run.py (the plans as
given and resampled to 1000 steps), the plain demo and the paper-like
example. For each workload and pairs mode the table gives the median time
of ``pairs='none'``, of the kernel of REV (if given) and of this tree's,
the ratios to ``pairs='none'`` (the targets are such ratios) and REV / this,
the largest |difference| / (sum of the two error bounds), and the share of
pair values whose error is certified. Calls are interleaved round by round
(none, REV, this) so that the load of this shared machine hits all alike.

``--against REV`` builds the compiled modules of that revision's
``src/trajrisk/_ck`` into a temporary package (about two minutes)
and swaps its ``std_pair_mass`` and ``whiten_pairs`` in at the seam
trajrisk.events uses.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import trajrisk.events as EV  # noqa: E402
from run import workloads as run_workloads  # noqa: E402
from trajrisk import _ck  # noqa: E402

STATS = {"n": 0, "certified": 0}
SETUP = '''
from Cython.Build import cythonize
from setuptools import Extension, setup
ext = [Extension(f"{pkg}.{{n}}", [f"{pkg}/{{n}}.pyx"], extra_compile_args=["-O3", "-ffp-contract=off"]) for n in {names!r}]
setup(ext_modules=cythonize(ext, compiler_directives={{"language_level": 3, "boundscheck": False, "wraparound": False,
      "cdivision": True, "initializedcheck": False}}))
'''


def build_revision(rev: str, where: Path):
    """The compiled kernel of git revision ``rev`` as a package in ``where``:
    (std_pair_mass, whiten_pairs) of that revision."""
    root = HERE.parent
    pkg = "ck_" + "".join(c if c.isalnum() else "_" for c in rev)
    d = where / pkg
    d.mkdir()
    # the revision's own entry points (std_pair_mass with its defaults), relative imports only
    init = subprocess.run(["git", "-C", str(root), "show", f"{rev}:src/trajrisk/_ck/__init__.py"],
                          capture_output=True, text=True, check=True).stdout
    (d / "__init__.py").write_text(init)
    names = []
    files = subprocess.run(["git", "-C", str(root), "ls-tree", "--name-only", f"{rev}:src/trajrisk/_ck"],
                           capture_output=True, text=True, check=True).stdout.split()
    for file in files:
        if file.endswith((".pyx", ".pxd")):
            got = subprocess.run(["git", "-C", str(root), "show", f"{rev}:src/trajrisk/_ck/{file}"],
                                 capture_output=True, text=True, check=True)
            # the revision's own modules cimport one another under its package name
            (d / file).write_text(got.stdout.replace("trajrisk._ck.", f"{pkg}."))
            if file.endswith(".pyx"):
                names.append(file[:-4])
    (where / "setup.py").write_text(SETUP.format(pkg=pkg, names=tuple(names)))
    subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=where, check=True, capture_output=True)
    sys.path.insert(0, str(where))
    ck = importlib.import_module(pkg)
    events = importlib.import_module(f"{pkg}._events2d")
    return ck.std_pair_mass, events.whiten_pairs


def counting(kernel):
    def run(zs, wt, K, tol, marginals):
        val, err, cert = kernel(zs, wt, K, tol, marginals)
        STATS["n"] += cert.size
        STATS["certified"] += int(cert.sum())
        return val, err, cert

    return run


def workloads(quick):
    wls = {w.name: w for w in run_workloads()}
    for name in ("hard", "cluttered"):
        yield name, wls[name].env, lambda w=wls[name]: w.make()
        if not quick:
            yield f"{name}, 1000 steps", wls[name].env, lambda w=wls[name]: w.make(1000)
    yield "plain demo", wls["demo"].env, lambda: wls["demo"].make()
    yield "paper-like", wls["paper-like"].env, lambda: wls["paper-like"].make()


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no 1000-step plans")
    ap.add_argument("--against", metavar="REV", help="also time the kernel of this git revision (e.g. main)")
    ap.add_argument("--rounds", type=int, default=11, help="rounds per row (3 for the 1000-step plans)")
    args = ap.parse_args(argv)
    this = (counting(_ck.std_pair_mass), EV.whiten_pairs)
    tmp = tempfile.TemporaryDirectory()
    other = build_revision(args.against, Path(tmp.name)) if args.against else None

    def use(k):
        EV.std_pair_mass, EV.whiten_pairs = k

    print(f"pair kernel threads: {_ck.kernel_threads()} (OMP_NUM_THREADS sets it; a REV before the threads runs in one)")
    print(f"{'workload':22s} {'pairs':12s} {'none s':>8s} {'rev s':>8s} {'this s':>8s} {'rev/none':>8s} "
          f"{'this/none':>9s} {'rev/this':>8s} {'max|d|/(e+e)':>12s} {'certified':>9s}")
    for name, env, make in workloads(args.quick):
        dist = make()
        _ = dist.pair_cov, dist.consecutive_cov  # the distribution's own cost is not the kernel's
        rounds = 3 if dist.steps > 500 else args.rounds
        for pairs in ("consecutive", "all"):
            run = lambda p=pairs: EV.event_probabilities(dist, env, pairs=p)  # noqa: E731
            use(this)
            run(), run("none")  # warm-up
            t_none, t_rev, t_this = [], [], []
            for _ in range(rounds):
                use(this)
                t_none.append(timed(lambda: run("none")))
                if other is not None:
                    use(other)
                    t_rev.append(timed(run))
                use(this)
                t_this.append(timed(run))
            STATS.update(n=0, certified=0)
            use(this)
            b = run()
            cert = STATS["certified"] / max(STATS["n"], 1)
            tn, tt = statistics.median(t_none), statistics.median(t_this)
            tr, dmax = float("nan"), float("nan")
            if other is not None:
                use(other)
                a = run()
                tr = statistics.median(t_rev)
                if pairs == "all":
                    d = np.abs(a.p_pair - b.p_pair) / np.maximum(a.p_pair_err + b.p_pair_err, 1e-300)
                else:
                    d = np.abs(a.p_consecutive - b.p_consecutive) / np.maximum(a.p_consecutive_err + b.p_consecutive_err, 1e-300)
                dmax = float(d.max())
            print(f"{name + ' (' + str(dist.steps) + ')':22s} {pairs:12s} {tn:8.4f} {tr:8.4f} {tt:8.4f} {tr / tn:8.2f} "
                  f"{tt / tn:9.2f} {tr / tt:8.2f} {dmax:12.3f} {cert:9.3f}", flush=True)
    use(this)
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
