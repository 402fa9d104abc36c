"""The steady mode's adapted psi march against uniform psi meshes and the FV peer.

    python benchmarks/adaptive_march.py [--quick] [--no-peer]

The problem is figure 2(a) on the short section of ``dgseg.problems.SECTION`` (homogeneous
inflow, simple shear alpha = 0, length 1.4, p = 1, the smooth limiter; the x-z problem of
``benchmarks/work_precision.py``), marched in x (``[time] mode = "steady"``):

* ``adaptive``: ``levels = 0..6`` on a base of 10 equal psi elements (``[adapt]`` defaults),
  ``dgseg.runs.steady.march_x_adaptive``;
* ``uniform``: the fixed march (``march_x``) on 10 * 2^L equal psi elements (the finest h of
  level L), and ``graded`` (the default psi mesh of the steady mode) on as many rows.

The error is the L1 error of the march itself against the exact steady state (TBT14 section
3.1.3), ``dgseg.problems.l1_error_march``: the psi columns at the stations (the 60 Gauss points
in x of a 20-element x mesh), before any projection onto an output mesh.  The cost is the CPU
time of the march (``time.process_time``, one thread), medians of alternating repeats.  The
peer (``benchmarks/peer/pyclaw_peer.py``, PyClaw, second-order FV, time stepping from the fill
to the steady state) runs in the same process on uniform grids, with the pointwise L1 error of
its cell values (``error_pointwise`` of ``work_precision.py``).

Writes ``benchmarks/results/adaptive_march.json`` and ``adaptive_march.png`` (work-precision).
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)
import numpy as np

import dgseg
from dgseg.problems import _station, l1_error_march, section_case, section_march

BASE = 10  # psi elements of the base mesh (and of the uniform mesh at level 0)
NX = 20  # x elements whose Gauss points are the stations


def measure(levels: int, repeats: int, graded_max: int) -> dict:
    """One level: adaptive, uniform and graded marches, alternating, medians of CPU times."""
    runs: dict[str, list] = {"adaptive": [], "uniform": [], "graded": []}
    for _ in range(repeats):
        runs["adaptive"].append(section_march(levels, nx=NX, nz=BASE, alpha=0.0))
        runs["uniform"].append(section_march(None, nx=NX, nz=BASE, alpha=0.0, refine=2**levels))
        if levels <= graded_max:
            runs["graded"].append(
                section_march(None, nx=NX, nz=BASE, alpha=0.0, refine=2**levels, psi_mesh="graded")
            )
    row: dict = {"levels": levels, "finest_elements": BASE * 2**levels}
    for name, rs in runs.items():
        if not rs:
            row[name] = None
            continue
        m, err, _ = rs[-1]
        entry = {
            "l1_error": err,
            "cpu": statistics.median(r[2] for r in rs),
            "steps": m.steps,
            "flux_balance": abs(m.flux_out - m.flux_in) / m.flux_in,
        }
        if name == "adaptive":
            entry |= {
                "elements_final": m.march.n,
                "elements_max": m.elements_max,
                "dofs_max": m.dofs_max,
                "level_max": int(max(t.level.max() for t in m.trees)),
            }
        else:
            entry |= {"elements": m.march.n, "dofs": m.march.ndofs}
        row[name] = entry
    return row


def peer_rows(meshes: list[tuple[int, int]]) -> list[dict]:
    """The PyClaw peer on uniform grids (``work_precision.run_xz_peer``)."""
    import work_precision

    out = []
    for nx, nz in meshes:
        r = work_precision.run_xz_peer(nx, nz)
        out.append({k: r[k] for k in ("nx", "nz", "cpu", "wall", "error", "error_pointwise")})
        out[-1]["steady"] = r["steady"]
        print(f"peer {nx} x {nz}: L1 {r['error_pointwise']:.2e}, {r['cpu']:.2f} s", flush=True)
    return out


#: lower thresholds of the jump indicator for the Bagnold section, whose field is mostly smooth
TIGHT = {"adapt.refine": 0.002, "adapt.coarsen": 0.0005}
#: the column's thresholds (the [adapt] defaults), given explicitly: with a psi-dependent S the
#: march's own defaults are TIGHT (``steady.march_thresholds``)
COLUMN = {"adapt.refine": 0.02, "adapt.coarsen": 0.005}


def bagnold_rows(top: int) -> dict:
    """Figure 2(e) parameters (Bagnold velocity and shear rate, M = 0.1, length 4, homogeneous
    inflow; no exact solution): the adapted march on 15 equal psi elements (the column's
    thresholds :data:`COLUMN`, and :data:`TIGHT`, the march's defaults here) against the
    uniform and graded marches of the same finest h,
    all measured against a reference march (uniform psi mesh of 15 * 64 elements, as in
    ``tests/test_bagnold.py``) at the same stations."""
    from dgseg.runs.compose import build_semidiscretisation
    from dgseg.runs.steady import march_x, march_x_adaptive, station_values, x_quadrature

    case = section_case(
        flow__velocity="bagnold",
        flow__shear_rate="bagnold",
        flow__M=0.1,
        flow__S=None,
        flow__alpha=None,
        mesh__length=4.0,
        mesh__nx=40,
        mesh__nz=15,
        time__mode="steady",
        adapt__every=2,
    )
    semi = build_semidiscretisation(case)
    _, _, xs = x_quadrature(semi, 3)
    ref = march_x(case, semi, xs, psi_mesh="uniform", refine=64)

    class Reference:
        def phi(self, x, psi):
            k = int(np.argmin(np.abs(ref.x - np.ravel(x)[0])))
            return station_values(_station(ref, k), psi)[0]

    rows = []
    for L in range(top + 1):
        c = case.replace({"mesh.levels": L})
        row: dict = {"levels": L, "finest_elements": 15 * 2**L}
        for name in ("adaptive", "adaptive_tight", "uniform", "graded"):
            c0 = time.process_time()
            if name == "adaptive":
                m = march_x_adaptive(c.replace(COLUMN), semi, xs, levels=L)
            elif name == "adaptive_tight":  # thresholds 10x lower (TIGHT)
                m = march_x_adaptive(c.replace(TIGHT), semi, xs, levels=L)
            else:
                m = march_x(c, semi, xs, psi_mesh=name, refine=2**L)
            cpu = time.process_time() - c0
            row[name] = {
                "l1_difference": l1_error_march(c, m, solution=Reference()),
                "cpu": cpu,
                "steps": m.steps,
                "elements": m.march.n,
                "elements_max": m.elements_max or m.march.n,
            }
        rows.append(row)
        print(
            f"bagnold L = {L}: "
            + ", ".join(f"{k} {row[k]['l1_difference']:.2e}" for k in ("adaptive", "uniform")),
            flush=True,
        )
    return {"reference_elements": ref.march.n, "rows": rows}


def whole_run(levels: int) -> float:
    """CPU seconds of the whole ``dgseg.run`` of the adapted steady mode (march, projection onto
    the case's NX x BASE output mesh, summary; not written)."""
    case = section_case(
        mesh__nx=NX, mesh__nz=BASE, time__mode="steady", mesh__levels=levels, adapt__every=2
    )
    c0 = time.process_time()
    dgseg.run(case, write=False, quiet=True)
    return time.process_time() - c0


def against_peer(rows: list[dict], peer: list[dict]) -> list[dict]:
    """For every peer grid: the cheapest adapted march at least as accurate, and the ratios of
    CPU times (peer over march, and peer over the whole run of :func:`whole_run`)."""
    out = []
    for pr in peer:
        ok = [r for r in rows if r["adaptive"]["l1_error"] <= pr["error_pointwise"]]
        if not ok:
            out.append({"peer": f"{pr['nx']}x{pr['nz']}", "levels": None})
            continue
        best = min(ok, key=lambda r: r["adaptive"]["cpu"])
        run_cpu = statistics.median(whole_run(best["levels"]) for _ in range(3))
        out.append(
            {
                "peer": f"{pr['nx']}x{pr['nz']}",
                "peer_l1": pr["error_pointwise"],
                "peer_cpu": pr["cpu"],
                "levels": best["levels"],
                "march_l1": best["adaptive"]["l1_error"],
                "march_cpu": best["adaptive"]["cpu"],
                "speedup": pr["cpu"] / best["adaptive"]["cpu"],
                "run_cpu": run_cpu,
                "speedup_run": pr["cpu"] / run_cpu,
            }
        )
    return out


def plot(data: dict, path) -> None:
    """Work-precision: L1 error against CPU time, the marches per level and the peer."""
    plt = _common.matplotlib_agg()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for name, style in (("adaptive", "o-"), ("uniform", "s--"), ("graded", "^:")):
        pts = [(r[name]["cpu"], r[name]["l1_error"]) for r in data["rows"] if r[name]]
        if pts:
            ax.loglog(*zip(*pts, strict=True), style, label=f"march, {name} psi mesh")
    if data["peer"]:
        pts = [(r["cpu"], r["error_pointwise"]) for r in data["peer"]]
        ax.loglog(*zip(*pts, strict=True), "kx-", label="PyClaw peer, time stepping")
    ax.set_xlabel("CPU time, one thread [s]")
    ax.set_ylabel("L1 error against the exact steady state")
    ax.set_title("figure 2(a) section, steady state, p = 1")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="levels 0..2, one repeat, no peer")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--levels", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--outdir", default=None)
    ap.add_argument("--plot-only", action="store_true", help="redraw the PNG from the JSON")
    args = ap.parse_args()
    if args.plot_only:
        import json

        src = _common.RESULTS if args.outdir is None else args.outdir
        name = f"adaptive_march{'_quick' if args.quick else ''}"
        data = json.loads((pathlib.Path(src) / f"{name}.json").read_text())
        plot(data, _common.png_path("adaptive_march", args.outdir, args.quick))
        return
    top = 2 if args.quick else args.levels
    repeats = 1 if args.quick else args.repeats
    section_march(1, nx=NX, nz=BASE, alpha=0.0)  # compile the kernels outside the timings
    rows = []
    for L in range(top + 1):
        rows.append(measure(L, repeats, graded_max=5))
        a, u = rows[-1]["adaptive"], rows[-1]["uniform"]
        print(
            f"L = {L}: adaptive L1 {a['l1_error']:.3e} {a['cpu']:.3f} s "
            f"({a['elements_final']}/{a['elements_max']} el.) | uniform {BASE * 2**L}: "
            f"L1 {u['l1_error']:.3e} {u['cpu']:.3f} s",
            flush=True,
        )
    bagnold = bagnold_rows(1 if args.quick else 5)
    peer = [] if (args.quick or args.no_peer) else peer_rows([(80, 40), (160, 80), (320, 160)])
    data = {
        "benchmark": "adaptive_march",
        "description": __doc__,
        "quick": args.quick,
        **_common.record(),
        "base_elements": BASE,
        "stations": 3 * NX,
        "rows": rows,
        "bagnold": bagnold,
        "peer": peer,
        "against_peer": against_peer(rows, peer) if peer else [],
    }
    cols = [
        ("levels", "L", "{}"),
        ("a_l1", "adaptive L1", "{:.2e}"),
        ("a_cpu", "CPU s", "{:.3f}"),
        ("a_el", "elements (max)", "{}"),
        ("u_n", "uniform n", "{}"),
        ("u_l1", "uniform L1", "{:.2e}"),
        ("u_cpu", "CPU s", "{:.3f}"),
    ]
    flat = [
        {
            "levels": r["levels"],
            "a_l1": r["adaptive"]["l1_error"],
            "a_cpu": r["adaptive"]["cpu"],
            "a_el": f"{r['adaptive']['elements_final']} ({r['adaptive']['elements_max']})",
            "u_n": r["uniform"]["elements"],
            "u_l1": r["uniform"]["l1_error"],
            "u_cpu": r["uniform"]["cpu"],
        }
        for r in rows
    ]
    print(_common.table(flat, cols))
    for c in data["against_peer"]:
        print(c)
    png = _common.png_path("adaptive_march", args.outdir, args.quick)
    plot(data, png)
    print(_common.write_json("adaptive_march", data, args.outdir, args.quick), png)


if __name__ == "__main__":
    main()
