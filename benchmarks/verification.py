"""Verification figures of the DG solver against the exact solutions (the numbers behind
tests/test_dg_*.py, printed as tables and written to benchmarks/results/verification.json).

    python benchmarks/verification.py [--quick]

1. Column (scene z), uniform fill: both shock heights at 0.3 and 0.7 of the time to full
   segregation, error in units of the element height h (nz = 100), for phi0 = 0.5, 0.1 and
   k = 1, 2, 1/8, p = 0 and 1; L1 error at 0.6 t_s under refinement with observed orders.
2. Chute section (scene xz), figure 2(a) parameters on [0, 1.4] x [0, 1], steady state:
   psi1, psi2 (before x_s) and psi3 (after) heights, error in units of h; x_s from the
   intersection of the fitted shock lines, in units of the element length; L1 error and orders.
3. Smooth column (``dgseg.problems.smooth_run``, also tests/test_dg_smooth.py's problem): L1
   errors and observed orders, p = 0..3.

The problems and their exact solutions are ``dgseg.problems``'.  Writes
benchmarks/results/verification{,_quick}.json (or into ``--outdir``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import _common as C  # noqa: I001  (puts this checkout first on sys.path)
import numpy as np

from dgseg.exact import column_solution
from dgseg.physics import SegregationFlux
from dgseg.problems import (
    SMOOTH_SEQUENCES,
    column_run,
    column_shock_heights,
    l1_error_column,
    l1_error_section,
    observed_orders,
    section_shock_lines,
    section_steady,
    smooth_exact,
    smooth_run,
)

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
                    _, lo, up, ex = column_shock_heights(k, phi0, nz, order, t, z)
                    worst = max(worst, abs(lo[0] - ex["psi1"]) / h, abs(up[0] - ex["psi2"]) / h)
                rows.append({"p": order, "phi0": phi0, "k": k, "max_shock_error_h": worst})
    return rows


def column_l1(order, ns=(25, 50, 100, 200)):
    phi0, k = 0.3, 2.0
    t = 0.6 * (phi0 + (1 - phi0) * k)
    errs, walls = [], []
    for nz in ns:
        t0 = time.perf_counter()
        res = column_run(k, phi0, nz, order, t)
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
        case, res = section_steady(alpha, nx, nz)
        out["l1"].append(l1_error_section(case, res))
        out["wall"].append(res.summary["wall_time"])
        out["rhs"].append(res.summary["rhs_evaluations"])
    out["orders"] = observed_orders([1 / nz for _, nz in meshes], out["l1"]).tolist()
    # shock positions on the finest mesh
    lines = section_shock_lines(case, res)
    hx, hz = lines["hx"], lines["hz"]
    e1 = [abs(c[0] - z1) / hz for c, z1 in zip(lines["low"], lines["z1"], strict=True)]
    e2 = [abs(c[0] - z2) / hz for c, z2 in zip(lines["up"], lines["z2"], strict=True)]
    e3 = [abs(c[0] - lines["z3"]) / hz for c in lines["interface"]]
    out.update(
        psi1_error_h=max(e1),
        psi2_error_h=max(e2),
        psi3_error_h=max(e3),
        x_s=lines["x_s"],
        x_s_exact=lines["x_s_exact"],
        x_s_error_hx=abs(lines["x_s"] - lines["x_s_exact"]) / hx,
    )
    return out


def smooth():
    rows = []
    for order, meshes, cfl in SMOOTH_SEQUENCES:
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
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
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
    out.update(C.record(argv))
    outdir = RESULTS if args.outdir is None else Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    name = "verification_quick.json" if args.quick else "verification.json"
    (outdir / name).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
