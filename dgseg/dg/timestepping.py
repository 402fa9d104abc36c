"""Strong-stability-preserving Runge-Kutta time stepping, with callbacks around the loop.

The schemes are stored as Shu-Osher coefficients (Shu & Osher 1988; Gottlieb, Shu & Tadmor
2001): stage ``i + 1`` is ``c0 U^n + c1 (U_i + dt L(U_i))``, a convex combination of forward
Euler steps, so a limiter that keeps forward Euler within [0, 1] under a CFL restriction keeps
the whole step within it (SSP coefficient 1 for all three schemes, so they share the CFL of
``tables.cfl_coefficient``).  The limiter is applied after each stage.

* ``euler``: forward Euler (first order; with p >= 1 only linearly stable with the limiters);
* ``ssprk2``: Heun's method, SSP(2,2);
* ``ssprk3``: the SSP(3,3) scheme of Shu & Osher (third order).

The Butcher weights ``b`` (``U^{n+1} = U^n + dt sum_i b_i L(U_i)``) follow from the Shu-Osher
coefficients; they weight the boundary inflow rates of the stages, so the species-1 balance
``mass(t) - mass(0) = int inflow dt`` holds to round-off.

Callbacks (as in Trixi.jl) see the state after every step and may stop the run: saving,
steady-state detection and progress reports are callbacks, not code inside the loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import interrupt
from ..errors import RunStopped
from . import kernels

Array = np.ndarray

SHU_OSHER: dict[str, list[tuple[float, float]]] = {
    "euler": [(0.0, 1.0)],
    "ssprk2": [(0.0, 1.0), (0.5, 0.5)],
    "ssprk3": [(0.0, 1.0), (0.75, 0.25), (1.0 / 3.0, 2.0 / 3.0)],
}


def butcher_weights(stages: Sequence[tuple[float, float]]) -> np.ndarray:
    """Weights b_i with ``U^{n+1} = U^n + dt sum_i b_i L(U_i)`` for Shu-Osher stages."""
    beta = np.zeros(len(stages))
    for i, (_, c1) in enumerate(stages):
        beta = c1 * beta
        beta[i] += c1
    return beta


class SolverDiverged(RunStopped):
    """The solution left the admissible set (NaN, or a mean outside [0, 1])."""


@dataclass
class State:
    """What a callback sees: the solution, its time and the counters of the run."""

    U: Array
    t: float
    dt: float = 0.0
    step: int = 0
    rhs_evaluations: int = 0
    inflow_integral: float = 0.0  # int_0^t (species-1 inflow - outflow) dt
    wall_start: float = field(default_factory=time.perf_counter)
    stop_reason: str = ""

    @property
    def wall(self) -> float:
        """Wall seconds since the loop started."""
        return time.perf_counter() - self.wall_start


class Callback:
    """Base callback: override what you need; ``after_step`` returns True to stop the run."""

    def initialize(self, state: State) -> None:  # noqa: D102
        pass

    def next_time(self, state: State) -> float:
        """A time the loop must not step over (an output time), or inf."""
        return np.inf

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        return False

    def finalize(self, state: State) -> None:  # noqa: D102
        pass


def ssp_step(
    U: Array,
    dt: float,
    rhs: Callable[[Array], tuple[Array, float]],
    limit: Callable[[Array], int],
    scheme: str,
    backend: str | None = None,
) -> tuple[Array, float, int, int]:
    """One SSP-RK step: new state, inflow integral over the step, RHS count, cells limited.

    The stage update ``c1 (U_i + dt L) + c0 U^n`` is one fused pass with the numba backend
    (float64 C-contiguous arrays), two numpy expressions otherwise.
    """
    stages = SHU_OSHER[scheme]
    b = _butcher_cached(scheme)
    fast = kernels.resolve(backend) == "numba"
    Ui = U
    inflow = 0.0
    limited = 0
    for i, (c0, c1) in enumerate(stages):
        L, rate = rhs(Ui)
        inflow += dt * b[i] * rate
        Un = _stage(U, Ui, L, c0, c1, dt, fast)
        limited += limit(Un)
        Ui = Un
    return Ui, inflow, len(stages), limited


_BUTCHER: dict[str, np.ndarray] = {}


def _butcher_cached(scheme: str) -> np.ndarray:
    if scheme not in _BUTCHER:
        _BUTCHER[scheme] = butcher_weights(SHU_OSHER[scheme])
    return _BUTCHER[scheme]


def _stage(U: Array, Ui: Array, L: Array, c0: float, c1: float, dt: float, fast: bool) -> Array:
    """``c1 (Ui + dt L) + c0 U`` (the term ``c0 U`` left out when ``c0 = 0``), a new array."""
    arrays = (U, Ui, L)
    if fast and all(
        a.dtype == np.float64 and a.flags.c_contiguous and a.shape == U.shape for a in arrays
    ):
        out = np.empty_like(U)
        kernels.stage_update(
            out.reshape(-1), U.reshape(-1), Ui.reshape(-1), L.reshape(-1), c0, c1, dt
        )
        return out
    Un = c1 * (Ui + dt * L)
    if c0 != 0.0:
        Un += c0 * U
    return Un


def integrate(
    U0: Array,
    t0: float,
    t_end: float,
    dt_max: float,
    rhs: Callable[[Array], tuple[Array, float]],
    limit: Callable[[Array], int],
    scheme: str,
    callbacks: Sequence[Callback] = (),
    admissible: Callable[[Array], str] | None = None,
    backend: str | None = None,
) -> State:
    """Advance from ``t0`` to ``t_end`` with steps ``<= dt_max``, landing on callback times.

    ``admissible(U)`` returns an empty string or a message; a message stops the run with
    :class:`SolverDiverged` (after the callbacks were finalized, so nothing saved is lost).

    A SIGINT/SIGTERM recorded by :mod:`dgseg.interrupt` stops the loop at the next step boundary
    (:func:`dgseg.interrupt.check`), even if its first ``KeyboardInterrupt`` was lost; an
    exception raised after such a signal (numba's compiler may wrap the interrupt in its own
    error on the first step) is re-raised as that stop.
    """
    state = State(U=U0.copy(), t=t0)
    try:
        for cb in callbacks:
            cb.initialize(state)
        _loop(state, t_end, dt_max, rhs, limit, scheme, callbacks, admissible, backend)
    except Exception as e:
        if interrupt.pending() is not None:
            raise interrupt.stop() from e
        raise
    return state


def _loop(
    state: State,
    t_end: float,
    dt_max: float,
    rhs: Callable[[Array], tuple[Array, float]],
    limit: Callable[[Array], int],
    scheme: str,
    callbacks: Sequence[Callback],
    admissible: Callable[[Array], str] | None,
    backend: str | None,
) -> None:
    """The stepping loop of :func:`integrate`; the callbacks are finalized however it ends."""
    try:
        while state.t < t_end * (1.0 - 1e-14) and not state.stop_reason:
            interrupt.check()  # a step boundary: a stop whose first raise was lost ends here
            t_stop = min([t_end] + [cb.next_time(state) for cb in callbacks])
            dt = min(dt_max, t_stop - state.t)
            # do not leave a sliver of a step before an output time
            if state.t + dt < t_stop and t_stop - (state.t + dt) < 1e-9 * dt_max:
                dt = t_stop - state.t
            U_old = state.U
            U_new, inflow, nrhs, _ = ssp_step(U_old, dt, rhs, limit, scheme, backend)
            state.U = U_new
            state.t = (
                t_stop if abs(state.t + dt - t_stop) <= 1e-12 * max(1.0, t_stop) else (state.t + dt)
            )
            state.dt = dt
            state.step += 1
            state.rhs_evaluations += nrhs
            state.inflow_integral += inflow
            if admissible is not None:
                msg = admissible(state.U)
                if msg:
                    state.stop_reason = "diverged"
                    raise SolverDiverged(f"at t = {state.t:.6g} (step {state.step}): {msg}")
            for cb in callbacks:
                if cb.after_step(state, U_old):
                    state.stop_reason = state.stop_reason or "callback"
    finally:
        for cb in callbacks:
            cb.finalize(state)
