"""The adaptive column against uniform meshes: L1 error, wall time and elements per level.

    python benchmarks/adaptive_column.py [--quick]

The problem is the shipped case ``cases/column-graded-adaptive.toml`` (figure 2(c) mixture,
species 1 on top: two shocks and a fan, to t = 1; oracle ``dgseg.exact.column_solution``):
``levels = 0..5`` on its 20 coarse elements beside uniform meshes of 20 * 2^L elements (the
finest h of level L).  Wall times are medians of repeats in the same run (the in-loop
``wall_time`` of the JSON summary).

It also measures what local time stepping could gain here (``docs/numerics.md``, "Adaptive
meshes"): the ideal speed-up of steps taken per element at its own stable step over steps at
the smallest element's, ``sum N / sum_j 2^(l_j - L)`` over the steps of the level-5 run, and
the cost of a time step against the element count (uniform meshes, medians of repeated 200-step
runs), of a step on the adapted mesh and of one adaptation.

Writes ``benchmarks/results/adaptive_column.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)
import numpy as np

import dgseg
from dgseg.dg.adapt import adapt_solution
from dgseg.dg.callbacks import AdaptCallback
from dgseg.dg.fields import initial_adapted, project_initial
from dgseg.dg.timestepping import Callback, integrate
from dgseg.runs.compose import build_semidiscretisation, initial_profile, make_limiter
from dgseg.runs.transient import adapt_marks, output_aligned_step

CASE = _common.ROOT / "cases" / "column-graded-adaptive.toml"


def run(case: dgseg.Case, repeats: int) -> dict:
    """Median in-loop wall time of ``repeats`` runs, and the summary of the last."""
    walls = []
    for _ in range(repeats):
        res = dgseg.run(case, write=False, quiet=True)
        walls.append(res.summary["wall_time"])
    s = res.summary
    return {
        "l1_error": s["l1_error"],
        "wall_time": statistics.median(walls),
        "steps": s["steps"],
        "elements_final": s["elements_final"],
        "elements_max": s["elements_max"],
        "dofs_max": s["dofs_max"],
        "mass_balance": s["mass_balance"],
    }


class _Levels(Callback):
    def __init__(self, semi):
        self.semi = semi
        self.n = 0.0
        self.work = 0.0

    def after_step(self, state, U_old):
        lv = self.semi.tree.level
        self.n += lv.size
        self.work += float(np.sum(2.0 ** (lv - self.semi.levels)))
        return False


def ideal_lts_gain(case: dgseg.Case) -> float:
    """``sum N / sum_j 2^(l_j - L)`` over the steps of an adaptive run (module docstring)."""
    semi = build_semidiscretisation(case)
    marks = adapt_marks(case)
    U0 = initial_adapted(semi, initial_profile(case), marks)
    dt = output_aligned_step(case.solver.cfl * semi.stable_dt(), case.output.every)
    lv = _Levels(semi)
    cbs = [AdaptCallback(semi, marks, case.adapt.every, dt), lv]
    integrate(U0, 0.0, case.time.end, dt, semi.rhs, make_limiter(case, semi), "ssprk3", cbs)
    return lv.n / lv.work


def step_cost(case: dgseg.Case, nsteps: int = 200) -> float:
    """Median seconds of one time step (no adaptation) on the case's mesh: the uniform mesh,
    or for levels > 0 the mesh refined for the initial data."""
    semi = build_semidiscretisation(case)
    if case.mesh.get("levels", 0):
        U0 = initial_adapted(semi, initial_profile(case), adapt_marks(case))
    else:
        U0 = project_initial(semi, initial_profile(case))
    dt = case.solver.cfl * semi.stable_dt()
    lim = make_limiter(case, semi)

    def steps():
        integrate(U0, 0.0, nsteps * dt, dt, semi.rhs, lim, case.solver.integrator)

    return _common.median_time(steps, min_repeats=5, budget=1.0) / nsteps


def adaptation_cost(case: dgseg.Case) -> tuple[float, int]:
    """Median seconds of one adaptation (indicator, marks, new tree, transfer, new tables) on
    the final mesh of the case, and that mesh's element count."""
    res = dgseg.run(case, write=False, quiet=True)
    semi, U = res.semi, res.U
    marks = adapt_marks(case)
    tree = semi.tree

    def once():
        new, _ = adapt_solution(tree, marks(semi, U), U, semi.tables, semi.levels, True)
        semi.set_tree(new)
        semi.set_tree(tree)

    return _common.median_time(once, min_repeats=20, budget=1.0), int(tree.n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="levels 0..2, one repeat")
    args = ap.parse_args()
    # the adaptation in Python (the route these tables describe), whatever the case chooses
    base = dgseg.Case.from_toml(CASE).replace({"adapt.stepping": "python"})
    nz = base.mesh.nz
    top = 2 if args.quick else 5
    repeats = 1 if args.quick else 3
    dgseg.run(base.replace({"time.end": 0.05}), write=False, quiet=True)  # compile
    rows = []
    for L in range(top + 1):
        ada = run(base.replace({"mesh.levels": L}), repeats)
        uni = run(base.replace({"mesh.levels": 0, "mesh.nz": nz * 2**L}), repeats)
        rows.append({"levels": L, "adaptive": ada, "uniform": uni, "uniform_nz": nz * 2**L})
        print(
            f"L = {L}: adaptive L1 {ada['l1_error']:.3e} in {ada['wall_time']:.3f} s "
            f"({ada['elements_final']} elements, max {ada['elements_max']}); uniform nz = "
            f"{nz * 2**L}: L1 {uni['l1_error']:.3e} in {uni['wall_time']:.3f} s",
            flush=True,
        )
    gain = ideal_lts_gain(base.replace({"mesh.levels": top}))
    nzs = [nz * 2**L for L in range(top + 1)]
    per_step = [step_cost(base.replace({"mesh.levels": 0, "mesh.nz": n})) for n in nzs]
    adaptive_step = step_cost(base.replace({"mesh.levels": top}))
    adapt_s, adapt_n = adaptation_cost(base.replace({"mesh.levels": top}))
    print(f"ideal local-time-stepping gain at L = {top}: {gain:.2f}")
    print("uniform step cost (us):", ", ".join(f"{1e6 * c:.0f}" for c in per_step))
    print(
        f"adaptive step (L = {top}, initial mesh): {1e6 * adaptive_step:.0f} us; one "
        f"adaptation on {adapt_n} elements: {1e6 * adapt_s:.0f} us"
    )
    out = {
        "case": str(CASE.relative_to(_common.ROOT)),
        "coarse_nz": nz,
        "rows": rows,
        "ideal_lts_gain": gain,
        "lts_levels": top,
        "step_nz": nzs,
        "uniform_step_seconds": per_step,
        "adaptive_step_seconds": adaptive_step,
        "adaptation_seconds": adapt_s,
        "adaptation_elements": adapt_n,
        **_common.record(),
    }
    name = "adaptive_column_quick.json" if args.quick else "adaptive_column.json"
    path = _common.RESULTS / name
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path.relative_to(_common.ROOT)}")


if __name__ == "__main__":
    main()
