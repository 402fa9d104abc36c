"""Verification figures of the DG solver against the exact solutions (the numbers behind
tests/test_dg_*.py, printed as tables and written to benchmarks/results/verification.json).

    python benchmarks/verification.py [--quick]

1. Column (scene z), uniform fill: both shock heights at 0.3 and 0.7 of the time to full
   segregation, error in units of the element height h (nz = 100), for phi0 = 0.5, 0.1 and
   k = 1, 2, 1/8, p = 0 and 1; L1 error at 0.6 t_s under refinement with observed orders.
2. Chute section (scene xz), figure 2(a) parameters on [0, 1.4] x [0, 1], steady state:
   psi1, psi2 (before x_s) and psi3 (after) heights, error in units of h; x_s from the
   intersection of the fitted shock lines, in units of the element length; L1 error and orders.
3. Smooth column (tests/test_dg_smooth.py's problem): L1 errors and observed orders, p = 0..3.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

from conftest import column_case, l1_error_column, observed_orders  # noqa: E402
from test_dg_column import crossing  # noqa: E402
from test_dg_section import crossings_in_z, exact_solution, l1_error, steady  # noqa: E402
from test_dg_smooth import exact as smooth_exact  # noqa: E402
from test_dg_smooth import smooth_run  # noqa: E402

import dgseg  # noqa: E402
from dgseg.exact import column_shocks, column_solution  # noqa: E402
from dgseg.physics import LinearShear, SegregationFlux  # noqa: E402

RESULTS = Path(__file__).parent / "results"


def column_shock_errors(nz=100):
    rows = []
    h = 1.0 / nz
    z = np.linspace(0.5 * h, 1 - 0.5 * h, 4000)
    for order in (0, 1):
        for phi0 in (0.5, 0.1):
            for k in (1.0, 2.0, 0.125):
                t_s = phi0 + (1 - phi0) * k
                worst = 0.0
                for frac in (0.3, 0.7):
                    t = frac * t_s
                    c = column_case(
                        mixture__size_ratio=k,
                        initial__phi=phi0,
                        mesh__nz=nz,
                        solver__order=order,
                        time__end=t,
                    )
                    res = dgseg.run(c, write=False, quiet=True)
                    phi = res.phi_at_points(None, z)
                    ex = column_shocks(t, 1.0, SegregationFlux(k), phi0)
                    lo = crossing(z, phi, 0.5 * (1 + phi0))[0]
                    up = crossing(z, phi, 0.5 * phi0)[0]
                    worst = max(worst, abs(lo - ex["psi1"]) / h, abs(up - ex["psi2"]) / h)
                rows.append({"p": order, "phi0": phi0, "k": k, "max_shock_error_h": worst})
    return rows


def column_l1(order, ns=(25, 50, 100, 200)):
    phi0, k = 0.3, 2.0
    t = 0.6 * (phi0 + (1 - phi0) * k)
    errs, walls = [], []
    for nz in ns:
        c = column_case(
            mixture__size_ratio=k, initial__phi=phi0, mesh__nz=nz, solver__order=order, time__end=t
        )
        t0 = time.perf_counter()
        res = dgseg.run(c, write=False, quiet=True)
        walls.append(time.perf_counter() - t0)
        errs.append(
            l1_error_column(res, lambda z: column_solution(t, z, 1.0, SegregationFlux(k), phi0))
        )
    return {
        "p": order,
        "nz": list(ns),
        "l1": errs,
        "wall": walls,
        "orders": observed_orders([1 / n for n in ns], errs).tolist(),
    }


def section(alpha, meshes):
    out = {"alpha": alpha, "meshes": meshes, "l1": [], "wall": [], "rhs": []}
    for nx, nz in meshes:
        case, res = steady(alpha, nx, nz)
        out["l1"].append(l1_error(case, res))
        out["wall"].append(res.summary["wall_time"])
        out["rhs"].append(res.summary["rhs_evaluations"])
    out["orders"] = observed_orders([1 / nz for _, nz in meshes], out["l1"]).tolist()
    # shock positions on the finest mesh
    sol = exact_solution(case)
    vel = LinearShear(alpha)
    hx, hz = case.mesh.length / nx, 1.0 / nz
    phi0 = case.inflow.phi0
    z = np.linspace(0.5 * hz, 1 - 0.5 * hz, 3000)
    xs = np.linspace(0.15, 0.8, 12) * sol.x_s
    e1, e2, p1, p2 = [], [], [], []
    for x in xs:
        lo = crossings_in_z(res, x, 0.5 * (1 + phi0), z)[0]
        up = crossings_in_z(res, x, 0.5 * phi0, z)[0]
        e1.append(abs(lo - vel.z_of_psi(sol.psi1(x))) / hz)
        e2.append(abs(up - vel.z_of_psi(sol.psi2(x))) / hz)
        p1.append(vel.psi(lo))
        p2.append(vel.psi(up))
    a1, a2 = np.polyfit(xs, p1, 1), np.polyfit(xs, p2, 1)
    x_s = (a2[1] - a1[1]) / (a1[0] - a2[0])
    e3 = [
        abs(crossings_in_z(res, x, 0.5, z)[0] - vel.z_of_psi(phi0)) / hz
        for x in np.linspace(1.1 * sol.x_s, case.mesh.length - hx, 5)
    ]
    out.update(
        psi1_error_h=max(e1),
        psi2_error_h=max(e2),
        psi3_error_h=max(e3),
        x_s=x_s,
        x_s_exact=sol.x_s,
        x_s_error_hx=abs(x_s - sol.x_s) / hx,
    )
    return out


def smooth():
    rows = []
    for order, meshes, cfl in [
        (0, [40, 80, 160, 320], 0.9),
        (1, [20, 40, 80, 160], 0.9),
        (2, [10, 20, 40, 80], 0.9),
        (3, [10, 20, 40, 80], 0.3),
    ]:
        errs = [l1_error_column(smooth_run(order, n, cfl), smooth_exact) for n in meshes]
        rows.append(
            {
                "p": order,
                "nz": meshes,
                "l1": errs,
                "orders": observed_orders([1 / n for n in meshes], errs).tolist(),
            }
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    out: dict = {}
    out["column_shocks"] = column_shock_errors(40 if args.quick else 100)
    print("column, shock heights at 0.3 and 0.7 t_s (nz = 100): max error / h")
    for r in out["column_shocks"]:
        print(f"  p={r['p']} phi0={r['phi0']:<4} k={r['k']:<6} {r['max_shock_error_h']:.3f}")
    out["column_l1"] = [
        column_l1(p, (25, 50) if args.quick else (25, 50, 100, 200)) for p in (0, 1, 2)
    ]
    print("column L1 at 0.6 t_s (phi0 = 0.3, k = 2)")
    for r in out["column_l1"]:
        print(
            f"  p={r['p']} nz={r['nz']} L1={[f'{e:.2e}' for e in r['l1']]} "
            f"orders={[f'{o:.2f}' for o in r['orders']]}"
        )
    meshes = [(14, 10), (28, 20)] if args.quick else [(14, 10), (28, 20), (56, 40)]
    out["section"] = [section(a, meshes) for a in (0.0, 0.5)]
    print("section, steady state (figure 2(a) parameters, length 1.4)")
    for r in out["section"]:
        print(
            f"  alpha={r['alpha']} L1={[f'{e:.2e}' for e in r['l1']]} "
            f"orders={[f'{o:.2f}' for o in r['orders']]} wall={[f'{w:.2f}' for w in r['wall']]}"
            f" rhs={r['rhs']}"
        )
        print(
            f"    finest mesh: psi1 {r['psi1_error_h']:.2f} h, psi2 {r['psi2_error_h']:.2f} h, "
            f"psi3 {r['psi3_error_h']:.2f} h, x_s {r['x_s']:.4f} vs {r['x_s_exact']:.4f} "
            f"({r['x_s_error_hx']:.2f} hx)"
        )
    if not args.quick:
        out["smooth"] = smooth()
        print("smooth column: L1 and observed orders")
        for r in out["smooth"]:
            print(
                f"  p={r['p']} L1={[f'{e:.2e}' for e in r['l1']]} "
                f"orders={[f'{o:.2f}' for o in r['orders']]}"
            )
    from dgseg.solve import machine_info

    out["machine"] = machine_info()
    RESULTS.mkdir(exist_ok=True)
    name = "verification_quick.json" if args.quick else "verification.json"
    (RESULTS / name).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
