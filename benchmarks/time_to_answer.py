"""Time to answer: figure 2(a) on 160 x 60 elements, p = 1, from the initial fill to steady state.

    python benchmarks/time_to_answer.py            # figure 2(a) as shipped (160 x 60, p = 1)
    python benchmarks/time_to_answer.py --quick    # 40 x 15, steady_tol 1e-5 (tests)

``dgseg.run`` on ``cases/fig2a-homogeneous-simple-shear.toml`` with ``time.end`` raised so that
the run stops at the steady state (``SteadyStateCallback``: domain-mean |d phi/dt| of the cell
means below ``steady_tol = 1e-8``; the continuous TVB limiter converges to round-off), in memory
(no output files).  Configurations:

* ``numpy``: the reference backend (``dgseg.dg.kernels.use_backend("numpy")``, BLAS on one
  thread) -- the solver as it was before the fast kernels;
* ``numba``: the fused kernels on one thread (the default), the case's ``venkat`` limiter
  included (``dgseg/dg/limiters.py``);
* ``tvb/*``: the same with ``solver.limiter = "tvb"`` (the case's limiter when the issue was
  opened), whose fast path is complete;
* ``numba-Nt``: the kernels on N threads, with ``--threads N``;
* ``steady-mode/*``: ``[time] mode = "steady"`` (x-marching) where the case format has it.

Reported: wall time of the run, RHS evaluations (x-steps' RHS for the steady mode), steps, the
final time, the L1 error against ``dgseg.exact.HomogeneousInflow``
(``dgseg.problems.l1_error_section``, so that equal answers are compared) and the speed-up over
the numpy backend.  Writes
benchmarks/results/time_to_answer{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)

import dgseg
from dgseg.dg import kernels
from dgseg.problems import l1_error_section

FIG2A = C.ROOT / "cases" / "fig2a-homogeneous-simple-shear.toml"


def run_one(case, label: str, backend: str, threads: int) -> dict:
    C.set_threads(threads)
    with kernels.use_backend(backend):
        c0 = time.process_time()
        t0 = time.perf_counter()
        res = dgseg.run(case, write=False, quiet=True)
        wall_total = time.perf_counter() - t0
        cpu_total = time.process_time() - c0
    C.set_threads(1)
    s = res.summary
    return {
        "label": label,
        "mode": case.time.mode,
        "limiter": case.solver.limiter,
        "backend": backend,
        "threads": threads,
        "wall": s["wall_time"],
        "wall_with_setup": wall_total,
        "cpu_with_setup": cpu_total,
        "rhs_evaluations": s["rhs_evaluations"],
        "steps": s["steps"],
        "final_time": s["final_time"],
        "steady": s.get("steady"),
        "steady_rate": s.get("steady_rate"),
        "mass_balance": s.get("mass_balance"),
        "l1_error": l1_error_section(case, res),
        "wall_per_rhs": s["wall_time"] / max(s["rhs_evaluations"], 1),
        "dofs": res.semi.ndofs,
    }


def plot(rows: list[dict], path, title: str) -> None:
    plt = C.matplotlib_agg()
    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    labels = [r["label"] for r in rows]
    cpus = [r["cpu_with_setup"] for r in rows]
    bars = ax.barh(labels, cpus, color=["C3" if r["backend"] == "numpy" else "C0" for r in rows])
    for b, r in zip(bars, rows, strict=True):
        ax.text(
            b.get_width(),
            b.get_y() + b.get_height() / 2,
            f" {r['cpu_with_setup']:.3g} s cpu ({r['wall']:.3g} s wall),"
            f" {r['rhs_evaluations']} RHS, L1 {r['l1_error']:.2e}",
            va="center",
            fontsize=7,
        )
    ax.set_xscale("log")
    ax.set_xlabel("CPU time to the steady state, one thread [s]")
    ax.set_xlim(min(cpus) / 2, max(cpus) * 60)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="40 x 15, steady_tol 1e-5")
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument("--steady-tol", type=float, default=None)
    ap.add_argument(
        "--threads",
        type=int,
        default=1,
        help="also run the kernels on this many threads (on the shared 2-core machine two "
        "threads were 11x slower than one: a descheduled thread stalls every parallel region)",
    )
    ap.add_argument("--replot", action="store_true", help="redraw the PNG from the JSON only")
    args = ap.parse_args(argv)
    if args.replot:
        out = C.RESULTS if args.outdir is None else pathlib.Path(args.outdir)
        data = json.loads(
            (out / f"time_to_answer{'_quick' if args.quick else ''}.json").read_text()
        )
        mesh = f"{data['case']['mesh']['nx']} x {data['case']['mesh']['nz']}"
        title = f"figure 2(a) {mesh}, p = {data['case']['solver']['order']}: fill to steady state"
        plot(data["rows"], C.png_path("time_to_answer", args.outdir, args.quick), title)
        return 0
    base = dgseg.Case.from_toml(FIG2A)
    tol = args.steady_tol or (1e-5 if args.quick else 1e-8)
    changes = {"time.end": 200.0, "time.steady_tol": tol, "output.every": 200.0}
    if args.quick:
        changes.update({"mesh.nx": 40, "mesh.nz": 15})
    case = base.replace(changes)
    lim = case.solver.limiter
    configs = [("numpy", case, "numpy", 1), ("numba", case, "numba", 1)]
    if args.threads > 1:
        configs.append((f"numba-{args.threads}t", case, "numba", args.threads))
    if lim != "tvb":
        tvb = case.replace({"solver.limiter": "tvb"})
        configs += [("tvb/numpy", tvb, "numpy", 1), ("tvb/numba", tvb, "numba", 1)]
    # warm-up: compile (or load from numba's cache) every kernel a configuration uses
    for _, c, backend, threads in configs:
        run_one(c.replace({"mesh.nx": 4, "mesh.nz": 2, "time.end": 0.05}), "", backend, threads)
    rows = []
    for label, c, backend, threads in configs:
        rows.append(run_one(c, label, backend, threads))
        print(f"{label}: {rows[-1]['wall']:.2f} s, {rows[-1]['rhs_evaluations']} RHS", flush=True)
    # asked of the case format, not of a module's name: modules move, the key stays
    try:
        sc = case.replace({"time.mode": "steady"})
        has_steady = True
    except dgseg.CaseError:
        has_steady = False
    if has_steady:
        dgseg.run(sc.replace({"mesh.nx": 4, "mesh.nz": 2}), write=False, quiet=True)  # warm-up
        for backend in ("numpy", "numba"):
            rows.append(run_one(sc, f"steady-mode/{backend}", backend, 1))
            print(f"steady-mode/{backend}: {rows[-1]['wall']:.2f} s", flush=True)
    ref, ref_cpu = rows[0]["wall"], rows[0]["cpu_with_setup"]  # the case as shipped, numpy
    for r in rows:
        r["speedup_vs_numpy"] = ref / r["wall"] if r["wall"] > 0 else None
        r["cpu_speedup_vs_numpy"] = (
            ref_cpu / r["cpu_with_setup"] if r["cpu_with_setup"] > 0 else None
        )
    cols = [
        ("label", "configuration", ""),
        ("limiter", "limiter", ""),
        ("wall", "wall s", "{:.3f}"),
        ("cpu_with_setup", "cpu s", "{:.3f}"),
        ("rhs_evaluations", "RHS", "{:d}"),
        ("steps", "steps", "{:d}"),
        ("final_time", "t end", "{:.3f}"),
        ("wall_per_rhs", "s / RHS", "{:.2e}"),
        ("l1_error", "L1 error", "{:.3e}"),
        ("speedup_vs_numpy", "speed-up", "{:.1f}"),
        ("cpu_speedup_vs_numpy", "(cpu)", "{:.1f}"),
    ]
    print(C.table(rows, cols))
    mesh = f"{case.mesh.nx} x {case.mesh.nz}"
    data = {
        "benchmark": "time_to_answer",
        "description": f"figure 2(a), {mesh}, p = {case.solver.order}, fill to steady state",
        "quick": args.quick,
        **C.record(argv, threads=1),
        "case": case.to_dict(),
        "steady_tol": tol,
        "steady_mode_available": has_steady,
        "rows": rows,
        "load_average_end": list(__import__("os").getloadavg()),
    }
    path = C.write_json("time_to_answer", data, args.outdir, args.quick)
    plot(
        rows,
        C.png_path("time_to_answer", args.outdir, args.quick),
        f"figure 2(a) {mesh}, p = {case.solver.order}: fill to steady state (tol {tol:g})",
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
