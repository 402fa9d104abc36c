"""Where the CPU of an adaptive section run goes, per element-step, against a base commit.

    python benchmarks/adaptive_section_cost.py [--against REF] [--repeats 3] [--quick] [--name N]

The rows of ``benchmarks/adaptive_section.py``'s ``fast`` table (the same cases: ``p1_fast``
at ``levels = 5``, ``p0`` at ``levels = 5``), each run whole by ``dgseg.run`` in a fresh
process, once with this checkout and once with the ``dgseg`` package of commit ``REF``
(``git archive``, default ``BASE``), alternating, ``repeats`` times after one discarded
compiling run of each.  Every run reports its CPU seconds (``time.process_time``, one
thread) and their split, measured by wrapping the methods of ``AdaptiveSection2D`` that both
versions have:

* ``rhs``: the right-hand side (numba kernel and its call), with the elements of every call
  summed, so ``rhs_ns_per_element`` is the CPU per element-evaluation;
* ``limiter``: the stage limiter (``venkat_fused`` on the tree; a no-op at p = 0);
* ``adapt``: ``AdaptiveSection2D.adapt`` (the new tree, its balance, the transfer of the
  solution, ``set_tree``), of which ``set_tree`` separately;
* ``marks``: the indicator and the marking (``AdaptCallback`` minus ``adapt``);
* ``rest``: the remainder (stage updates, the other callbacks, the Python loop).

Also the yardstick of ``benchmarks/section_speed.py``: the uniform ``Section2D`` fused kernel
(p = 1, 160 x 80, the same problem) per element-evaluation, medians of calls in each process.
Medians over the repeats; ratios within this one run (the machine is shared).

Writes ``benchmarks/results/adaptive_section_cost.json`` (``--name N``: ``N.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time

import _common

#: the commit the costs are compared against (the kernels before this benchmark's changes)
BASE = "ef60652"
#: (name, levels) of the rows measured (``adaptive_section.FAST`` configurations)
ROWS = (("p1_fast", 5), ("p0", 5))
QUICK_ROWS = (("p1_fast", 3), ("p0", 3))


def worker(name: str, levels: int) -> dict:
    """One run of the row in this process (the ``dgseg`` on ``sys.path``), timed by parts."""
    import numpy as np

    import dgseg
    from dgseg.dg import kernels

    kernels.set_threads(1)
    where = os.path.dirname(os.path.dirname(dgseg.__file__))

    import adaptive_section as B

    from dgseg.dg import callbacks as CB
    from dgseg.dg.adaptive_section import AdaptiveSection2D as A
    from dgseg.dg.semidiscretisation import Section2D
    from dgseg.dg.tables import tables_2d
    from dgseg.physics import make_flux, make_velocity

    acc = {k: 0.0 for k in ("rhs", "limiter", "adapt", "set_tree", "callback")}
    acc["elements"] = 0

    def timed(key, f):
        def g(*a, **kw):
            t0 = time.process_time()
            r = f(*a, **kw)
            acc[key] += time.process_time() - t0
            return r

        return g

    rhs0, lim0, adapt0, set0 = A.rhs, A.limiter, A.adapt, A.set_tree
    after0 = CB.AdaptCallback.after_step

    def rhs(self, U):
        acc["elements"] += self.n
        return rhs0(self, U)

    A.rhs = timed("rhs", rhs)
    A.limiter = lambda self, *a, **kw: timed("limiter", lim0(self, *a, **kw))
    A.adapt = timed("adapt", adapt0)
    A.set_tree = timed("set_tree", set0)
    CB.AdaptCallback.after_step = timed("callback", after0)

    every = B.EVERY if name == "p1_fast" else B.P0_EVERY
    c = B.case(levels, every=every, **B.FAST[name])
    t0 = time.process_time()
    s = dgseg.run(c, write=False, quiet=True).summary
    cpu = time.process_time() - t0
    out = {
        "dgseg": where,
        "cpu_seconds": cpu,
        "rhs": acc["rhs"],
        "limiter": acc["limiter"],
        "adapt": acc["adapt"],
        "set_tree": acc["set_tree"],
        "marks": acc["callback"] - acc["adapt"],
        "rest": cpu - acc["rhs"] - acc["limiter"] - acc["callback"],
        "element_evaluations": acc["elements"],
        "rhs_ns_per_element": 1e9 * acc["rhs"] / max(acc["elements"], 1),
        **{k: s[k] for k in ("steps", "elements_final", "elements_max", "l1_error")},
        "mass_balance": float(s["mass_balance"]),
    }
    # the yardstick: Section2D's fused kernel, p = 1, 160 x 80, on a state of the same problem
    t = tables_2d(1)
    flux, vel = make_flux("tunuguntla", 1.26**3, "constant"), make_velocity("linear", 0.5)
    ref = Section2D(t, 160, 80, 1.4, flux, vel, lambda z: np.full(np.shape(z), 0.6), S=1.5)
    U = 0.5 + 0.3 * (np.random.default_rng(0).random(ref.shape) - 0.5)
    ref.rhs(U)
    _, cpu1 = _common.median_times(lambda: ref.rhs(U), min_repeats=20, budget=0.5)
    out["section2d_ns_per_element"] = 1e9 * cpu1 / (160 * 80)
    return out


def run(path: str, name: str, levels: int) -> dict:
    """:func:`worker` in a fresh process with ``path`` first on ``PYTHONPATH``."""
    env = dict(os.environ, PYTHONPATH=path, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    code = (
        "import sys, json; sys.path.insert(0, sys.argv[1]); import adaptive_section_cost as w; "
        "sys.path.insert(0, sys.argv[2]); assert 'dgseg' not in sys.modules; "
        "print(json.dumps(w.worker(sys.argv[3], int(sys.argv[4]))))"
    )
    args = [sys.executable, "-c", code, str(_common.HERE), path, name, str(levels)]
    r = subprocess.run(args, env=env, capture_output=True, text=True, check=True, cwd=path)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert os.path.samefile(out.pop("dgseg"), path), "the worker imported another dgseg"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default=BASE, help="the base commit (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="levels 3, one repeat")
    ap.add_argument(
        "--name", default="adaptive_section_cost", help="results file stem (default %(default)s)"
    )
    args = ap.parse_args()
    rows = QUICK_ROWS if args.quick else ROWS
    repeats = 1 if args.quick else args.repeats
    base_commit = subprocess.run(
        ["git", "rev-parse", args.against], cwd=_common.ROOT, capture_output=True, text=True,
        check=True,
    ).stdout.strip()  # fmt: skip
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tar = os.path.join(tmp, "base.tar")
        subprocess.run(
            ["git", "archive", "-o", tar, base_commit, "dgseg"], cwd=_common.ROOT, check=True
        )
        with tarfile.open(tar) as f:
            f.extractall(tmp, filter="data")
        paths = {"this": str(_common.ROOT), "base": tmp}
        for name, levels in rows:
            runs = {"this": [], "base": []}
            for which in paths:  # compile (and discard)
                run(paths[which], name, levels)
            for _ in range(repeats):
                for which in paths:  # alternating: a change of load hits both alike
                    runs[which].append(run(paths[which], name, levels))
            row = {"name": name, "levels": levels}
            for which, rs in runs.items():
                med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
                med["cpu_all"] = [r["cpu_seconds"] for r in rs]
                row[which] = med
            row["speedup_cpu"] = row["base"]["cpu_seconds"] / row["this"]["cpu_seconds"]
            ns = (row[w]["rhs_ns_per_element"] for w in ("base", "this"))
            row["speedup_rhs"] = next(ns) / next(ns)
            results.append(row)
            for which in paths:
                m = row[which]
                print(
                    f"{name} L = {levels} {which:>4}: {m['cpu_seconds']:.2f} s CPU "
                    f"(rhs {m['rhs']:.2f}, limiter {m['limiter']:.2f}, adapt {m['adapt']:.2f} "
                    f"[set_tree {m['set_tree']:.2f}], marks {m['marks']:.2f}, rest "
                    f"{m['rest']:.2f}); rhs {m['rhs_ns_per_element']:.0f} ns/element, "
                    f"Section2D {m['section2d_ns_per_element']:.0f} ns/element; {m['steps']} "
                    f"steps, elements {m['elements_final']} (max {m['elements_max']}), L1 "
                    f"{m['l1_error']:.4e}",
                    flush=True,
                )
            print(f"  speedup: {row['speedup_cpu']:.2f}x CPU, {row['speedup_rhs']:.2f}x rhs")
    out = {"base_commit": base_commit, "repeats": repeats, "rows": results, **_common.record()}
    name = f"{args.name}_quick.json" if args.quick else f"{args.name}.json"
    path = _common.RESULTS / name
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path.relative_to(_common.ROOT)}")


if __name__ == "__main__":
    main()
