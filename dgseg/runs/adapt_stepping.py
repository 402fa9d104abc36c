"""``[adapt] stepping``: which loop advances an adaptive column of a case run.

* ``"python"`` (default): ``dg.column_stepper`` between adaptations, each adaptation in Python
  (``callbacks.AdaptCallback``), the route every adaptive case took before this key.
* ``"compiled"``: ``dg.adaptive_stepper.run_adaptive``, the adaptations inside the compiled
  loop too (the same marks, tree and projections, so the same answer to round-off, not bit for
  bit: the projections are loops there and matrix products here).
* ``"local"``: ``dg.lts_column.run_lts``, the levels subcycled at their own steps with flux
  registers (Berger & Colella 1989), ``K = adapt.lts_K`` (default 3: four groups) and the
  bounds limiter.

``adapt.kink > 0`` (both compiled routes) adds the kink indicator of ``dg/adaptive_stepper.py``
(refine where ``h |change of the slope of the element means|`` exceeds it: the fan's edges,
where the jump indicator sees next to nothing), below level ``adapt.kink_level`` (``"local"``
only; default the finest).  ``adapt.buffer = "directed"`` (``"local"`` only) spreads the marks
ahead of each jump or kink as far as its Rankine-Hugoniot speed carries it in a macro step and
one element behind (``lts_column.run_lts(directed=True, buffer=1)``); ``"symmetric"`` (default)
spreads them ``ceil(2^K dt c / h_min)`` elements both ways, the most a wave crosses per macro step.

Both compiled routes return to Python between chunks: at every save time of the callbacks
(then the save writes the adapted mesh of that step), after ``CHUNK_STEPS`` steps
(``"compiled"``) and at the end of every save interval (``"local"``), and
``interrupt.check()`` runs there.  They cover the column (``scene = "z"``) with
``mesh.levels > 0`` (with ``levels = 0`` the key has no effect), constant ``S``, no
diffusion, the global step and no steady-state stop; ``"local"`` also only the ``bounds``
limiter and ``ssprk3``.  Anything else is refused with one line (:func:`check_stepping`),
never silently sent to another loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .. import interrupt
from ..case import Case
from ..dg.adaptive_stepper import KINDS, run_adaptive
from ..dg.lts_column import run_lts
from ..dg.timestepping import SHU_OSHER, Callback, SolverDiverged, State, callbacks_running
from ..errors import CaseError

Array = np.ndarray

#: the default groups of levels of ``"local"`` (``adapt.lts_K``: 2^K smallest steps per macro
#: step)
LTS_K = 3

#: the elements behind a feature of the directed buffer (ahead: its speed's reach, plus one)
DIRECTED_BEHIND = 1

#: steps per compiled chunk of ``"compiled"`` (the interrupt check runs between chunks)
CHUNK_STEPS = 2000


def check_stepping(case: Case) -> None:
    """Refuse an ``[adapt] stepping`` the case's other settings do not allow (one line)."""
    if case.mesh.get("levels", 0) == 0:  # a uniform mesh: nothing to adapt, nothing to choose
        return
    a = case.adapt
    s = a.stepping
    levels = case.mesh.levels
    if a.kink > 0.0 and s == "python":
        raise CaseError("adapt.kink", a.kink, "needs adapt.stepping = 'compiled' or 'local'")
    if s != "local":
        for name, default in (("lts_K", LTS_K), ("buffer", "symmetric")):
            if getattr(a, name) != default:
                why = f"applies to adapt.stepping = 'local' only (not {s!r})"
                raise CaseError(f"adapt.{name}", getattr(a, name), why)
    kink_level = a.get("kink_level")
    if kink_level is not None:
        if s != "local":
            why = f"applies to adapt.stepping = 'local' only (not {s!r})"
            raise CaseError("adapt.kink_level", kink_level, why)
        if kink_level > levels:
            raise CaseError("adapt.kink_level", kink_level, f"must be <= mesh.levels = {levels}")
    if s == "python":
        return
    key = "adapt.stepping"
    if case.scene != "z":
        raise CaseError(key, s, "applies to the column (scene = 'z') only; use 'python'")
    if case.flow.shear_rate != "constant":
        raise CaseError(key, s, "needs flow.shear_rate = 'constant' (Bagnold S: use 'python')")
    if case.flow.D:
        raise CaseError(key, s, "needs flow.D = 0 (diffusion: use 'python')")
    if case.solver.dt != "global":
        raise CaseError(key, s, "needs solver.dt = 'global'")
    if case.time.steady_tol > 0.0:
        raise CaseError(key, s, "needs time.steady_tol = 0 (the steady stop: use 'python')")
    if s == "local":
        if case.solver.limiter != "bounds":
            raise CaseError(key, s, f"needs solver.limiter = 'bounds', not {case.solver.limiter!r}")
        if case.solver.integrator != "ssprk3":
            why = f"needs solver.integrator = 'ssprk3', not {case.solver.integrator!r}"
            raise CaseError(key, s, why)
    else:
        if case.solver.limiter not in KINDS:
            allowed = ", ".join(repr(k) for k in KINDS)
            raise CaseError(key, s, f"needs solver.limiter in {allowed}")
        if case.solver.integrator not in SHU_OSHER:
            allowed = ", ".join(repr(k) for k in SHU_OSHER)
            raise CaseError(key, s, f"needs solver.integrator in {allowed}")


class Counts:
    """The element counts of a compiled route (what ``AdaptCallback`` counts on the Python one)."""

    def __init__(self, semi):
        self.dofs_max = semi.ndofs
        self.adaptations = 0


def integrate_adaptive(
    case: Case,
    semi,
    U0: Array,
    t0: float,
    dt: float,
    callbacks: Sequence[Callback],
    admissible,
    counts: Counts,
) -> State:
    """Advance ``semi`` from ``(U0, t0)`` to ``case.time.end`` by the route of
    ``case.adapt.stepping`` (module docstring); the callbacks see the end of every chunk, as
    ``column_stepper.integrate`` shows them (``U_old`` is the chunk's start on its mesh)."""
    a, sv = case.adapt, case.solver
    t_end = case.time.end
    state = State(U=np.array(U0, dtype=float), t=t0)
    buffer = 1
    K = a.lts_K
    directed = a.buffer == "directed"
    kink_level = a.get("kink_level")
    if a.stepping == "local" and directed:
        buffer = DIRECTED_BEHIND  # run_lts marks ahead by each feature's own speed
    elif a.stepping == "local":
        # a wave may cross at most `buffer` smallest elements per macro step of 2^K steps
        cross = 2**K * dt * semi.wave_speed / semi.h_min
        buffer = max(1, math.ceil(cross * (1.0 - 1e-12)))
    with callbacks_running(state, callbacks):
        while state.t < t_end * (1.0 - 1e-14) and not state.stop_reason:
            interrupt.check()
            t_stop = min([t_end] + [cb.next_time(state) for cb in callbacks])
            U_old = state.U
            if a.stepping == "local":
                out = run_lts(
                    semi, state.U, state.t, t_stop, dt, K=K, limiter=sv.limiter,
                    indicator=a.indicator, refine=a.refine, coarsen=a.coarsen,
                    buffer=buffer, kink=a.kink, directed=directed, kink_level=kink_level,
                )  # fmt: skip
                state.dt = (out.t - state.t) / max(out.steps * 2**K, 1)
            else:
                out = run_adaptive(
                    semi, state.U, state.t, t_stop, dt, limiter=sv.limiter,
                    tvb_M=sv.tvb_M, venkat_K=sv.venkat_K, scheme=sv.integrator,
                    indicator=a.indicator, refine=a.refine, coarsen=a.coarsen,
                    every=a.every, buffer=buffer, max_steps=CHUNK_STEPS, kink=a.kink,
                )  # fmt: skip
                state.dt = dt
            if out.steps == 0:
                break
            state.U, state.t = out.U, out.t
            state.step += out.steps
            state.rhs_evaluations += out.rhs_evaluations
            counts.adaptations += out.adaptations
            counts.dofs_max = max(counts.dofs_max, out.dofs_max)
            msg = admissible(state.U) if admissible is not None else ""
            if out.stop_reason == "diverged" or msg:
                state.stop_reason = "diverged"
                why = msg or "a cell mean left [0, 1]"
                raise SolverDiverged(f"at t = {state.t:.6g} (step {state.step}): {why}")
            if U_old.shape != state.U.shape:
                U_old = state.U  # the mesh changed: no earlier state on this mesh
            for cb in callbacks:
                if cb.after_step(state, U_old):
                    state.stop_reason = state.stop_reason or "callback"
    return state
