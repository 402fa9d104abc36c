"""Work-precision: L1 error against wall time for p = 0..3 under mesh refinement.

    python benchmarks/work_precision.py            # three problems, full refinement sequences
    python benchmarks/work_precision.py --quick    # two coarse meshes per order (tests)

Problems (exact solutions from ``dgseg.exact`` are the oracle):

* ``smooth``: the column from a smooth normally graded profile (``tests/test_dg_smooth.py``):
  ``phi(0, z) = sigma((z - 0.3) / 0.4)``, k = 2, S = 1, t = 0.15, bounds limiter; exact solution by
  characteristics.  CFL 0.9 (0.3 for p = 3, so the RK3 time error stays below the space error).
* ``shocks``: the column from a uniform ``phi0 = 0.37`` (k = 2, S = 1): two shocks meet at
  ``t_s = (phi0 + (1 - phi0) k) / S`` and leave a stationary shock at z = phi0; compared at
  ``t = 1.25 t_s`` with ``dgseg.exact.column_solution``.  TVB limiter (M = 0), CFL 0.9.
* ``xz``: figure 2(a) (``cases/fig2a-homogeneous-simple-shear.toml``, length 4) run from the fill
  to its steady state (``steady_tol = 1e-8``), compared with ``HomogeneousInflow`` through
  ``field_xz`` and ``LinearShear``.  Meshes (16 x 6) 2^k, the aspect of 160 x 60.

Wall time is the time loop (``state.wall``), fast kernels on one thread, after a warm-up that
compiles them.  L1 errors use 16 Gauss points per element (column) and 6 x 6 midpoints per
element (x-z: the exact field is discontinuous).  Reported: observed orders between successive
meshes and, for errors 1e-2, 1e-3, 1e-4, the cheapest measured run reaching them.  Writes
benchmarks/results/work_precision{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import copy
import math

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

import dgseg
from dgseg.dg.timestepping import integrate
from dgseg.exact import HomogeneousInflow, column_solution, field_xz
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.solve import build_semidiscretisation, make_limiter, project_initial

TARGETS = (1e-2, 1e-3, 1e-4)
FIG2A = C.ROOT / "cases" / "fig2a-homogeneous-simple-shear.toml"

COLUMN = {
    "name": "column",
    "scene": "z",
    "mixture": {"flux": "tunuguntla", "size_ratio": 2.0, "density_ratio": 1.0, "a": 1.0},
    "flow": {"S": 1.0},
    "initial": {"kind": "uniform", "phi": 0.5},
    "mesh": {"nz": 50},
    "solver": {"order": 1, "limiter": "tvb", "cfl": 0.9, "integrator": "ssprk3"},
    "time": {"end": 1.0},
    "output": {"every": 1.0},
}


def column_case(nz, p, **solver) -> dgseg.Case:
    d = copy.deepcopy(COLUMN)
    d["mesh"]["nz"] = nz
    d["solver"]["order"] = p
    d["solver"].update(solver)
    return dgseg.Case.from_dict(d)


# ---------------------------------------------------------------------------- smooth problem
S_SM, K_SM, T_SM = 1.0, 2.0, 0.15


def sigma(x):
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        f = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        g = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return f / (f + g)


def phi_smooth0(z):
    return sigma((np.asarray(z) - 0.3) / 0.4)


def smooth_exact(z, t=T_SM):
    """Characteristics ``z = xi + t c(phi0(xi))``, ``c = -S F'``, solved for xi by bisection."""
    flux = SegregationFlux(K_SM)
    lo = np.full_like(z, -1.0)
    hi = np.full_like(z, 2.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        zz = mid - t * S_SM * flux.dF(phi_smooth0(mid))
        lo = np.where(zz < z, mid, lo)
        hi = np.where(zz >= z, mid, hi)
    return phi_smooth0(0.5 * (lo + hi))


def l1_column(semi, U, exact_of_z, npts=16) -> float:
    from dgseg.solve import evaluate

    s, w = np.polynomial.legendre.leggauss(npts)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = (semi.z0[:, None] + semi.h * s[None, :]).ravel()
    err = np.abs(evaluate(semi, U, None, z) - exact_of_z(z))
    return float((err.reshape(semi.nz, npts) * w).sum() * semi.h)


def run_smooth(p: int, nz: int) -> dict:
    cfl = 0.3 if p == 3 else 0.9
    case = column_case(nz, p, limiter="bounds", cfl=cfl)
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, phi_smooth0)
    st = integrate(
        U0, 0.0, T_SM, cfl * semi.stable_dt(), semi.rhs, make_limiter(case, semi), "ssprk3"
    )
    return {
        "wall": st.wall,
        "rhs": st.rhs_evaluations,
        "error": l1_column(semi, st.U, smooth_exact),
        "ndofs": semi.ndofs,
        "h": 1.0 / nz,
        "nz": nz,
    }


# ---------------------------------------------------------------------------- shock problem
PHI0_SH, K_SH, S_SH = 0.37, 2.0, 1.0
T_SH = 1.25 * (PHI0_SH + (1 - PHI0_SH) * K_SH) / S_SH


def run_shocks(p: int, nz: int) -> dict:
    d = copy.deepcopy(COLUMN)
    d["mesh"]["nz"] = nz
    d["solver"]["order"] = p
    d["initial"]["phi"] = PHI0_SH
    d["time"] = {"end": T_SH}
    d["output"] = {"every": T_SH}
    res = dgseg.run(dgseg.Case.from_dict(d), write=False, quiet=True)
    flux = SegregationFlux(K_SH)
    err = l1_column(res.semi, res.U, lambda z: column_solution(T_SH, z, S_SH, flux, PHI0_SH))
    return {
        "wall": res.summary["wall_time"],
        "rhs": res.summary["rhs_evaluations"],
        "error": err,
        "ndofs": res.semi.ndofs,
        "h": 1.0 / nz,
        "nz": nz,
    }


# ---------------------------------------------------------------------------- x-z steady state
def run_xz(p: int, nx: int, nz: int, tol: float = 1e-8) -> dict:
    case = dgseg.Case.from_toml(FIG2A).replace(
        {
            "mesh.nx": nx,
            "mesh.nz": nz,
            "solver.order": p,
            "time.end": 60.0,
            "time.steady_tol": tol,
            "output.every": 60.0,
        }
    )
    res = dgseg.run(case, write=False, quiet=True)
    semi = res.semi
    sol = HomogeneousInflow(case.S, SegregationFlux(case.k), case.inflow.phi0)
    n = 6
    s = (np.arange(n) + 0.5) / n
    x = (semi.x0[:, None] + semi.hx * s).ravel()
    err = 0.0
    for j in range(semi.nz):  # row by row (bounded memory)
        z = semi.z0[j] + semi.hz * s
        X, Z = np.meshgrid(x, z)
        ex = field_xz(X, Z, sol, LinearShear(case.flow.alpha))
        err += float(np.abs(res.phi_at_points(X, Z) - ex).sum())
    err *= semi.length / (x.size * n * semi.nz)
    return {
        "wall": res.summary["wall_time"],
        "rhs": res.summary["rhs_evaluations"],
        "error": err,
        "ndofs": semi.ndofs,
        "h": 1.0 / nz,
        "nx": nx,
        "nz": nz,
        "steady": res.summary["steady"],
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


def cheapest(runs: list[dict], target: float) -> dict | None:
    ok = [r for r in runs if r["error"] <= target]
    if not ok:
        return None
    r = min(ok, key=lambda r: r["wall"])
    keys = ("p", "nz", "nx", "ndofs", "wall", "error", "rhs")
    return {k: r[k] for k in keys if k in r}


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
        ax.set_xlabel("wall time of the time loop [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("L1 error")
    fig.suptitle("dgseg work-precision (numba kernels, 1 thread)" + (" (quick)" if quick else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two coarse meshes per order")
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument("--only", choices=["smooth", "shocks", "xz"], action="append")
    args = ap.parse_args(argv)
    C.set_threads(1)
    warm_up()
    seq = sequences(args.quick)
    runners = {
        "smooth": lambda p, m: run_smooth(p, m),
        "shocks": lambda p, m: run_shocks(p, m),
        "xz": lambda p, m: run_xz(p, *m),
    }
    results = {}
    for name in args.only or ["smooth", "shocks", "xz"]:
        runs_by_p = {}
        for p, meshes in seq[name].items():
            runs = []
            for m in meshes:
                r = runners[name](p, m)
                r["p"] = p
                runs.append(r)
                print(
                    f"{name:7s} p={p} mesh={m!s:10s} dofs={r['ndofs']:7d} wall={r['wall']:8.3f} s"
                    f" rhs={r['rhs']:6d} L1={r['error']:.3e}",
                    flush=True,
                )
            runs_by_p[p] = runs
        orders = {p: observed_orders(r) for p, r in runs_by_p.items()}
        allruns = [r for rs in runs_by_p.values() for r in rs]
        cheap = {f"{t:.0e}": cheapest(allruns, t) for t in TARGETS}
        results[name] = {"runs": runs_by_p, "observed_orders": orders, "cheapest": cheap}

    print()
    for name, res in results.items():
        print(f"== {name}: observed orders (successive meshes)")
        for p, o in res["observed_orders"].items():
            print(f"   p={p}: " + ", ".join("-" if v is None else f"{v:.2f}" for v in o))
        rows = []
        for t, c in res["cheapest"].items():
            row = {"target": t}
            if c is None:
                row["answer"] = "not reached"
            else:
                mesh = f"{c['nx']}x{c['nz']}" if "nx" in c else f"nz={c['nz']}"
                row["answer"] = f"p={c['p']} {mesh} ({c['wall']:.3g} s, L1 {c['error']:.2e})"
            rows.append(row)
        print(C.table(rows, [("target", "L1 target", ""), ("answer", "cheapest (p, h)", "")]))
    data = {
        "benchmark": "work_precision",
        "description": "L1 error against wall time of the time loop, numba kernels on 1 thread",
        "quick": args.quick,
        "machine": C.machine(threads=1),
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
            "xz": {"case": "cases/fig2a-homogeneous-simple-shear.toml", "steady_tol": 1e-8},
        },
        "results": {
            name: {
                "runs": {str(p): r for p, r in res["runs"].items()},
                "observed_orders": {str(p): o for p, o in res["observed_orders"].items()},
                "cheapest": res["cheapest"],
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
