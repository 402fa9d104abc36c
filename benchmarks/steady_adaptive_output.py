"""The written field of the steady mode: the shipped figure-2(b) cases with and without levels.

    python benchmarks/steady_adaptive_output.py [--repeats 3] [--json PATH]

``cases/fig2a-steady.toml`` (160 x 60, ``levels = 0``: the graded psi march projected onto the
160 x 60 Q1 mesh, which is what it writes) against ``cases/fig2a-steady-adaptive.toml`` (160 x 15,
``levels = 4``: the adapted march written on its own mesh, ``dgseg/dg/march_mesh.py``), both as
shipped.  For each: CPU seconds of ``run_steady`` without writing (the march, the projection and
the summary; median of ``--repeats`` alternating repeats, after one warm-up run of each for the
numba compilation), and the L1 error of ``Result.phi_at_points`` (the written field) against the
exact steady section (TBT14 section 3.1.3, ``dgseg.problems.section_exact``), a midpoint rule on
1600 x 1200 points of [0, 4] x [0, 1], the same for both.  Writes
``benchmarks/results/steady_adaptive_output.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)
import numpy as np

import dgseg
from dgseg.physics import LinearShear
from dgseg.problems import field_xz, section_exact
from dgseg.runs.steady import run_steady

ROOT = Path(__file__).resolve().parents[1]
CASES = ("fig2a-steady", "fig2a-steady-adaptive")
GRID = (1600, 1200)


def l1_written(case: dgseg.Case, res: dgseg.Result) -> float:
    """int |phi_h - phi| dx dz over [0, L] x [0, 1], midpoints of a GRID-point grid."""
    sol, vel = section_exact(case), LinearShear(case.flow.alpha)
    nx, nz = GRID
    x = (np.arange(nx) + 0.5) * case.mesh.length / nx
    err = 0.0
    for zc in np.array_split((np.arange(nz) + 0.5) / nz, 8):
        X, Z = np.meshgrid(x, zc)
        err += float(np.abs(res.phi_at_points(X, Z) - field_xz(X, Z, sol, vel)).sum())
    return err * case.mesh.length / (nx * nz)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path, default=_common.RESULTS / "steady_adaptive_output.json")
    args = ap.parse_args()
    cases = {n: dgseg.Case.from_toml(ROOT / "cases" / f"{n}.toml") for n in CASES}
    cpu: dict[str, list[float]] = {n: [] for n in CASES}
    results = {}
    for n in CASES:  # warm-up: numba compilation
        results[n] = run_steady(cases[n], write=False, quiet=True)
    for _ in range(args.repeats):
        for n in CASES:
            c0 = time.process_time()
            results[n] = run_steady(cases[n], write=False, quiet=True)
            cpu[n].append(time.process_time() - c0)
    rows = []
    for n in CASES:
        case, res = cases[n], results[n]
        s = res.summary
        rows.append(
            {
                "case": n,
                "nx": case.mesh.nx,
                "nz": case.mesh.nz,
                "levels": case.mesh.get("levels", 0),
                "cpu_s": statistics.median(cpu[n]),
                "cpu_s_all": cpu[n],
                "l1_error": l1_written(case, res),
                "x_steps": s["steps"],
                "written_elements": s.get("output_elements", s["elements_final"]),
                "psi_elements_max": s.get("psi_elements_max", s["psi_elements"]),
            }
        )
    print(f"{'case':24s} {'mesh':>9s} {'L':>2s} {'CPU s':>7s} {'L1':>9s} {'x-steps':>8s} "
          f"{'written elements':>17s}")  # fmt: skip
    for r in rows:
        print(
            f"{r['case']:24s} {r['nx']:>4d} x {r['nz']:<3d} {r['levels']:>2d} {r['cpu_s']:7.2f} "
            f"{r['l1_error']:9.2e} {r['x_steps']:8d} {r['written_elements']:17d}"
        )
    out = {"rows": rows, "grid": list(GRID), "repeats": args.repeats, **_common.record()}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
