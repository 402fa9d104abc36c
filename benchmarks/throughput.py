"""Throughput of the DG operator: PID = wall seconds per degree of freedom per RHS evaluation.

    python benchmarks/throughput.py            # p = 0..3, 1e3 .. 1e6 DOFs, scenes z and xz
    python benchmarks/throughput.py --quick    # 1e3 and 1e4 DOFs, a few seconds (tests)

For every scene, order and mesh: the RHS (split into the volume pass, which also takes the face
traces, and the face pass: fluxes and lifting), the stage limiter (TVB then Zhang-Shu bounds;
also the smooth ``venkat`` limiter plus bounds, figure 2(a)'s default now, numpy for the numpy
backend), the Runge-Kutta stage update, and a whole SSP-RK3 step (with TVB) divided by its three
RHS evaluations (``pid_step``, everything included).  Backends: the numba kernels on one thread
(the headline), on two threads, and the numpy reference (BLAS pinned to one thread).  Times are
medians of repeats.

The state is a realistic one: the L2 projection of the exact solution (the column at half the
shock-meeting time; the steady field of figure 2(a) in x-z), limited once, so the limiters see
shocks and segregated plateaus as in a run.  The peak RSS of the largest meshes is measured in a
fresh process (``--rss-probe``).  Writes benchmarks/results/throughput{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

from dgseg.dg.limiters import bounds_limiter, tvb_limiter_1d, tvb_limiter_2d
from dgseg.dg.semidiscretisation import Column1D, Section2D, project
from dgseg.dg.tables import tables_1d, tables_2d
from dgseg.dg.timestepping import _stage, ssp_step
from dgseg.exact import HomogeneousInflow, column_solution, field_xz
from dgseg.physics import LinearShear, SegregationFlux

TARGET_PID = 5e-8
K_FIG2A = 1.26**3  # s^a with s = 1.26, a = 3
S_FIG2A, PHI0 = 1.5, 0.6


def mesh_for(scene: str, p: int, ndofs: float) -> tuple[int, int]:
    """(nx, nz) with about ``ndofs`` degrees of freedom (square element grid in x-z)."""
    if scene == "z":
        return 1, max(2, round(ndofs / (p + 1)))
    n = max(2, round((ndofs / (p + 1) ** 2) ** 0.5))
    return n, n


def build(scene: str, p: int, nx: int, nz: int, backend: str):
    if scene == "z":
        return Column1D(tables_1d(p), nz, SegregationFlux(2.0), S=1.0, backend=backend)
    return Section2D(
        tables_2d(p),
        nx,
        nz,
        4.0,
        SegregationFlux(K_FIG2A),
        LinearShear(0.0),
        lambda z: np.full(np.shape(z), PHI0),
        S=S_FIG2A,
        backend=backend,
    )


def realistic_state(semi) -> np.ndarray:
    """L2 projection of an exact solution with shocks (see module docstring)."""
    t = semi.tables
    if isinstance(semi, Column1D):
        flux = SegregationFlux(2.0)
        t_half = 0.5 * (0.4 + 0.6 * 2.0)
        z = semi.z0[:, None] + semi.h * t.Xq[None, :]
        return project(t, column_solution(t_half, z, 1.0, flux, 0.4))
    sol = HomogeneousInflow(S_FIG2A, SegregationFlux(K_FIG2A), PHI0)
    vel = LinearShear(0.0)
    U = np.empty(semi.shape)
    for j in range(semi.nz):  # row by row: bounded memory for the 1e6-DOF meshes
        x = semi.x0[:, None] + semi.hx * t.Xq[None, :]
        z = semi.z0[j] + semi.hz * t.Zq[None, :]
        U[j] = project(t, field_xz(x, z, sol, vel))
    return U


def make_limit(semi, backend: str):
    t = semi.tables
    if isinstance(semi, Column1D):

        def limit(U):
            return tvb_limiter_1d(U, t, semi.h, 0.0, backend=backend) + bounds_limiter(
                U, t, backend=backend
            )

        return limit
    im = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)

    def limit2(U):
        n = tvb_limiter_2d(U, t, semi.hx, semi.hz, 0.0, im, backend=backend)
        return n + bounds_limiter(U, t, backend=backend)

    return limit2


def make_venkat(semi, backend: str, K: float = 5.0):
    """The smooth limiter (figure 2(a)'s default) plus bounds, on the given backend."""
    from dgseg.dg.limiters import venkat_limiter_1d, venkat_limiter_2d

    t = semi.tables
    if isinstance(semi, Column1D):

        def limit(U):
            n = venkat_limiter_1d(U, t, semi.h, K, backend=backend)
            return n + bounds_limiter(U, t, backend=backend)

        return limit
    im = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)

    def limit2(U):
        n = venkat_limiter_2d(U, t, semi.hx, semi.hz, K, im, backend=backend)
        return n + bounds_limiter(U, t, backend=backend)

    return limit2


def measure(scene, p, ndofs_target, backend, threads, budget) -> dict:
    nx, nz = mesh_for(scene, p, ndofs_target)
    C.set_threads(threads)
    semi = build(scene, p, nx, nz, backend)
    n = semi.ndofs
    limit = make_limit(semi, backend)
    U = realistic_state(semi)
    limit(U)
    dt = 0.9 * semi.stable_dt()
    L, _ = semi.rhs(U)
    Ue = U + dt * L  # a forward-Euler stage: what the limiter sees in a run
    fast = backend == "numba"
    row = {
        "scene": scene,
        "p": p,
        "nx": nx,
        "nz": nz,
        "ndofs": n,
        "backend": backend,
        "threads": threads,
    }

    def timed(part, f, setup=None):
        row[f"t_{part}"], row[f"cpu_{part}"] = C.median_times(f, setup, budget=budget)

    timed("rhs", lambda: semi.rhs(U))
    if fast:
        out = np.empty(semi.shape)
        timed("volume", lambda: semi.rhs_volume(U, out))
        timed("faces", lambda: semi.rhs_faces(out))
    timed("limiter", limit, Ue.copy)
    if p > 0:
        timed("venkat", make_venkat(semi, backend), Ue.copy)
    row["cells_limited"] = int(limit(Ue.copy()))
    row["cells"] = int(np.prod(semi.shape[:-1]))
    timed("stage", lambda: _stage(U, Ue, L, 0.75, 0.25, dt, fast))
    timed("step", lambda: ssp_step(U, dt, semi.rhs, limit, "ssprk3", backend))
    row["pid"] = row["t_rhs"] / n
    row["pid_cpu"] = row["cpu_rhs"] / n
    row["pid_step"] = row["t_step"] / (3 * n)
    row["pid_step_cpu"] = row["cpu_step"] / (3 * n)
    for part in ("volume", "faces", "limiter", "venkat", "stage"):
        if f"t_{part}" in row:
            row[f"pid_{part}"] = row[f"t_{part}"] / n
            row[f"pid_{part}_cpu"] = row[f"cpu_{part}"] / n
    return row


def rss_probe(scene: str, p: int, ndofs: float) -> dict:
    """Build, run three SSP-RK3 steps on one thread and report the peak RSS (own process)."""
    base = C.peak_rss_mb()
    C.set_threads(1)
    nx, nz = mesh_for(scene, p, ndofs)
    semi = build(scene, p, nx, nz, "numba")
    limit = make_limit(semi, "numba")
    U = realistic_state(semi)
    limit(U)
    dt = 0.9 * semi.stable_dt()
    for _ in range(3):
        U = ssp_step(U, dt, semi.rhs, limit, "ssprk3")[0]
    return {
        "scene": scene,
        "p": p,
        "nx": nx,
        "nz": nz,
        "ndofs": semi.ndofs,
        "solution_mb": U.nbytes / 2**20,
        "rss_after_imports_mb": base,
        "peak_rss_mb": C.peak_rss_mb(),
    }


def measure_rss() -> list[dict]:
    """Peak RSS of three SSP-RK3 steps on the 1e6-DOF meshes, each in a fresh process."""
    rss = []
    for scene, p in (("xz", 3), ("xz", 1), ("z", 3)):
        cmd = [sys.executable, __file__, "--rss-probe", scene, str(p), "1e6"]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rss.append(json.loads(res.stdout.strip().splitlines()[-1]))
    print()
    print(
        C.table(
            rss,
            [
                ("scene", "scene", ""),
                ("p", "p", ""),
                ("ndofs", "DOFs", "{:d}"),
                ("solution_mb", "U MB", "{:.1f}"),
                ("rss_after_imports_mb", "RSS after imports MB", "{:.0f}"),
                ("peak_rss_mb", "peak RSS MB", "{:.0f}"),
            ],
        )
    )
    return rss


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel on a tiny mesh before timing."""
    for scene in ("z", "xz"):
        for p in (0, 1):
            semi = build(scene, p, 3, 3, "numba")
            limit = make_limit(semi, "numba")
            U = np.full(semi.shape, 0.3)
            ssp_step(U, 1e-3, semi.rhs, limit, "ssprk3")
            if p > 0:
                make_venkat(semi, "numba")(U.copy())


def plot(rows: list[dict], path, quick: bool) -> None:
    plt = C.matplotlib_agg()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    colors = ["C0", "C1", "C2", "C3"]
    for ax, scene in zip(axes, ("z", "xz"), strict=True):
        for p in range(4):
            for backend, threads, style in (
                ("numba", 1, "-o"),
                ("numba", 2, ":^"),
                ("numpy", 1, "--s"),
            ):
                sel = [
                    r
                    for r in rows
                    if r["scene"] == scene
                    and r["p"] == p
                    and r["backend"] == backend
                    and r["threads"] == threads
                ]
                if not sel:
                    continue
                lab = f"p={p} {backend}" + (f" {threads}t" if backend == "numba" else "")
                ax.loglog(
                    [r["ndofs"] for r in sel],
                    [r["pid"] for r in sel],
                    style,
                    color=colors[p],
                    label=lab,
                    ms=4,
                    alpha=1.0 if threads == 1 else 0.6,
                )
        ax.axhline(TARGET_PID, color="k", lw=0.8, ls="-.", label="target 5e-8 s")
        ax.set_title(f"scene {scene}: PID of the RHS")
        ax.set_xlabel("degrees of freedom")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("PID = wall s / DOF / RHS")
    axes[1].legend(fontsize=6, ncol=3)
    fig.suptitle("dgseg DG throughput" + (" (quick)" if quick else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small meshes, a few seconds")
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument("--rss-probe", nargs=3, metavar=("SCENE", "P", "NDOFS"), help=argparse.SUPPRESS)
    ap.add_argument(
        "--rss-only",
        action="store_true",
        help="only (re)measure the peak RSS of the largest meshes into the existing JSON",
    )
    args = ap.parse_args(argv)
    if args.rss_probe:
        scene, p, nd = args.rss_probe
        print(json.dumps(rss_probe(scene, int(p), float(nd))))
        return 0

    if args.rss_only:
        path = C.RESULTS if args.outdir is None else __import__("pathlib").Path(args.outdir)
        path = path / "throughput.json"
        data = json.loads(path.read_text())
        data["peak_rss"] = measure_rss()
        path.write_text(json.dumps(data, indent=2) + "\n")
        print(f"updated {path}")
        return 0

    sizes = [2e3] if args.quick else [1e3, 1e4, 1e5, 1e6]
    orders = [0, 1, 2, 3]
    budget = 0.0 if args.quick else 0.3
    if args.quick:
        C.MIN_REPEATS = 1
    warm_up()
    rows = []
    for scene in ("z", "xz"):
        for p in orders:
            for nd in sizes:
                configs = [("numba", 1), ("numpy", 1)]
                if nd >= 1e4 and not args.quick:
                    configs.insert(1, ("numba", 2))
                for backend, threads in configs:
                    row = measure(scene, p, nd, backend, threads, budget if nd < 1e6 else 0.0)
                    rows.append(row)
    C.set_threads(1)
    cols = [
        ("scene", "scene", ""),
        ("p", "p", ""),
        ("ndofs", "DOFs", "{:d}"),
        ("backend", "backend", ""),
        ("threads", "thr", ""),
        ("pid", "PID rhs", "{:.2e}"),
        ("pid_cpu", "(cpu)", "{:.2e}"),
        ("pid_volume", "volume", "{:.2e}"),
        ("pid_faces", "faces", "{:.2e}"),
        ("pid_limiter", "limiter", "{:.2e}"),
        ("pid_venkat", "venkat", "{:.2e}"),
        ("pid_stage", "stage", "{:.2e}"),
        ("pid_step", "PID step", "{:.2e}"),
        ("pid_step_cpu", "(cpu)", "{:.2e}"),
    ]
    print(C.table(rows, cols))

    head = [r for r in rows if r["backend"] == "numba" and r["threads"] == 1]
    judged = [r for r in head if r["p"] >= 1 and r["ndofs"] >= 1e4]
    worst = max(judged, key=lambda r: r["pid"]) if judged else None
    speedups = []
    for r in head:
        ref = [
            q
            for q in rows
            if q["backend"] == "numpy"
            and (q["scene"], q["p"], q["ndofs"]) == (r["scene"], r["p"], r["ndofs"])
        ]
        two = [
            q
            for q in rows
            if q["backend"] == "numba"
            and q["threads"] == 2
            and (q["scene"], q["p"], q["ndofs"]) == (r["scene"], r["p"], r["ndofs"])
        ]
        speedups.append(
            {
                "scene": r["scene"],
                "p": r["p"],
                "ndofs": r["ndofs"],
                "rhs_vs_numpy": ref[0]["t_rhs"] / r["t_rhs"] if ref else None,
                "step_vs_numpy": ref[0]["t_step"] / r["t_step"] if ref else None,
                "step_2_threads_vs_1": r["t_step"] / two[0]["t_step"] if two else None,
            }
        )
    rss = [] if args.quick else measure_rss()
    worst_cpu = max(judged, key=lambda r: r["pid_cpu"]) if judged else None
    summary = {
        "target_pid": TARGET_PID,
        "worst_pid_p1_3_ge_1e4_dofs": worst["pid"] if worst else None,
        "worst_at": {k: worst[k] for k in ("scene", "p", "ndofs")} if worst else None,
        "worst_pid_cpu_p1_3_ge_1e4_dofs": worst_cpu["pid_cpu"] if worst_cpu else None,
        "meets_target": bool(worst is not None and worst["pid"] <= TARGET_PID),
        "load_average_end": list(__import__("os").getloadavg()),
    }
    print()
    if worst is None:
        print("headline: no mesh of >= 1e4 DOFs in this run (quick mode)")
    else:
        verdict = "meets" if summary["meets_target"] else "misses"
        print(
            "headline (numba, 1 thread): worst PID at p = 1..3 and >= 1e4 DOFs = "
            f"{worst['pid']:.2e} s wall, {worst_cpu['pid_cpu']:.2e} s cpu "
            f"({verdict} the 5e-8 s target)"
        )
    data = {
        "benchmark": "throughput",
        "description": "PID = wall seconds per DOF per RHS; parts per DOF per call",
        "quick": args.quick,
        **C.record(argv, threads=1),
        "settings": {"sizes": sizes, "orders": orders, "timing": "median of repeats"},
        "rows": rows,
        "speedups": speedups,
        "peak_rss": rss,
        "summary": summary,
    }
    path = C.write_json("throughput", data, args.outdir, args.quick)
    plot(rows, C.png_path("throughput", args.outdir, args.quick), args.quick)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
