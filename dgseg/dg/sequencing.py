"""``[adapt] sequence = true``: mesh sequencing (nested iteration) of an adaptive run to its
steady state.

Only the steady state of a run to ``time.steady_tol`` is its answer, and in this hyperbolic
problem the transient's errors are carried out of the domain (through x = L) with the flow, so
the transient need not be resolved on the finest level.  The run starts with the tree allowed
``adapt.sequence_start`` levels only; whenever it is steady on the current level to
``adapt.sequence_tol`` (the domain-mean ``|d phi/dt|`` of ``callbacks.SteadyStateCallback``
below it) the allowed level is raised by one, until ``mesh.levels``, where the run continues to
``time.steady_tol`` (or ``time.end``).  That is the mesh sequencing of steady CFD solvers, the
nested iteration of multigrid (the converged solution of a coarse problem as the initial guess of
the next finer one; Brandt 1977, Math. Comp. 31, 333, section 7; the "full multigrid" start of
Jameson's steady Euler solvers), with the adaptive tree as the hierarchy.

The step follows the current level: it is set by the smallest element the tree may hold *now*
(``semi.stable_dt()`` of ``AdaptiveSection2D`` with ``semi.levels`` the current level), so the
coarse levels take steps ``2^(L - l)`` times longer than the finest, and the transient never
holds the finest elements along the initial layer.  The steps of all levels are one ladder
(:func:`step_ladder`): ``dt_l = 2^(L - l) dt_L``, each a whole fraction of ``output.every``, so a
run raised at any step stays on the step grid of its new level, every saved time is on every
grid, and the step is constant within a level (a short step before an output time would kick a
converging steady state: ``runs/transient.output_aligned_step``).  That costs at most a factor
``1 - 2^(L - l0) dt_L / output.every`` of the finest step (none when ``output.every`` is the
whole run).

The current level is the tree's largest allowed level, ``semi.levels``, which every adaptation
already obeys (``adapt_solution(..., semi.levels)``), so sequencing changes no projection and no
kernel: mass and bounds are those of every adaptation.  A saved step stores it beside the tree
(``tree_max_level``), and a restart continues on that level with its step.

The band of refined neighbours (``AdaptiveSection2D.band``) is the one of
``AdaptiveSection2D.band_for`` on the start level only, and at most :data:`SEQUENCED_BAND` on
every level above it.  ``band_for`` is the number of smallest elements the fastest wave can cross
between two adaptations, so that a *moving* shock marked at one adaptation is still refined at
the next.  Every level above the start begins at the steady state of the level below, where the
shocks stand still: on the new level they sharpen in place and drift to their new steady
positions (within O(h) of the old ones) as the front of the new steady state passes, far slower
than the fastest wave.  The wave-speed band kept a strip of up to 2 x band finest elements along
every shock line for the whole run (at p = 0 with ``ssprk10_2`` and ``every = 2``, 9 to 18 per
side).

Once the run is steady on the finest level to ``sqrt(adapt.sequence_tol * time.steady_tol)``
(halfway in log from the raise of a level to the stop: the transient of the level is over) it
only refines from then on (``AdaptiveSection2D.coarsen`` False), so the tree can no longer
change back and forth and the run reaches ``time.steady_tol``: with coarsening, a few sibling
groups at the edge of the refined strip were merged and refined again at every adaptation
(their jump indicator crosses the thresholds with each change of size), and the p = 0
simple-shear section on 10 x 5 with 7 levels never reached its steady state by t = 20.
"""

from __future__ import annotations

import math

import numpy as np

from .timestepping import Callback, State

Array = np.ndarray

#: the widest band of the levels above the start (module docstring; a narrower ``band_for``, as
#: at p >= 1 with ssprk3 and every = 2, is kept): one neighbour for the drift, and
#: one more so that a sibling group coarsened next to the band is not refined again at the next
#: adaptation (with one, the p = 1 simple-shear section on 10 x 5 with 5 levels changed its tree
#: at every adaptation to t = 20 and never reached its steady state; with two it does, as every
#: case of tests/test_sequencing.py and the benchmarks does)
SEQUENCED_BAND = 2


def step_ladder(dt_max: float, every: float, levels: int, start: int) -> dict[int, float]:
    """The steps of levels ``start..levels`` (module docstring): ``dt_l = 2^(levels - l)
    dt_levels <= 2^(levels - l) dt_max``, each dividing ``every`` into whole steps.

    ``dt_max`` is the largest stable step on the finest level (``levels``); the coarsest level
    gets ``every / ceil(every / (2^(levels - start) dt_max))``, as ``output_aligned_step`` would
    give it, and each finer one half the step of the one below.
    """
    k = 2 ** (levels - start)
    if not math.isfinite(dt_max):  # no waves: one step per output interval on every level
        return {lv: every for lv in range(start, levels + 1)}
    n = math.ceil(every / (k * dt_max) * (1.0 - 1e-12))  # steps per interval at ``start``
    return {lv: every / (n * 2 ** (lv - start)) for lv in range(start, levels + 1)}


class LevelSequence(Callback):
    """Raise the tree's allowed level by one whenever the run is steady on it to ``tol``
    (module docstring); also the loop's ``step_size``: the step of the current level.

    ``steady`` is the run's :class:`~dgseg.dg.callbacks.SteadyStateCallback` (its ``rate``
    decides, and its ``tol``, the stop of the run, is held at 0 below the finest level); ``adapt``
    the :class:`~dgseg.dg.callbacks.AdaptCallback`, which counts its steps with the step of the
    current level.  Put it after ``steady`` and before ``adapt`` in the callbacks (so the
    adaptation of the step that raised the level may refine to it).  ``history`` lists
    ``(level, time)`` at every level started.
    """

    def __init__(
        self,
        semi,
        levels: int,
        ladder: dict[int, float],
        tol: float,
        steady,
        adapt,
        final_tol: float,
    ) -> None:
        self.semi = semi
        self.levels = levels
        self.ladder = ladder
        self.tol = tol
        self.steady = steady
        self.adapt = adapt
        self.final_tol = final_tol
        self.history: list[tuple[int, float]] = []
        self.start = min(ladder)
        self.start_band = semi.band  # band_for's (module docstring)
        # halfway (in log) from steady on a level to the final stop: the transient of the finest
        # level is over, the stop not yet reached (module docstring)
        self.freeze_tol = math.sqrt(tol * final_tol) if final_tol > 0.0 else 0.0

    def set_level(self, level: int, t: float) -> None:
        """Allow the tree ``level`` levels from time ``t`` on, with that level's step."""
        if level not in self.ladder:
            raise ValueError(f"level {level} is not in the step ladder {sorted(self.ladder)}")
        self.semi.levels = level
        narrow = min(self.start_band, SEQUENCED_BAND)  # module docstring
        self.semi.band = self.start_band if level == self.start else narrow
        self.adapt.dt = self.ladder[level]
        self.steady.tol = self.final_tol if level == self.levels else 0.0
        self.history.append((level, t))

    @property
    def dt(self) -> float:
        """The step of the current level."""
        return self.ladder[self.semi.levels]

    def __call__(self, U: Array, t: float) -> float:
        """``step_size(U, t)`` of ``timestepping.integrate``: the current level's step."""
        return self.dt

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        if self.semi.levels < self.levels:
            if self.steady.rate < self.tol:
                self.set_level(self.semi.levels + 1, state.t)
        elif self.steady.rate < self.freeze_tol:  # refine only from now on (module docstring)
            self.semi.coarsen = False
        return False
