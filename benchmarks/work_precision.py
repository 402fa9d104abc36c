"""Work-precision: L1 error against wall time for p = 0..3 under mesh refinement.

    python benchmarks/work_precision.py            # three problems, full refinement sequences
    python benchmarks/work_precision.py --quick    # two coarse meshes per order (tests)

Problems (exact solutions from ``dgseg.exact`` are the oracle):

* ``smooth``: the column from a smooth normally graded profile (``dgseg.problems.smooth_run``):
  ``phi(0, z) = sigma((z - 0.3) / 0.4)``, k = 2, S = 1, t = 0.15, bounds limiter; exact solution by
  characteristics.  CFL 0.9 (0.3 for p = 3, so the RK3 time error stays below the space error).
* ``shocks``: the column from a uniform ``phi0 = 0.3 + 0.05 sqrt(2)`` (k = 2, S = 1; irrational
  so that z = phi0 is never an element face): two shocks meet at
  ``t_s = (phi0 + (1 - phi0) k) / S`` and leave a stationary shock at z = phi0; compared at
  ``t = 1.25 t_s`` with ``dgseg.exact.column_solution``.  TVB limiter (M = 0), CFL 0.9.
* ``xz``: figure 2(a) (``cases/fig2a-homogeneous-simple-shear.toml`` as shipped: length 4, its
  limiter) run from the fill to its steady state (``steady_tol = 1e-8``, at most to t = 20; runs
  that stop there are flagged ``steady: false``), compared with
  ``HomogeneousInflow`` through ``field_xz`` and ``LinearShear``
  (``dgseg.problems.l1_error_section``).  Meshes (16 x 6) 2^k, the
  aspect of 160 x 60.

Cost is the CPU time of the run (one thread, so on an idle core it is the wall time; on the
shared benchmark machine the wall time is inflated by other jobs, and is recorded too as
``wall``, the time loop's ``state.wall``), fast kernels, after a warm-up that compiles them.
L1 errors use 16 Gauss points per element (column) and 6 x 6 midpoints per element (x-z: the
exact field is discontinuous).  Reported: observed orders between successive
meshes and, for errors 1e-2, 1e-3, 1e-4, the cheapest measured run reaching them.  Writes
benchmarks/results/work_precision{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import time

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

import dgseg
from dgseg.exact import column_solution
from dgseg.physics import SegregationFlux
from dgseg.problems import SMOOTH_K as K_SM
from dgseg.problems import SMOOTH_S as S_SM
from dgseg.problems import SMOOTH_T_END as T_SM
from dgseg.problems import (
    column_case,
    l1_error_column,
    l1_error_section,
    smooth_exact,
    smooth_run,
)

TARGETS = (1e-2, 1e-3, 1e-4)
FIG2A = C.ROOT / "cases" / "fig2a-homogeneous-simple-shear.toml"


def _row(res: dgseg.Result, cpu: float, error: float, **mesh) -> dict:
    """The measured run: cost (wall, cpu, RHS evaluations), L1 error, size and mesh."""
    return {
        "wall": res.summary["wall_time"],
        "cpu": cpu,
        "rhs": res.summary["rhs_evaluations"],
        "error": error,
        "ndofs": res.semi.ndofs,
        "h": 1.0 / mesh["nz"],
        **mesh,
    }


# ---------------------------------------------------------------------------- smooth problem


def run_smooth(p: int, nz: int) -> dict:
    res = smooth_run(p, nz, 0.3 if p == 3 else 0.9)
    return _row(res, res.summary["cpu_time"], l1_error_column(res, smooth_exact), nz=nz)


# ---------------------------------------------------------------------------- shock problem
# phi0 irrational: the final interface z = phi0 never falls on an element face (on a face the
# stationary shock is captured exactly and the error drops to round-off, which says nothing)
PHI0_SH, K_SH, S_SH = 0.3 + 0.05 * math.sqrt(2.0), 2.0, 1.0
T_SH = 1.25 * (PHI0_SH + (1 - PHI0_SH) * K_SH) / S_SH


def run_shocks(p: int, nz: int) -> dict:
    case = column_case(
        mesh__nz=nz, solver__order=p, initial__phi=PHI0_SH, time__end=T_SH, output__every=T_SH
    )
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    flux = SegregationFlux(K_SH)
    err = l1_error_column(res, lambda z: column_solution(T_SH, z, S_SH, flux, PHI0_SH))
    return _row(res, cpu, err, nz=nz)


# ---------------------------------------------------------------------------- x-z steady state
T_END_XZ = 20.0  # converging runs are steady by t = 4.3 .. 8; the others stop here (flagged)


def run_xz(p: int, nx: int, nz: int, tol: float = 1e-8) -> dict:
    case = dgseg.Case.from_toml(FIG2A).replace(
        {
            "mesh.nx": nx,
            "mesh.nz": nz,
            "solver.order": p,
            "time.end": T_END_XZ,
            "time.steady_tol": tol,
            "output.every": T_END_XZ,
        }
    )
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    return {
        **_row(res, cpu, l1_error_section(case, res), nx=nx, nz=nz),
        "limiter": case.solver.limiter,
        "steady": res.summary["steady"],
        "steady_rate": res.summary["steady_rate"],
        "final_time": res.summary["final_time"],
    }


# ---------------------------------------------------------------------------- driver
def sequences(quick: bool) -> dict:
    if quick:
        col = {0: [10, 20], 1: [10, 20], 2: [10, 20], 3: [10, 20]}
        xz = {0: [(16, 6), (32, 12)], 1: [(16, 6), (32, 12)], 2: [(16, 6)], 3: [(16, 6)]}
        return {"smooth": col, "shocks": col, "xz": xz}
    smooth = {
        0: [20, 40, 80, 160, 320, 640, 1280],
        1: [10, 20, 40, 80, 160, 320, 640],
        2: [10, 20, 40, 80, 160, 320],
        3: [10, 20, 40, 80, 160],
    }
    shocks = {
        0: [25, 50, 100, 200, 400, 800, 1600],
        1: [25, 50, 100, 200, 400, 800],
        2: [25, 50, 100, 200, 400],
        3: [25, 50, 100, 200, 400],
    }
    base = [(16 * 2**k, 6 * 2**k) for k in range(5)]
    xz = {0: base[1:5], 1: base[0:4], 2: base[0:4], 3: base[0:3]}
    return {"smooth": smooth, "shocks": shocks, "xz": xz}


def observed_orders(runs: list[dict]) -> list[float | None]:
    out = []
    for a, b in zip(runs[:-1], runs[1:], strict=True):
        if a["error"] > 0 and b["error"] > 0:
            out.append(math.log(a["error"] / b["error"]) / math.log(a["h"] / b["h"]))
        else:
            out.append(None)
    return out


def fitted_order(runs: list[dict]) -> float | None:
    """Least-squares slope of log(error) against log(h) over the whole sequence.

    More telling than successive ratios when the error fluctuates with the mesh, as for the
    stationary shock, whose sub-cell position ``frac(nz phi0)`` changes from mesh to mesh.
    """
    pts = [(math.log(r["h"]), math.log(r["error"])) for r in runs if r["error"] > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def cheapest(runs: list[dict], target: float) -> dict | None:
    ok = [r for r in runs if r["error"] <= target]
    if not ok:
        return None
    r = min(ok, key=lambda r: r["cpu"])
    keys = ("p", "nz", "nx", "ndofs", "cpu", "wall", "error", "rhs")
    return {k: r[k] for k in keys if k in r}


def extrapolated(runs_by_p: dict, target: float, dim: int) -> dict | None:
    """Cheapest p by extrapolation from its finest run, for a target no run reached.

    ``error ~ h^r`` with r the least-squares order of the sequence (:func:`fitted_order`),
    cost ``~ h^-(dim + 1)`` (elements times steps).  An estimate, flagged as such in the output;
    None where no order is positive.
    """
    best = None
    for p, runs in runs_by_p.items():
        r = fitted_order(runs)
        b = runs[-1]
        if r is None or r <= 0.1 or not b["error"] > target:
            continue
        h = b["h"] * (target / b["error"]) ** (1.0 / r)
        cpu = b["cpu"] * (b["h"] / h) ** (dim + 1)
        if best is None or cpu < best["cpu_estimate"]:
            best = {"p": p, "h": h, "nz": math.ceil(1.0 / h), "cpu_estimate": cpu, "order": r}
    return best


def warm_up() -> None:
    run_smooth(1, 4)
    run_shocks(0, 4)
    run_xz(1, 4, 2, tol=1e-3)


def plot(results: dict, path, quick: bool) -> None:
    plt = C.matplotlib_agg()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.3))
    for ax, (name, res) in zip(axes, results.items(), strict=True):
        for p, runs in sorted(res["runs"].items()):
            ax.loglog(
                [r["wall"] for r in runs], [r["error"] for r in runs], "-o", ms=4, label=f"p={p}"
            )
        for t in TARGETS:
            ax.axhline(t, color="k", lw=0.6, ls=":")
        ax.set_title(name)
        ax.set_xlabel("CPU time of the run, one thread [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("L1 error")
    fig.suptitle("dgseg work-precision (numba kernels, 1 thread)" + (" (quick)" if quick else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summarise(name: str, runs_by_p: dict) -> dict:
    """Observed orders, the cheapest run per target and extrapolations where none reached it."""
    allruns = [r for rs in runs_by_p.values() for r in rs]
    cheap = {f"{t:.0e}": cheapest(allruns, t) for t in TARGETS}
    dim = 2 if name == "xz" else 1
    return {
        "runs": runs_by_p,
        "observed_orders": {p: observed_orders(r) for p, r in runs_by_p.items()},
        "fitted_orders": {p: fitted_order(r) for p, r in runs_by_p.items()},
        "cheapest": cheap,
        "extrapolated": {
            k: extrapolated(runs_by_p, float(k), dim) for k, c in cheap.items() if c is None
        },
    }


def report(results: dict) -> None:
    for name, res in results.items():
        print(f"== {name}: observed orders (successive meshes)")
        for p, o in res["observed_orders"].items():
            fit = res["fitted_orders"][p]
            print(
                f"   p={p}: "
                + ", ".join("-" if v is None else f"{v:.2f}" for v in o)
                + ("" if fit is None else f"   (least-squares fit {fit:.2f})")
            )
        rows = []
        for t, c in res["cheapest"].items():
            row = {"target": t}
            if c is None:
                e = res["extrapolated"].get(t)
                row["answer"] = "not reached" + (
                    f" (extrapolated: p={e['p']}, nz~{e['nz']}, ~{e['cpu_estimate']:.3g} s cpu)"
                    if e
                    else ""
                )
            else:
                mesh = f"{c['nx']}x{c['nz']}" if "nx" in c else f"nz={c['nz']}"
                row["answer"] = f"p={c['p']} {mesh} ({c['cpu']:.3g} s cpu, L1 {c['error']:.2e})"
            rows.append(row)
        print(C.table(rows, [("target", "L1 target", ""), ("answer", "cheapest (p, h)", "")]))


PROBLEMS = ("smooth", "shocks", "xz")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two coarse meshes per order")
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument(
        "--only",
        choices=PROBLEMS,
        action="append",
        help="run only these problems; the others are taken from the existing JSON",
    )
    args = ap.parse_args(argv)
    C.set_threads(1)
    warm_up()
    seq = sequences(args.quick)
    runners = {
        "smooth": lambda p, m: run_smooth(p, m),
        "shocks": lambda p, m: run_shocks(p, m),
        "xz": lambda p, m: run_xz(p, *m),
    }
    runs: dict[str, dict] = {}
    for name in args.only or PROBLEMS:
        runs_by_p = {}
        for p, meshes in seq[name].items():
            runs_by_p[p] = []
            for m in meshes:
                r = runners[name](p, m)
                r["p"] = p
                runs_by_p[p].append(r)
                print(
                    f"{name:7s} p={p} mesh={m!s:10s} dofs={r['ndofs']:7d} wall={r['wall']:8.3f} s"
                    f" cpu={r['cpu']:8.3f} s rhs={r['rhs']:6d} L1={r['error']:.3e}",
                    flush=True,
                )
        runs[name] = runs_by_p
    old = (C.RESULTS if args.outdir is None else pathlib.Path(args.outdir)) / (
        f"work_precision{'_quick' if args.quick else ''}.json"
    )
    if args.only and old.exists():
        prev = json.loads(old.read_text())["results"]
        for name in PROBLEMS:
            if name not in runs and name in prev:
                runs[name] = {int(p): r for p, r in prev[name]["runs"].items()}
    results = {name: summarise(name, runs[name]) for name in PROBLEMS if name in runs}
    print()
    report(results)
    data = {
        "benchmark": "work_precision",
        "description": "L1 error against CPU time of the run (one thread), numba kernels",
        "quick": args.quick,
        **C.record(argv, threads=1),
        "targets": list(TARGETS),
        "problems": {
            "smooth": {
                "k": K_SM,
                "S": S_SM,
                "t": T_SM,
                "limiter": "bounds",
                "cfl": "0.9 (0.3 at p=3)",
            },
            "shocks": {
                "k": K_SH,
                "S": S_SH,
                "phi0": PHI0_SH,
                "t": T_SH,
                "limiter": "tvb",
                "cfl": 0.9,
            },
            "xz": {
                "case": "cases/fig2a-homogeneous-simple-shear.toml",
                "limiter": dgseg.Case.from_toml(FIG2A).solver.limiter,
                "steady_tol": 1e-8,
                "t_end": T_END_XZ,
            },
        },
        "results": {
            name: {
                "runs": {str(p): r for p, r in res["runs"].items()},
                "observed_orders": {str(p): o for p, o in res["observed_orders"].items()},
                "fitted_orders": {str(p): o for p, o in res["fitted_orders"].items()},
                "cheapest": res["cheapest"],
                "extrapolated": res["extrapolated"],
            }
            for name, res in results.items()
        },
    }
    path = C.write_json("work_precision", data, args.outdir, args.quick)
    plot(results, C.png_path("work_precision", args.outdir, args.quick), args.quick)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
