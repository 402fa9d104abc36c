"""Figure 2(e-h) of TBT14 (Bagnold shear rate) and the two routes to a steady state.

For each shipped case (default: figure 2(e) and 2(g), 160 x 60; ``--cases`` adds 2(a)):

1. the time-dependent run (``dgseg.run``), unless its outputs exist in ``--outdir``;
2. PNGs of transient and last snapshots (``dgseg.figures.plot_case``, copied to ``--figdir``);
3. the steady mode (x-march on the graded, mapped and uniform psi meshes), its wall time, and the L1
   difference ``int |phi_transient - phi_steady| dx dz`` against the last transient step;
4. the time at which the transient run became steady, judged from its saved steps (the first
   save whose save-to-save mean |d phi/dt| is below the case's steady_tol; docs/steady.md
   explains why the per-step test of ``dgseg.run`` may not fire when outputs are frequent).

Everything measured goes to ``OUTDIR/fig2_bagnold.json``.  Heavy: the transient 160 x 60 runs
take minutes each (one at a time)::

    python benchmarks/fig2_bagnold.py --outdir benchmarks/results/fig2 --figdir docs/figures
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import _common as C  # noqa: I001  (puts this checkout first on sys.path)
import h5py
import numpy as np

import dgseg
from dgseg.dg.fields import evaluate
from dgseg.figures import plot_case
from dgseg.io.outputs import output_paths
from dgseg.runs.compose import build_semidiscretisation
from dgseg.runs.steady import run_steady

ROOT = Path(__file__).resolve().parents[1]
PANELS = {
    "fig2a-homogeneous-simple-shear": (["(a)", "(b)"], [1.0]),
    "fig2e-homogeneous-bagnold": (["(e)", "(f)"], [4.0]),
    "fig2g-graded-bagnold": (["(g)", "(h)"], [4.0]),
}


def l1_difference(semi, U, res, n: int = 8) -> float:
    """``int |phi_U - phi_res| dx dz`` with n x n midpoints per element."""
    s = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(
        (semi.x0[:, None] + semi.hx * s).ravel(), (semi.z0[:, None] + semi.hz * s).ravel()
    )
    a = evaluate(semi, U, X, Z)
    return float(np.abs(a - res.phi_at_points(X, Z)).mean() * semi.length)


def steady_time(case, outdir: Path) -> dict:
    """First saved time whose save-to-save mean |d(cell mean)/dt| is below steady_tol."""
    semi = build_semidiscretisation(case)
    h5 = output_paths(case.name, outdir)["h5"]
    with h5py.File(h5, "r") as f:
        t = f["time"][()]
        means = [f[f"raw/{i:06d}/coefficients"][()] @ semi.tables.mean for i in range(t.size)]
    rates = [
        float(np.abs(b - a).mean() / (tb - ta))
        for a, b, ta, tb in zip(means[:-1], means[1:], t[:-1], t[1:], strict=True)
    ]
    tol = case.time.steady_tol or 1e-8
    hit = [float(t[i + 1]) for i, r in enumerate(rates) if r < tol]
    return {
        "t_steady_saves": hit[0] if hit else None,
        "save_rates": rates,
        "save_times": t.tolist(),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--outdir", default="benchmarks/results/fig2")
    ap.add_argument("--figdir", default=None, help="where the PNGs go (default: OUTDIR)")
    ap.add_argument(
        "--cases", nargs="*", default=["fig2e-homogeneous-bagnold", "fig2g-graded-bagnold"]
    )
    ap.add_argument("--rerun", action="store_true", help="redo the transient runs")
    ap.add_argument(
        "--json",
        default=None,
        help="where the measurements go (default OUTDIR/fig2_bagnold.json)",
    )
    args = ap.parse_args(argv)
    outdir = Path(args.outdir)
    figdir = Path(args.figdir) if args.figdir else outdir
    report: dict = C.record(argv)
    json_path = Path(args.json) if args.json else outdir / "fig2_bagnold.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    for name in args.cases:
        case = dgseg.Case.from_toml(ROOT / "cases" / f"{name}.toml")
        paths = output_paths(case.name, outdir)
        if args.rerun or not paths["json"].exists():
            print(f"{name}: time-dependent run", flush=True)
            dgseg.run(case, outdir, force=True, quiet=False)
        summary = json.loads(paths["json"].read_text())
        _, times = PANELS.get(name, ([], []))
        drawn = plot_case(case.replace({"plot.times": times}), outdir)
        pngs = []
        for d in drawn:
            target = figdir / Path(d["path"]).name
            if target != Path(d["path"]):
                figdir.mkdir(parents=True, exist_ok=True)
                target.write_bytes(Path(d["path"]).read_bytes())
            pngs.append(target)
        semi = build_semidiscretisation(case)
        with h5py.File(paths["h5"], "r") as f:
            U_last = f[f"raw/{f['time'].shape[0] - 1:06d}/coefficients"][()]
        entry = {
            "transient": {
                k: summary.get(k)
                for k in (
                    "status",
                    "wall_time",
                    "steps",
                    "rhs_evaluations",
                    "final_time",
                    "steady",
                    "steady_rate",
                    "mass_balance",
                    "phi_min",
                    "phi_max",
                )
            },
            "pngs": [str(p) for p in pngs],
        }
        entry["transient"].update(steady_time(case, outdir))
        for mesh in ("graded", "mapped", "uniform"):
            t0 = time.perf_counter()
            res = run_steady(case, write=False, quiet=True, psi_mesh=mesh)
            wall = time.perf_counter() - t0
            entry[f"steady_{mesh}"] = {
                "wall_time": wall,
                "steps": res.summary["steps"],
                "dx": res.summary["dx"],
                "l1_difference_to_transient": l1_difference(semi, U_last, res),
                "residual_2d": res.summary["residual_2d"],
            }
            print(f"{name}: steady ({mesh}) {entry[f'steady_{mesh}']}", flush=True)
        report[name] = entry
        report.update(C.record(argv))  # the date and wall time when this file was last written
        json_path.write_text(json.dumps(report, indent=2))
    print(
        json.dumps(
            {
                k: {kk: vv for kk, vv in v.items() if kk != "transient"}
                for k, v in report.items()
                if k in args.cases
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
