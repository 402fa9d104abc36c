"""The adaptive section against uniform meshes: L1 error, CPU time and elements per level.

    python benchmarks/adaptive_section.py [--quick]

The problem is ``problems.section_error``'s: figure 2(a) with basal slip alpha = 0.5 (L = 1.4,
S = 1.5, homogeneous inflow phi0 = 0.6), p = 1 with the smooth limiter, time stepping to the
steady state (tolerance 1e-8, at most t = 20); L1 error against the exact steady section
(``dgseg.exact``, the JSON's ``l1_error``).  ``levels = 0..3`` on a 10 x 5 coarse mesh beside
uniform meshes of (10 x 5) 2^L elements (the finest elements of level L).  Times are CPU
seconds of the whole ``dgseg.run`` call (``time.process_time``: the machine is shared, wall
time is not comparable between runs), the medians of ``repeats`` runs alternating adaptive and
uniform; the first (compiling) run of each kind is discarded.

Writes ``benchmarks/results/adaptive_section.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)

import dgseg
from dgseg.problems import section_case

NX, NZ = 10, 5


def case(levels: int, nx: int = NX, nz: int = NZ) -> dgseg.Case:
    """The benchmark problem (module docstring) on nx x nz coarse elements with ``levels``."""
    changes = dict(
        flow__alpha=0.5,
        mesh__nx=nx,
        mesh__nz=nz,
        solver__order=1,
        solver__limiter="venkat",
        time__end=20.0,
        time__steady_tol=1e-8,
        output__every=20.0,
        compare="exact",
    )
    if levels:
        changes["mesh__levels"] = levels
    return section_case(**changes)


def measure(c: dgseg.Case) -> tuple[float, dict]:
    t0 = time.process_time()
    res = dgseg.run(c, write=False, quiet=True)
    return time.process_time() - t0, res.summary


def row(s: dict, cpu: list[float]) -> dict:
    return {
        "l1_error": s["l1_error"],
        "cpu_seconds": statistics.median(cpu),
        "cpu_all": cpu,
        "steps": s["steps"],
        "final_time": s["final_time"],
        "steady": s["steady"],
        "elements_final": s["elements_final"],
        "elements_max": s["elements_max"],
        "dofs_max": s["dofs_max"],
        "mass_balance": s["mass_balance"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="levels 0..1, one repeat")
    args = ap.parse_args()
    top = 1 if args.quick else 3
    repeats = 1 if args.quick else 3
    measure(case(1))  # compile the kernels of both kinds
    measure(case(0))
    rows = []
    for L in range(top + 1):
        ada_cpu, uni_cpu = [], []
        for _ in range(repeats):  # alternating, so a change of load hits both alike
            c, sa = measure(case(L))
            ada_cpu.append(c)
            c, su = measure(case(0, NX * 2**L, NZ * 2**L))
            uni_cpu.append(c)
        ada, uni = row(sa, ada_cpu), row(su, uni_cpu)
        rows.append(
            {"levels": L, "adaptive": ada, "uniform": uni, "uniform_mesh": [NX * 2**L, NZ * 2**L]}
        )
        print(
            f"L = {L}: adaptive L1 {ada['l1_error']:.3e} in {ada['cpu_seconds']:.2f} s CPU "
            f"({ada['elements_final']} elements, max {ada['elements_max']}, {ada['steps']} "
            f"steps); uniform {NX * 2**L} x {NZ * 2**L}: L1 {uni['l1_error']:.3e} in "
            f"{uni['cpu_seconds']:.2f} s CPU ({uni['steps']} steps)",
            flush=True,
        )
    out = {"coarse_mesh": [NX, NZ], "rows": rows, **_common.record()}
    name = "adaptive_section_quick.json" if args.quick else "adaptive_section.json"
    path = _common.RESULTS / name
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path.relative_to(_common.ROOT)}")


if __name__ == "__main__":
    main()
