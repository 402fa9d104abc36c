"""Callbacks of the time loop (``timestepping.integrate``), as in Trixi.jl: saving, the
species-1 balance, steady-state detection, stations of the x-march, progress, mesh adaptation;
and the admissibility check that stops a diverging run.

Each one sees the state after every step and may stop the run; apart from
:class:`AdaptCallback` (which moves the solution to the adapted mesh, conservatively) none of
them changes the solution, so a run gives the same numbers with or without them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from .. import interrupt
from .fields import OutputMesh, domain_measure, mass, output_mesh
from .timestepping import Callback, SolverDiverged, State

Array = np.ndarray

DIVERGED_HINT = "the time step is above the stable limit, reduce solver.cfl to 1 or below"


#: A mean beyond [0, 1] by less than this is an accumulated round-off drift: a step above the
#: stable limit overshoots by a fraction of the jump it crosses (1e-3 and more).
ROUNDOFF_EXCESS = 1e-6


def admissibility_check(
    means: Callable[[Array], Array], limiter: str, cfl: float = 1.0
) -> Callable[[Array], str]:
    """Divergence test after every step: NaN/Inf anywhere, or a cell mean far outside [0, 1].

    ``means(U)`` gives the cell means.  With a bounds limiter the means stay in [0, 1] below
    the stable CFL (Zhang & Shu 2010); the limiter clips means that leave it, which
    :class:`BalanceCallback` then sees as lost mass.  Without a limiter, means beyond [-1, 2]
    can only come from an unstable step.  A small excess (below ``ROUNDOFF_EXCESS``) is called
    a round-off drift of the limiter only at ``cfl <= 1``: above the stable limit an unstable
    step starts as small as that too (the stability matrix: 2e-7 at step 5 at cfl 1.5).
    """
    lo_ok, hi_ok = (-1.0, 2.0) if limiter == "none" else (-1e-10, 1.0 + 1e-10)
    others = " or ".join(f"'{k}'" for k in ("venkat", "bounds") if k != limiter)

    def check(U: Array) -> str:
        if not np.all(np.isfinite(U)):
            return "the solution is not finite (NaN/Inf): reduce solver.cfl to 1 or below"
        m = means(U)
        lo, hi = float(m.min()), float(m.max())
        if lo < lo_ok or hi > hi_ok:
            excess = max(-lo, hi - 1.0)
            if excess < ROUNDOFF_EXCESS and cfl <= 1.0:  # an unstable step overshoots by more
                return (
                    f"a cell mean left [0, 1] by {excess:.2g} (min {lo!r}, max {hi!r}): a "
                    f"round-off drift of the limiter {limiter!r} over many steps, not the time "
                    f"step; run with solver.limiter = {others}"
                )
            return f"a cell mean left [0, 1] (min {lo:.3g}, max {hi:.3g}): {DIVERGED_HINT}"
        return ""

    return check


def balance_defect(mass0: float, mass: float, inflow: float) -> float:
    """Relative defect of the species-1 balance ``mass(t) - mass(0) = int inflow dt``."""
    scale = max(abs(mass0), abs(mass), abs(inflow), 1e-300)
    return abs(mass - mass0 - inflow) / scale


class BalanceCallback(Callback):
    """Stop the run when the species-1 balance opens: mass(t) - mass(0) != int inflow dt.

    The scheme conserves to round-off (about 1e-15 per step), so a relative defect above
    ``tol`` (1e-8) means a limiter had to clip a cell mean, i.e. the step was unstable.
    """

    def __init__(self, semi, mass0: float, inflow_before: float, tol: float = 1e-8):
        self.semi = semi
        self.mass0 = mass0
        self.inflow_before = inflow_before
        self.tol = tol

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        m = mass(self.semi, state.U)
        inflow = self.inflow_before + state.inflow_integral
        defect = balance_defect(self.mass0, m, inflow)
        if defect > self.tol:
            state.stop_reason = "diverged"
            raise SolverDiverged(
                f"at t = {state.t:.6g} (step {state.step}): the species-1 balance is off by "
                f"{defect:.2e} (relative): {DIVERGED_HINT}"
            )
        return False


class SeriesWriter(Protocol):
    """What :class:`SaveCallback` needs of a writer (``dgseg.io.xdmf.XdmfSeriesWriter``)."""

    steps: list

    def write_step(self, t: float, point_data: dict, raw: dict | None = None) -> None: ...


class SaveCallback(Callback):
    """Write the state every ``every`` time units (and at the end) through ``writer``."""

    def __init__(
        self,
        writer: SeriesWriter,
        omesh: OutputMesh,
        every: float,
        t_end: float,
        on_save: Callable[[State], Any],
    ):
        self.t_end = t_end
        self.writer = writer
        self.omesh = omesh
        self.every = every
        self.on_save = on_save
        self.last_saved = -math.inf

    def _save(self, state: State) -> None:
        # the step and its record for the JSON together: an interrupt cannot fall in between
        with interrupt.deferred():
            self.writer.write_step(
                state.t, {"phi": self.omesh.values(state.U)}, {"coefficients": state.U}
            )
            self.last_saved = state.t
            self.on_save(state)

    def initialize(self, state: State) -> None:  # noqa: D102
        if not self.writer.steps or self.writer.steps[-1][0] < state.t:
            self._save(state)
        else:
            self.last_saved = state.t
        self.next_output = self.last_saved + self.every

    def next_time(self, state: State) -> float:  # noqa: D102
        return self.next_output

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        if state.t >= self.next_output * (1.0 - 1e-13):
            self._save(state)
            n = math.floor(state.t / self.every + 1e-9) + 1
            self.next_output = n * self.every
        return False

    def finalize(self, state: State) -> None:
        """Save the final state of a run that ended normally (at t_end, or steady).

        A diverged state is not saved, nor one reached when an interrupt arrived (its U and t
        may come from different steps): the saved steps are all complete and consistent.
        """
        ended = state.stop_reason in ("steady", "callback") or state.t >= self.t_end * (1.0 - 1e-14)
        if ended and state.stop_reason != "diverged" and state.t > self.last_saved:
            self._save(state)


class SteadyStateCallback(Callback):
    """Stop when the domain-mean |d phi/dt| of the cell means falls below ``tol``."""

    def __init__(self, semi, tol: float):
        self.semi = semi
        self.tol = tol
        self.rate = math.inf
        self.steady = False

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        t = self.semi.tables
        if np.ndim(self.semi.cell_measure):  # an adapted mesh: a measure per element
            dm = (np.abs((state.U - U_old) @ t.mean) * self.semi.cell_measure).sum()
        else:
            dm = np.abs((state.U - U_old) @ t.mean).sum() * self.semi.cell_measure
        self.rate = float(dm / (domain_measure(self.semi) * state.dt))
        if self.tol > 0.0 and self.rate < self.tol:
            self.steady = True
            state.stop_reason = "steady"
            return True
        return False


class StationsCallback(Callback):
    """Make the loop land on the given times (x stations of the march) and keep the state there."""

    def __init__(self, xs: Array) -> None:
        self.xs = np.asarray(xs, dtype=float)
        self.i = 0
        self.states: list[Array] = []

    def next_time(self, state: State) -> float:  # noqa: D102
        return float(self.xs[self.i]) if self.i < self.xs.size else math.inf

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        while self.i < self.xs.size and state.t >= self.xs[self.i] * (1.0 - 1e-13):
            self.states.append(state.U.copy())
            self.i += 1
        return False


class ProgressReporter(Protocol):
    """What :class:`ProgressCallback` needs (``dgseg.io.progress.Progress``)."""

    def update(self, value: float, step: int, wall: float, extra: str = "") -> None: ...


class ProgressCallback(Callback):
    """Hand the time (or x of the march), steps and wall time to a progress printer."""

    def __init__(self, progress: ProgressReporter) -> None:
        self.progress = progress

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        self.progress.update(state.t, state.step, state.wall)
        return False


class AdaptCallback(Callback):
    """Adapt the mesh every ``every`` steps: ``marks(semi, U)`` (one +1/0/-1 per element), then
    ``semi.adapt(marks, U)`` moves the solution to the new mesh (``dg.adapt``: every coarse
    element's integral and the bounds kept) and ``state.U`` is replaced.

    Steps are counted from t = 0 with the run's constant step ``dt`` (``round(t / dt)``), so a
    restarted run adapts at the same steps as the run it continues.  It must come after the
    callbacks that compare ``state.U`` with ``U_old`` (steady-state detection) and before the
    save, which then writes the adapted mesh and solution.
    """

    def __init__(self, semi, marks: Callable[[Any, Array], Array], every: int, dt: float):
        self.semi = semi
        self.marks = marks
        self.every = every
        self.dt = dt
        self.adaptations = 0
        self.dofs_max = semi.ndofs

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        n = round(state.t / self.dt) if self.dt > 0 and math.isfinite(self.dt) else state.step
        if n % self.every == 0:
            state.U = self.semi.adapt(self.marks(self.semi, state.U), state.U)
            self.adaptations += 1
            self.dofs_max = max(self.dofs_max, self.semi.ndofs)
        return False


class AdaptiveSaveCallback(SaveCallback):
    """:class:`SaveCallback` for an adapted mesh: each step carries its own output mesh (the
    writer stores it only when it changed), the refinement level as a cell field, and the tree
    beside the coefficients (for restart)."""

    def __init__(
        self,
        writer,
        semi,
        nsub: int,
        every: float,
        t_end: float,
        on_save: Callable[[State], Any],
    ):
        super().__init__(writer, output_mesh(semi, nsub), every, t_end, on_save)
        self.semi = semi
        self.nsub = nsub

    def _save(self, state: State) -> None:
        om = output_mesh(self.semi, self.nsub)
        # the tree and its allowed level (``semi.levels``: ``dg/sequencing.py`` raises it)
        raw = {
            "coefficients": state.U,
            **self.semi.tree.to_arrays(),
            "tree_max_level": np.asarray(self.semi.levels),
        }
        with interrupt.deferred():
            self.writer.write_step(
                state.t,
                {"phi": om.values(state.U)},
                raw,
                mesh=(om.points, om.cells),
                cell_fields={"level": om.level},
            )
            self.last_saved = state.t
            self.on_save(state)
