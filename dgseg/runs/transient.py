"""``[time] mode = "transient"``: the time-dependent run of a ``kind = "dg"`` case.

The semidiscretisation of ``compose`` is advanced by ``dg.timestepping.integrate`` with the
callbacks of ``dg.callbacks`` around the loop (species-1 balance, saving, steady-state
detection, progress), and writes ``NAME.xdmf``, ``NAME.h5`` and ``NAME.json``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import h5py
import numpy as np

from .. import __version__, interrupt
from ..case import Case
from ..dg import column_stepper
from ..dg.adapt import Tree
from ..dg.adaptive_column import INDICATORS, AdaptiveColumn1D, marks_from_indicator
from ..dg.adaptive_section import INDICATORS_2D, AdaptiveSection2D, marks_from_indicator_2d
from ..dg.callbacks import (
    AdaptCallback,
    AdaptiveSaveCallback,
    BalanceCallback,
    ProgressCallback,
    SaveCallback,
    SteadyStateCallback,
    admissibility_check,
    balance_defect,
)
from ..dg.diffusion import diffusion_operator, explicit_rhs, integrate_imex
from ..dg.fields import initial_adapted, mass, output_mesh, phi_range, project_initial
from ..dg.section_stepper import integrate_section
from ..dg.sequencing import LevelSequence, step_ladder
from ..dg.timestepping import (
    AlignedLocalStep,
    Callback,
    SolverDiverged,
    State,
    integrate,
    step_factor,
)
from ..errors import CaseError
from ..io.outputs import Result, element_counts, new_summary, prepare_outdir, write_summary
from ..io.progress import Progress
from ..io.xdmf import XdmfSeriesWriter
from .adapt_stepping import Counts, check_stepping, integrate_adaptive
from .compose import build_semidiscretisation, initial_profile, make_limiter
from .exact import errors_against_exact

Array = np.ndarray


def output_aligned_step(dt_max: float, every: float) -> float:
    """The largest step <= dt_max that divides the output interval into whole steps.

    Landing on output times with one short step per interval would change dt every interval;
    with limiters the fixed point of the fully discrete scheme depends on dt, so each short
    step kicks a converging steady state (measured on figure 2(a), 80 x 30: the residual jumps
    from 5e-6 to 8e-4 and the 160 x 60 run never gets below 1.8e-3).  A constant step avoids
    that and makes a run's result independent of whether it writes outputs.
    """
    if not math.isfinite(dt_max):
        return every
    return every / math.ceil(every / dt_max * (1.0 - 1e-12))


def run_transient(
    case: Case,
    outdir: str | os.PathLike = "out",
    *,
    force: bool = False,
    quiet: bool = False,
    restart: bool = False,
    write: bool = True,
) -> Result:
    """Run a ``kind = "dg"`` case in time and write ``NAME.xdmf``, ``NAME.h5`` and ``NAME.json``.

    ``write = False`` runs in memory only (tests, refinement studies).  ``restart`` continues
    from the last saved step of an earlier run of the same case in ``outdir``.
    """
    outdir = Path(outdir)
    check_stepping(case)
    paths = prepare_outdir(case.name, outdir, force, restart) if write else {}
    semi = build_semidiscretisation(case)
    interrupt.check()  # set-up can take a while (tables, kernels): stop before the first write
    adaptive = isinstance(semi, AdaptiveColumn1D | AdaptiveSection2D)
    # the scheme's step (timestepping.STEP_FACTORS; 1 for ssprk3) times the user's fraction
    scale = case.solver.cfl * step_factor(case.solver.integrator, semi.tables.p)
    if isinstance(semi, AdaptiveSection2D):  # refined neighbours: what a wave crosses meanwhile
        semi.band = semi.band_for(scale, case.adapt.every)
    top = semi.levels if adaptive else 0
    ladder = None
    if adaptive and case.adapt.sequence:  # mesh sequencing (dg/sequencing.py): start coarse
        ladder = step_ladder(
            scale * semi.stable_dt(), case.output.every, top, case.adapt.sequence_start
        )
        semi.levels = case.adapt.sequence_start
    if adaptive:
        marks = adapt_marks(case)
        U0 = initial_adapted(semi, initial_profile(case), marks)
    else:
        U0 = project_initial(semi, initial_profile(case))
    t0 = 0.0
    summary = new_summary(case.to_dict(), status="running", dofs=semi.ndofs, dt=None)
    omesh = output_mesh(semi, case.output.subcells)
    callbacks: list[Callback] = []
    mass0 = mass(semi, U0)
    inflow_before = 0.0
    if write:
        if restart:
            writer = XdmfSeriesWriter(outdir, case.name, omesh.points, omesh.cells, restart=True)
            U0, t0, mass0, inflow_before, level = _restart_state(paths, writer, semi, top)
            _check_restart_level(paths, case, ladder, level)
        else:
            writer = XdmfSeriesWriter(
                outdir, case.name, omesh.points, omesh.cells, attrs={"dgseg": __version__}
            )

    step_size = None
    if case.solver.dt == "local":
        step_size = AlignedLocalStep(semi, scale, case.output.every)
        dt = step_size(U0, t0)
        step_size.interval_end = -math.inf  # the loop's first call starts the interval again
    elif ladder is not None:  # the finest level's step (the coarser ones: ``sequence``)
        dt = ladder[top]
    else:
        dt = output_aligned_step(scale * semi.stable_dt(), case.output.every)
    summary["dt"] = dt if math.isfinite(dt) else None
    steady_cb = SteadyStateCallback(semi, case.time.steady_tol)
    last_saved: dict[str, State] = {}

    def fill_summary(state: State, status: str) -> None:
        if adaptive and state.U.shape != semi.shape:  # a saved state on an earlier mesh
            semi.set_tree(last_saved["tree"])
        lo, hi = phi_range(semi, state.U)
        m = mass(semi, state.U)
        inflow = inflow_before + state.inflow_integral
        summary.update(
            status=status,
            wall_time=state.wall,
            steps=state.step,
            rhs_evaluations=state.rhs_evaluations,
            final_time=state.t,
            phi_min=lo,
            phi_max=hi,
            mass_initial=mass0,
            mass_final=m,
            boundary_inflow=inflow,
            mass_balance=balance_defect(mass0, m, inflow),
            steady=steady_cb.steady,
            steady_rate=steady_cb.rate if math.isfinite(steady_cb.rate) else None,
            saved_steps=len(writer.steps) if write else 0,
        )
        nel = semi.ndofs // semi.tables.nb
        if adaptive:
            summary.update(
                # (a compiled route counts the meshes between its returns too: adapt_cb)
                element_counts(
                    nel,
                    semi.tables.nb,
                    max(semi.elements_max, adapt_cb.dofs_max // semi.tables.nb),
                    adapt_cb.dofs_max,
                )
            )
        else:
            summary.update(element_counts(nel, semi.tables.nb))
        if sequence is not None:  # the levels started, their times and steps
            summary["sequence"] = [
                {"level": lv, "time": t, "dt": ladder[lv]} for lv, t in sequence.history
            ]
        if step_size is not None:  # solver.dt = "local": the range of steps taken
            summary.update(dt_min=step_size.dt_min, dt_max=step_size.dt_max)

    def on_save(state: State) -> None:
        # a snapshot: the State object itself keeps changing after this step
        last_saved["s"] = dataclasses.replace(state, U=state.U.copy())
        if adaptive:
            last_saved["tree"] = semi.tree
        fill_summary(state, "running")
        summary["mass_integral_at_save"] = {
            "time": state.t,
            "mass": mass(semi, state.U),
            "inflow": inflow_before + state.inflow_integral,
        }
        write_summary(paths["json"], summary)

    balance = BalanceCallback(semi, mass0, inflow_before)
    callbacks.append(balance)
    adapt_cb = None
    sequence = None
    if adaptive:  # steady test, then the level, then adaptation, then the save of the step
        if case.adapt.stepping == "python":  # (the compiled routes refuse a steady stop)
            callbacks.append(steady_cb)
        if case.adapt.stepping == "python":
            adapt_cb = AdaptCallback(semi, marks, case.adapt.every, dt)
            if ladder is not None:
                sequence = LevelSequence(
                    semi, top, ladder, case.adapt.sequence_tol, steady_cb, adapt_cb,
                    case.time.steady_tol,
                )  # fmt: skip
                sequence.set_level(semi.levels, t0)  # the start (or the restart's) level
                callbacks.append(sequence)
            callbacks.append(adapt_cb)
        else:  # the compiled loop adapts (runs/adapt_stepping.py); it counts the elements
            adapt_cb = Counts(semi)
        if write:
            callbacks.append(
                AdaptiveSaveCallback(
                    writer, semi, case.output.subcells, case.output.every, case.time.end, on_save
                )
            )
    else:
        if write:
            callbacks.append(SaveCallback(writer, omesh, case.output.every, case.time.end, on_save))
        callbacks.append(steady_cb)
    if not quiet:
        bound = "<=" if case.time.steady_tol > 0.0 else "~"  # a steady stop can come sooner
        callbacks.append(ProgressCallback(Progress(case.time.end, start=t0, bound=bound)))
    status = "completed"
    final: State | None = None
    admissible = admissibility_check(
        lambda U: U @ semi.tables.mean, case.solver.limiter, case.solver.cfl
    )
    try:
        if semi.D > 0.0:  # diffusion implicit, the rest explicit (dg/diffusion.py)
            op = diffusion_operator(semi, semi.D, semi.D_of_z)
            final = integrate_imex(
                U0, t0, case.time.end, dt, explicit_rhs(semi, op), op,
                make_limiter(case, semi), case.solver.integrator, callbacks, admissible,
                bounds=case.solver.limiter != "none",
            )  # fmt: skip
        elif adaptive and case.adapt.stepping != "python":
            final = integrate_adaptive(case, semi, U0, t0, dt, callbacks, admissible, adapt_cb)
        elif (stepper := column_stepper.stepper_for(semi, case.solver, step_size)) is not None:
            # the column's loop compiled, callbacks between chunks: the same steps and bits
            final = column_stepper.integrate(
                stepper, U0, t0, case.time.end, dt, callbacks, admissible,
                steady_tol=case.time.steady_tol, mass0=mass0, inflow_before=inflow_before,
                balance_tol=balance.tol, adapt_every=case.adapt.every if adaptive else 0,
                adapt_dt=dt,
            )  # fmt: skip
        elif case.solver.stepper == "compiled":  # the steps in numba (dg/section_stepper.py)
            final = integrate_section(
                semi, case.solver.limiter, U0, t0, case.time.end, dt, case.solver.integrator,
                callbacks, admissible, venkat_K=case.solver.venkat_K,
            )  # fmt: skip
        else:
            final = integrate(
                U0,
                t0,
                case.time.end,
                dt,
                semi.rhs,
                make_limiter(case, semi),
                case.solver.integrator,
                callbacks,
                admissible=admissible,
                step_size=step_size if sequence is None else sequence,
            )
    except SolverDiverged as e:
        status = "diverged"
        summary["message"] = str(e)
        raise
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except Exception as e:  # e.g. a full disk: say so in the JSON, keep what was saved
        if interrupt.pending() is not None:  # a library turned the stop into its own error
            status = "interrupted"
        else:
            status = "failed"
            summary["message"] = f"{type(e).__name__}: {e}"
        raise
    finally:
        st = final or last_saved.get("s")
        if st is not None and write:
            fill_summary(st, status)
            if status != "completed":
                summary["stopped_at"] = st.t
            try:
                write_summary(paths["json"], summary)
            except OSError:
                pass  # the disk may be full; the HDF5/XDMF files stay consistent
    if not write:
        fill_summary(final, status)
    if case.compare == "exact":
        summary.update(errors_against_exact(case, semi, final.U, final.t))
        if write:
            write_summary(paths["json"], summary)
    return Result(summary, paths, U=final.U, semi=semi, case=case)


def adapt_marks(case: Case):
    """``(semi, U) -> marks`` of the ``[adapt]`` table: the named indicator against the
    refine/coarsen thresholds (``dg.adaptive_column.marks_from_indicator``)."""
    a = case.adapt
    if case.scene == "xz" and case.time.mode == "transient":  # the quadtree: face neighbours
        # (the steady mode's x-march adapts a binary tree in psi, as the column does)
        ind2 = INDICATORS_2D[a.indicator]
        return lambda semi, U: marks_from_indicator_2d(semi, ind2(semi, U), a.refine, a.coarsen)
    indicator = INDICATORS[a.indicator]
    return lambda semi, U: marks_from_indicator(indicator(semi, U), a.refine, a.coarsen)


def _restart_state(
    paths, writer: XdmfSeriesWriter, semi, top: int
) -> tuple[Array, float, float, float, int | None]:
    """Coefficients and time of the last saved step of an earlier run, its mass record and the
    largest level its tree was allowed (``tree_max_level``; None before that was stored, or on
    a uniform mesh).  ``top``: the case's ``mesh.levels``."""
    if not writer.steps:
        raise CaseError("--restart", str(paths["h5"]), "holds no saved step")
    last = len(writer.steps) - 1
    with h5py.File(paths["h5"], "r") as f:
        raw = f[f"raw/{last:06d}"]
        U = raw["coefficients"][()]
        adapted = "tree_level" in raw
        level = int(raw["tree_max_level"][()]) if "tree_max_level" in raw else None
        if isinstance(semi, AdaptiveColumn1D | AdaptiveSection2D) != adapted:
            had = "with" if adapted else "without"
            raise CaseError("--restart", str(paths["h5"]), f"was written {had} mesh.levels > 0")
        if adapted:
            tree = Tree.from_arrays({k: raw[k][()] for k in Tree.ARRAYS})
            n0 = (semi.nz,) if isinstance(semi, AdaptiveColumn1D) else semi.n0
            if tree.n0 != n0 or tree.level.max() > top or (level or 0) > top:
                raise CaseError(
                    "--restart", str(paths["h5"]), "was written for another mesh.nz or levels"
                )
            semi.set_tree(tree)
            if level is not None:
                semi.levels = level
    if U.shape != semi.shape:
        raise CaseError(
            "--restart", str(paths["h5"]), f"was written for another mesh/order {U.shape}"
        )
    try:
        info = json.loads(paths["json"].read_text())
        rec = info["mass_integral_at_save"]
        mass0, inflow = info["mass_initial"], rec["inflow"]
    except (OSError, KeyError, ValueError):
        mass0, inflow = mass(semi, U), 0.0
    return U, writer.steps[-1][0], mass0, inflow, level


def _check_restart_level(paths, case: Case, ladder: dict | None, level: int | None) -> None:
    """A restart continues on the level its step was saved at: one of the sequence's levels
    (``adapt.sequence``), or ``mesh.levels`` without sequencing."""
    if level is None:
        return
    if ladder is not None and level not in ladder:
        why = f"was saved at level {level}, not in adapt.sequence_start..mesh.levels"
        raise CaseError("--restart", str(paths["h5"]), why)
    if ladder is None and level != case.mesh.get("levels", 0):
        why = f"was saved at level {level} of a sequenced run: set adapt.sequence = true"
        raise CaseError("--restart", str(paths["h5"]), why)
