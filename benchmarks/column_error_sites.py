"""Where the L1 error of the adaptive graded column sits: wall, fan, shock.

    python benchmarks/column_error_sites.py

The graded column of ``column_speed.py`` (normally graded fill, phi0 = 0.5, k = 2, S = 1, to
t = 1) with local time stepping (``dgseg/dg/lts_column.run_lts``), its pointwise L1 error (16
Gauss points per element) summed over three regions of the final state: the bottom wall
(z < 0.05: the fan's lower edge, a kink, reaches the wall near t = 1), the fan's interior
(0.05 <= z < 0.94) and the shock (z >= 0.94, at z = 0.957 at t = 1).  Runs: the jump indicator
alone (``column_speed``'s ``adaptive-lts p=1 r=R K=K`` curves) and with the kink indicator
and the directed buffer (``... kink=3e-4``), at the levels where 1e-5 is in reach.  The CPU
time is one run (``time.process_time``), for orientation; ``column_speed.py`` measures.

Writes ``benchmarks/results/column_error_sites.json``.
"""

from __future__ import annotations

import argparse
import time

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import column_speed as CS
import numpy as np
import work_precision as WP

import dgseg
from dgseg.dg.adaptive_column import INDICATORS, marks_from_indicator
from dgseg.dg.fields import initial_adapted
from dgseg.dg.lts_column import run_lts
from dgseg.dg.timestepping import step_factor
from dgseg.runs.compose import build_semidiscretisation, initial_profile

REGIONS = {"wall": (0.0, 0.05), "fan": (0.05, 0.94), "shock": (0.94, 1.0 + 1e-12)}
# (levels, refine, K, buffer, kink)
RUNS = [
    (8, 0.01, 4, 6, 0.0),
    (8, 0.01, 4, 1, 3e-4),
    (10, 0.005, 5, 11, 0.0),
    (10, 0.01, 5, 1, 3e-4),
    (10, 0.015, 6, 1, 3e-4),
]


def per_element(semi, U) -> np.ndarray:
    """int |phi_h - phi| over every element (16 Gauss points)."""
    s, w = np.polynomial.legendre.leggauss(WP.NGAUSS)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = semi.z0[:, None] + semi.h[:, None] * s[None, :]
    res = dgseg.Result({}, U=U, semi=semi)
    err = np.abs(res.phi_at_points(None, z.ravel()) - WP.exact_of("graded")(z.ravel()))
    return (err.reshape(z.shape) @ w) * semi.h


def one(levels: int, refine: float, K: int, buffer: int, kink: float) -> dict:
    c0 = time.process_time()
    case = CS._graded_case(1, levels, refine)
    semi = build_semidiscretisation(case)
    semi.levels = levels
    ind = INDICATORS["jump"]
    marks = lambda s, U: marks_from_indicator(ind(s, U), refine, refine / 4)  # noqa: E731
    U0 = initial_adapted(semi, initial_profile(case), marks)
    dt = CS.CFL * step_factor("ssprk3", 1) * semi.stable_dt()
    out = run_lts(
        semi, U0, 0.0, case.time.end, dt, K=min(K, levels), limiter=CS.LIMITER, refine=refine,
        coarsen=refine / 4, buffer=buffer, kink=kink, directed=kink > 0,
        kink_level=CS.KINK_LEVEL,
    )  # fmt: skip
    cpu = time.process_time() - c0
    e = per_element(semi, out.U)
    zc = semi.z0 + 0.5 * semi.h
    sites = {k: float(e[(zc >= a) & (zc < b)].sum()) for k, (a, b) in REGIONS.items()}
    worst = int(np.argmax(e))
    return {
        "levels": levels, "refine": refine, "K": min(K, levels), "buffer": buffer,
        "kink": kink, "cpu_one_run": cpu, "error": float(e.sum()), "sites": sites,
        "elements_final": semi.n, "elements_max": out.elements_max,
        "worst_element": {"z": float(zc[worst]), "h": float(semi.h[worst]),
                          "level": int(semi.tree.level[worst]), "error": float(e[worst])},
    }  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    args = ap.parse_args(argv)
    C.set_threads(1)
    one(2, 0.02, 2, 4, 0.0)
    one(2, 0.02, 2, 1, 3e-4)  # compile both paths first
    rows = []
    print("levels refine K buffer kink   L1        wall      fan       shock     CPU s")
    for spec in RUNS:
        r = one(*spec)
        rows.append(r)
        s = r["sites"]
        print(
            f"{r['levels']:6d} {r['refine']:6g} {r['K']:1d} {r['buffer']:6d} {r['kink']:6g} "
            f"{r['error']:.2e}  {s['wall']:.2e}  {s['fan']:.2e}  {s['shock']:.2e}  "
            f"{r['cpu_one_run']:.2f}",
            flush=True,
        )
    data = {
        "benchmark": "column_error_sites",
        "description": "graded column, local time stepping: the L1 error by region",
        **C.record(argv, threads=1),
        "regions": {k: list(v) for k, v in REGIONS.items()},
        "kink_level": CS.KINK_LEVEL,
        "rows": rows,
    }
    path = C.write_json("column_error_sites", data, args.outdir, False)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
