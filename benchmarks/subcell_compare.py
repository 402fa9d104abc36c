"""Sub-cell shock capturing against the smooth limiter: L1 error and wall time, p = 0..3.

    python benchmarks/subcell_compare.py            # the full comparison
    python benchmarks/subcell_compare.py --quick    # coarse meshes only (a smoke run)
    python benchmarks/subcell_compare.py --only subcell   # re-measure one limiter's rows
    python benchmarks/subcell_compare.py --only subcell --bounds   # with the bounds part

``--only LIMITER`` runs that limiter alone and keeps the other limiter's rows from the results
file already there (marked ``"kept": true``: measured in an earlier run, so their wall times
are not from the same run as the new rows).  ``--bounds`` switches on the bounds part of the
blending weight (``dgseg.dg.subcell.BOUNDS``, off by default) and writes
benchmarks/results/subcell_compare_bounds{,_quick}.json (its kept rows from that file).

``solver.limiter = "venkat"`` (the default) against ``"subcell"`` (``dgseg/dg/subcell.py``), same
mesh, same CFL, same integrator, on the shocked problems of ``docs/numerics.md`` ("Sub-cell shock
capturing"):

* ``column_small_k`` / ``column_large_k``: the uniform column (``dgseg.problems.column_case``,
  a = 1 so k = size_ratio, S = 1) with k = 0.1 and k = 10 from ``phi0 = 0.3 + 0.05 sqrt(2)``
  (irrational: the final interface is never an element face), 200 elements, to
  ``t = t_s / 2`` (``t_s = phi0 + (1 - phi0) k``, when the two shocks meet: both in flight);
  oracle ``dgseg.exact.column_solution``.
* ``graded``: the normally graded column (k = 2, phi = 0.4, to t = 0.5: two shocks and a fan in
  flight) on 50 .. 800 elements; oracle ``column_solution(..., "normally-graded")``.
* ``section``: figure 2(a) parameters with basal slip alpha = 0.5 (``problems.section_case``,
  length 1.4) on 80 x 40, from the fill to ``steady_tol = 1e-8`` (at most t = 20), compared
  with ``HomogeneousInflow`` (``problems.l1_error_section``); ``steady`` says whether it got
  there.  ``march``: the same case by the x-marching steady mode (``time.mode = "steady"``).

Wall time: the time loop's (``summary["wall_time"]``), after a warm-up of each (limiter, p) on
a tiny mesh (numba compiles or loads its cache there).  One thread.  Writes
benchmarks/results/subcell_compare{,_quick}.json.
"""

from __future__ import annotations

import argparse
import json
import math

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)

from dgseg.dg import subcell
from dgseg.problems import column_error, section_error

LIMITERS = ("venkat", "subcell")
ORDERS = (0, 1, 2, 3)
PHI0 = 0.3 + 0.05 * math.sqrt(2.0)


def column(kind: str, k: float, phi: float, t: float, nz: int, p: int, limiter: str) -> dict:
    res, err = column_error(kind, k, phi, t, nz, p, limiter)
    s = res.summary
    return {
        "p": p,
        "limiter": limiter,
        "nz": nz,
        "error": err,
        "wall": s["wall_time"],
        "steps": s.get("steps"),
        "mass_balance": s["mass_balance"],
        "phi_min": s["phi_min"],
        "phi_max": s["phi_max"],
    }


def section(nx: int, nz: int, p: int, limiter: str, mode: str) -> dict:
    res, err = section_error(p, limiter, mode, nx, nz)
    s = res.summary
    row = {
        "p": p,
        "limiter": limiter,
        "nx": nx,
        "nz": nz,
        "mode": mode,
        "error": err,
        "wall": s["wall_time"],
        "steps": s.get("steps"),
        "phi_min": s.get("phi_min"),
        "phi_max": s.get("phi_max"),
    }
    if mode == "transient":
        row.update(steady=s["steady"], final_time=s["final_time"], mass_balance=s["mass_balance"])
    return row


def _kept_rows(args, name: str) -> dict[str, list[dict]]:
    """The rows of the other limiters from the results file there, per problem."""
    name = f"{name}_quick.json" if args.quick else f"{name}.json"
    path = (C.RESULTS if args.outdir is None else C.pathlib.Path(args.outdir)) / name
    old = json.loads(path.read_text())["problems"]
    return {
        k: [dict(r, kept=True) for r in v["runs"] if r["limiter"] != args.only]
        for k, v in old.items()
    }


def _merge(rows: list[dict], old: list[dict]) -> list[dict]:
    """New rows and kept rows in the order of LIMITERS (each limiter's rows together)."""
    both = old + rows
    return [r for lim in LIMITERS for r in both if r["limiter"] == lim]


def warm_up(limiters=LIMITERS) -> None:
    for lim in limiters:
        for p in ORDERS:
            column("uniform", 2.0, 0.4, 0.05, 8, p, lim)
            section(4, 3, p, lim, "transient")
            section(4, 3, p, lim, "steady")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse meshes only")
    ap.add_argument("--outdir", default=None, help="where to write (default benchmarks/results)")
    ap.add_argument("--only", choices=LIMITERS, default=None, help="re-measure one limiter")
    ap.add_argument("--bounds", action="store_true", help="the bounds part of the weight on")
    args = ap.parse_args()
    result_name = "subcell_compare_bounds" if args.bounds else "subcell_compare"
    if args.bounds:
        subcell.BOUNDS = True
    C.set_threads(1)
    limiters = LIMITERS if args.only is None else (args.only,)
    kept = _kept_rows(args, result_name) if args.only is not None else {}
    warm_up(limiters)
    n_col = 50 if args.quick else 200
    ladder = [50, 100] if args.quick else [50, 100, 200, 400, 800]
    sec = (20, 10) if args.quick else (80, 40)
    out: dict = {"quick": args.quick, "problems": {}}
    for name, k in (("column_small_k", 0.1), ("column_large_k", 10.0)):
        t = 0.5 * (PHI0 + (1.0 - PHI0) * k)
        rows = [column("uniform", k, PHI0, t, n_col, p, lim) for lim in limiters for p in ORDERS]
        rows = _merge(rows, kept.get(name, []))
        out["problems"][name] = {"k": k, "phi0": PHI0, "t": t, "runs": rows}
        _print(name, rows)
    rows = [
        column("normally-graded", 2.0, 0.4, 0.5, nz, p, lim)
        for nz in ladder
        for lim in limiters
        for p in ORDERS
    ]
    if kept:  # the ladder: mesh by mesh, each mesh's limiters in order
        both = kept.get("graded", []) + rows
        rows = [
            r
            for nz in ladder
            for lim in LIMITERS
            for r in both
            if r["nz"] == nz and r["limiter"] == lim
        ]
    out["problems"]["graded"] = {"k": 2.0, "phi": 0.4, "t": 0.5, "runs": rows}
    _print("graded", rows)
    for mode, name in (("transient", "section"), ("steady", "march")):
        rows = [section(*sec, p, lim, mode) for lim in limiters for p in ORDERS]
        rows = _merge(rows, kept.get(name, []))
        out["problems"][name] = {"alpha": 0.5, "mesh": list(sec), "runs": rows}
        _print(name, rows)
    out.update(C.record())
    out["bounds"] = subcell.BOUNDS
    path = C.write_json(result_name, out, args.outdir, args.quick)
    print(f"wrote {path}")


def _print(name: str, rows: list[dict]) -> None:
    print(f"\n{name}")
    print(f"{'limiter':>8} {'p':>2} {'mesh':>8} {'L1':>10} {'wall s':>8} {'steps':>6}  notes")
    for r in rows:
        mesh = f"{r['nx']}x{r['nz']}" if "nx" in r else str(r["nz"])
        note = "" if r.get("steady", True) else "not steady by t = 20"
        steps = r["steps"] if r["steps"] is not None else -1
        print(
            f"{r['limiter']:>8} {r['p']:>2} {mesh:>8} {r['error']:10.3e} {r['wall']:8.2f}"
            f" {steps:>6}  {note}",
            flush=True,
        )


if __name__ == "__main__":
    main()
