"""Runge-Kutta time stepping (SSP and low-storage schemes), with callbacks around the loop.

The SSP schemes are stored as Shu-Osher coefficients (Shu & Osher 1988; Gottlieb, Shu & Tadmor
2001): every stage is a convex combination of forward-Euler steps, so a limiter that keeps
forward Euler within [0, 1] under a CFL restriction keeps the whole step within it for a step
up to the scheme's SSP coefficient ``C`` times that restriction.  The limiter is applied after
each stage.  The step of every scheme is ``step_factor(scheme)`` times the forward-Euler step
of ``tables.cfl_coefficient`` (``docs/numerics.md``, "Time stepping", gives each one and why).

* ``euler``: forward Euler (first order; with p >= 1 only linearly stable with the limiters);
* ``ssprk2``: Heun's method, SSP(2,2);
* ``ssprk3``: the SSP(3,3) scheme of Shu & Osher (third order), the default;
* ``ssprk{s}_2`` (s = 3, 4, 5, 10): the optimal s-stage second-order SSP schemes, C = s - 1
  (Ketcheson 2008, SIAM J. Sci. Comput. 30, 2113, section 4.1);
* ``ssprk4_3``, ``ssprk9_3``: the optimal n**2-stage third-order SSP schemes (n = 2, 3),
  C = n**2 - n (Ketcheson 2008, section 4.2);
* ``ssprk10_4``: the ten-stage fourth-order SSP scheme, C = 6 (Ketcheson 2008, section 4.3);
* ``ck2n54``: the five-stage fourth-order 2N-storage scheme of Carpenter & Kennedy (1994, NASA
  TM-109112, solution 3; Trixi.jl's ``CarpenterKennedy2N54``).  Not SSP: its stages are not
  convex combinations of Euler steps (negative coefficients), so nothing guarantees that the
  cell means of a stage stay in [0, 1]; the bounds limiter after each stage still scales the
  point values back to [0, 1] wherever the mean is inside, and a mean that leaves it stops the
  run (``callbacks.admissibility_check``).  Its step comes from its linear stability region
  (0.9 of it, :data:`CK2N54_SAFETY`).

The Shu-Osher rows of the Ketcheson schemes are the low-storage algorithms of the paper
written out (``SCHEMES``); the few states that a later stage needs again are kept by reference,
not copied.  The Butcher weights ``b`` (``U^{n+1} = U^n + dt sum_i b_i L(U_i)``) follow from the
coefficients of every scheme, the 2N-storage one included; they weight the boundary inflow
rates of the stages, so the species-1 balance ``mass(t) - mass(0) = int inflow dt`` holds to
round-off (the limiters keep cell means).

Callbacks (as in Trixi.jl) see the state after every step and may stop the run: saving,
steady-state detection and progress reports are callbacks, not code inside the loop.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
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


# -- the schemes beyond SHU_OSHER --------------------------------------------------------------
#
# A Shu-Osher row i (i = 1..s) gives stage i from the earlier ones, ``Y_0 = U^n``:
#     Y_i = sum_j alpha_ij Y_j + dt beta_ij L(Y_j)     (terms (j, alpha_ij, beta_ij), j < i),
# and ``U^{n+1} = Y_s``.  L is evaluated at Y_0 .. Y_{s-1}, once each.

Term = tuple[int, float, float]


def _euler_chain(first: int, last: int, d: float) -> list[list[Term]]:
    """Rows ``Y_i = Y_{i-1} + d dt L(Y_{i-1})`` for i = first..last."""
    return [[(i - 1, 1.0, d)] for i in range(first, last + 1)]


def _ssprk_s2(s: int) -> list[list[Term]]:
    """SSPRK(s,2), C = s - 1 (Ketcheson 2008, section 4.1): s - 1 Euler steps of dt/(s-1),
    then ``U^{n+1} = U^n / s + (s-1)/s (Y_{s-1} + dt/(s-1) L(Y_{s-1}))``."""
    r = 1.0 / (s - 1)
    return _euler_chain(1, s - 1, r) + [[(0, 1.0 / s, 0.0), (s - 1, (s - 1) / s, 1.0 / s)]]


def _ssprk_n2_3(n: int) -> list[list[Term]]:
    """SSPRK(n**2,3), C = n**2 - n (Ketcheson 2008, section 4.2, its low-storage pseudocode).

    Euler steps of ``dt / (n**2 - n)``; after stage ``m1 = (n-1)(n-2)/2`` the state is kept
    (q2), and stage ``m2 = n(n+1)/2`` is ``n/(2n-1) q2 + (n-1)/(2n-1) (Euler step)``.
    """
    s, r = n * n, 1.0 / (n * n - n)
    m1, m2 = (n - 1) * (n - 2) // 2, n * (n + 1) // 2
    rows = _euler_chain(1, m2 - 1, r)
    a = (n - 1) / (2 * n - 1)
    rows.append([(m1, n / (2 * n - 1), 0.0), (m2 - 1, a, a * r)])
    return rows + _euler_chain(m2 + 1, s, r)


def _ssprk_10_4() -> list[list[Term]]:
    """SSPRK(10,4), C = 6 (Ketcheson 2008, section 4.3, low-storage pseudocode).

    Euler steps of dt/6; stage 5 is ``3/5 U^n + 2/5 (Y_4 + dt/6 L(Y_4))``, and
    ``U^{n+1} = 1/25 U^n + 9/25 (Y_4 + dt/6 L(Y_4)) + 3/5 (Y_9 + dt/6 L(Y_9))`` (the pseudocode's
    register q2 is the first two terms).  Butcher weights all 1/10.
    """
    r = 1.0 / 6.0
    rows = _euler_chain(1, 4, r)
    rows.append([(0, 3.0 / 5.0, 0.0), (4, 2.0 / 5.0, 2.0 / 5.0 * r)])
    rows += _euler_chain(6, 9, r)
    rows.append([(0, 1.0 / 25.0, 0.0), (4, 9.0 / 25.0, 9.0 / 25.0 * r), (9, 3.0 / 5.0, 0.6 * r)])
    return rows


#: Carpenter & Kennedy (1994), RK4(5) 2N-storage, solution 3: ``dU = A_i dU + dt L(U)``,
#: ``U = U + B_i dU`` for i = 1..5 (Trixi.jl's ``CarpenterKennedy2N54``).
CK2N54_A = (
    0.0,
    -567301805773.0 / 1357537059087.0,
    -2404267990393.0 / 2016746695238.0,
    -3550918686646.0 / 2091501179385.0,
    -1275806237668.0 / 842570457699.0,
)
CK2N54_B = (
    1432997174477.0 / 9575080441755.0,
    5161836677717.0 / 13612068292357.0,
    1720146321549.0 / 2090206949498.0,
    3134564353537.0 / 4481467310338.0,
    2277821191437.0 / 14882151754819.0,
)


@dataclass(frozen=True)
class Scheme:
    """A Runge-Kutta scheme: Shu-Osher rows, or 2N-storage coefficients (``low_storage``).

    ``ssp`` is the SSP coefficient (0: not SSP), ``steps[p]`` the step for degree p as a multiple
    of the step of ``ssprk3`` (``tables.cfl_coefficient``), see :data:`STEP_FACTORS`.
    """

    name: str
    order: int
    stages: int
    ssp: float
    steps: tuple[float, float, float, float]
    reference: str
    rows: tuple[tuple[Term, ...], ...] = ()
    low_storage: tuple[tuple[float, ...], tuple[float, ...]] | None = None


def _rows(rows: list[list[Term]]) -> tuple[tuple[Term, ...], ...]:
    return tuple(tuple(r) for r in rows)


#: Step of each scheme for p = 0..3 as a multiple of the ssprk3 step ``cfl_coefficient(p)``.
#:
#: ``min(C w_1 / cfl_coefficient(p), lambda_s(p) / lambda_ssprk3(p))`` for p >= 1, rounded down:
#: ``C w_1`` is the step under which an SSP scheme keeps the cell means in [0, 1] (C times the
#: forward-Euler bound of Zhang & Shu 2010), ``lambda_s(p)`` the largest step (in units of h / a)
#: for which the scheme is linearly stable on the spectrum of upwind DG of degree p (advection,
#: all Fourier modes).  Forward Euler is linearly unstable for p >= 1 at any step, so C times the
#: forward-Euler step is not a stable step by itself: C w_1 exceeds lambda_s for every scheme
#: here (ssprk10_4 at p = 1: 6 / 2 = 3 against 1.37), and the ratio to ssprk3's limit lets every
#: scheme run at the same fraction of its stability limit as the default does.  p = 0 (Godunov's
#: scheme): C for the SSP schemes (the forward-Euler step 1 is TVD), the linear ratio for ck2n54
#: (times :data:`CK2N54_SAFETY`, at every p).
#: ``tests/test_integrators.py`` recomputes every entry.  The second-order schemes are stable
#: only at tiny steps for p >= 2 (their stability regions hug the imaginary axis too little).
STEP_FACTORS: dict[str, tuple[float, float, float, float]] = {
    "ssprk3_2": (2.0, 1.43, 0.161, 0.059),
    "ssprk4_2": (3.0, 1.85, 0.191, 0.070),
    "ssprk5_2": (4.0, 2.18, 0.215, 0.078),
    "ssprk10_2": (9.0, 3.25, 0.291, 0.104),
    "ssprk4_3": (2.0, 1.44, 1.45, 1.47),
    "ssprk9_3": (6.0, 3.36, 3.38, 3.48),
    "ssprk10_4": (6.0, 3.35, 3.36, 3.47),
    "ck2n54": (1.59, 1.49, 1.51, 1.52),
}

#: ck2n54 runs at this fraction of its linear ratio: it is not SSP, and at the full ratio one
#: entry of the stability matrix (inflow phi0 = 0 into a full section, p = 1, cfl = 1)
#: overshoots a cell mean by more than 1e-10 in its first step; 0.95 passes, 0.9 is taken.
CK2N54_SAFETY = 0.9

SCHEMES: dict[str, Scheme] = {
    **{
        f"ssprk{s}_2": Scheme(
            f"ssprk{s}_2",
            2,
            s,
            s - 1.0,
            STEP_FACTORS[f"ssprk{s}_2"],
            "Ketcheson 2008, 4.1",
            _rows(_ssprk_s2(s)),
        )
        for s in (3, 4, 5, 10)
    },
    **{
        f"ssprk{n * n}_3": Scheme(
            f"ssprk{n * n}_3",
            3,
            n * n,
            n * n - n,
            STEP_FACTORS[f"ssprk{n * n}_3"],
            "Ketcheson 2008, 4.2",
            _rows(_ssprk_n2_3(n)),
        )
        for n in (2, 3)
    },
    "ssprk10_4": Scheme(
        "ssprk10_4",
        4,
        10,
        6.0,
        STEP_FACTORS["ssprk10_4"],
        "Ketcheson 2008, 4.3",
        _rows(_ssprk_10_4()),
    ),
    "ck2n54": Scheme(
        "ck2n54",
        4,
        5,
        0.0,
        STEP_FACTORS["ck2n54"],
        "Carpenter & Kennedy 1994",
        low_storage=(CK2N54_A, CK2N54_B),
    ),
}

#: Every value of ``solver.integrator``, in the order the docs list them.
INTEGRATORS: tuple[str, ...] = (*SHU_OSHER, *SCHEMES)


def step_factor(scheme: str, p: int) -> float:
    """The step of ``scheme`` at degree p as a multiple of ``cfl_coefficient(p)`` (the step of
    ssprk3; 1 for the SHU_OSHER schemes, whose runs stay bit-exact): :data:`STEP_FACTORS`."""
    if _known(scheme) in SHU_OSHER:
        return 1.0
    return SCHEMES[scheme].steps[min(max(int(p), 0), 3)]


def _known(scheme: str) -> str:
    if scheme not in SHU_OSHER and scheme not in SCHEMES:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, not {scheme!r}")
    return scheme


def butcher_tableau(scheme: str) -> tuple[np.ndarray, np.ndarray]:
    """Butcher matrix A (s x s) and weights b of any scheme, from its own coefficients.

    Row i of A is stage i as ``Y_i = U^n + dt sum_j A_ij L(Y_j)`` (the stage L is evaluated at);
    b is the same for ``U^{n+1}``.  Order conditions are checked on these in the tests.
    """
    if _known(scheme) in SHU_OSHER:
        st = SHU_OSHER[scheme]
        s = len(st)
        rows = [[(0, c0, 0.0), (i, c1, c1)] for i, (c0, c1) in enumerate(st)]
    else:
        sc = SCHEMES[scheme]
        s = sc.stages
        if sc.low_storage is not None:
            A2, B2 = sc.low_storage
            a = np.zeros((s + 1, s))  # a[i]: U_i = U^n + dt a[i] . L
            g = np.zeros(s)  # dU_i = dt g . L
            for i in range(s):
                g = A2[i] * g
                g[i] += 1.0
                a[i + 1] = a[i] + B2[i] * g
            return a[:s], a[s]
        rows = list(sc.rows)
    a = np.zeros((s + 1, s))
    for i, row in enumerate(rows, start=1):
        for j, alpha, beta in row:
            a[i] += alpha * a[j]
            if beta:
                a[i, j] += beta
    return a[:s], a[s]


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
    """One Runge-Kutta step: new state, inflow integral over the step, RHS count, cells limited.

    ``scheme`` is any of :data:`INTEGRATORS`.  For the SHU_OSHER schemes the stage update
    ``c1 (U_i + dt L) + c0 U^n`` is one fused pass with the numba backend (float64 C-contiguous
    arrays), two numpy expressions otherwise; the others take :func:`_general_step`.
    """
    if scheme not in SHU_OSHER:
        return _general_step(U, dt, rhs, limit, SCHEMES[_known(scheme)], backend)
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
        if scheme in SHU_OSHER:
            _BUTCHER[scheme] = butcher_weights(SHU_OSHER[scheme])
        else:
            _BUTCHER[scheme] = butcher_tableau(scheme)[1]
    return _BUTCHER[scheme]


def _last_use(rows: tuple[tuple[Term, ...], ...]) -> list[int]:
    """For each state index j, the last row that reads Y_j or L(Y_j) (to drop it after)."""
    last = [0] * (len(rows) + 1)
    for i, row in enumerate(rows, start=1):
        for j, _, _ in row:
            last[j] = i
    return last


_LAST_USE: dict[str, list[int]] = {}


def _general_step(
    U: Array,
    dt: float,
    rhs: Callable[[Array], tuple[Array, float]],
    limit: Callable[[Array], int],
    sc: Scheme,
    backend: str | None,
) -> tuple[Array, float, int, int]:
    """One step of a :data:`SCHEMES` scheme (Shu-Osher rows or 2N storage), limiter per stage."""
    b = _butcher_cached(sc.name)
    fast = kernels.resolve(backend) == "numba" and U.dtype == np.float64
    if sc.low_storage is not None:
        return _two_n_step(U, dt, rhs, limit, sc.low_storage, b, fast)
    if sc.name not in _LAST_USE:
        _LAST_USE[sc.name] = _last_use(sc.rows)
    last = _LAST_USE[sc.name]
    Y: dict[int, Array] = {0: U}
    Ls: dict[int, Array] = {}
    inflow = 0.0
    limited = 0
    for i, row in enumerate(sc.rows, start=1):
        L, rate = rhs(Y[i - 1])
        Ls[i - 1] = L
        inflow += dt * b[i - 1] * rate
        arrays: list[Array] = []
        weights: list[float] = []
        for j, alpha, beta in row:
            if alpha != 0.0:
                arrays.append(Y[j])
                weights.append(alpha)
            if beta != 0.0:
                arrays.append(Ls[j])
                weights.append(beta * dt)
        Yi = _combine(arrays, weights, fast)
        limited += limit(Yi)
        Y[i] = Yi
        for j in [j for j in Y if j < i and last[j] <= i]:
            del Y[j]  # nothing later reads it: free the memory
            Ls.pop(j, None)
    return Y[len(sc.rows)], inflow, len(sc.rows), limited


def _combine(arrays: list[Array], weights: list[float], fast: bool) -> Array:
    """``sum_k weights[k] arrays[k]`` as a new array: one fused pass with the numba backend."""
    shape = arrays[0].shape
    if fast and all(
        a.dtype == np.float64 and a.flags.c_contiguous and a.shape == shape for a in arrays
    ):
        out = np.empty(shape)
        flat = tuple(a.reshape(-1) for a in arrays)
        kernels.combine(out.reshape(-1), flat, np.asarray(weights, float), kernels.flush_tiny())
        return out
    out = weights[0] * arrays[0]
    for w, a in zip(weights[1:], arrays[1:], strict=True):
        out += w * a
    return out


def _two_n_step(
    U: Array,
    dt: float,
    rhs: Callable[[Array], tuple[Array, float]],
    limit: Callable[[Array], int],
    coeffs: tuple[tuple[float, ...], tuple[float, ...]],
    b: np.ndarray,
    fast: bool,
) -> tuple[Array, float, int, int]:
    """Williamson's 2N-storage form: ``dU = A_i dU + dt L(U); U = U + B_i dU``, limiter on U.

    Two registers of the size of U (U itself is a new array: callbacks keep the old one).
    """
    A, B = coeffs
    u = np.array(U, dtype=float, order="C")
    du = np.zeros_like(u)
    inflow = 0.0
    limited = 0
    for i in range(len(A)):
        L, rate = rhs(u)
        inflow += dt * b[i] * rate
        if fast and L.dtype == np.float64 and L.flags.c_contiguous and L.shape == u.shape:
            kernels.two_n_update(
                u.reshape(-1), du.reshape(-1), L.reshape(-1), A[i], B[i], dt, kernels.flush_tiny()
            )
        else:
            du *= A[i]
            du += dt * L
            u += B[i] * du
        limited += limit(u)
    return u, inflow, len(A), limited


def _stage(U: Array, Ui: Array, L: Array, c0: float, c1: float, dt: float, fast: bool) -> Array:
    """``c1 (Ui + dt L) + c0 U`` (the term ``c0 U`` left out when ``c0 = 0``), a new array."""
    arrays = (U, Ui, L)
    if fast and all(
        a.dtype == np.float64 and a.flags.c_contiguous and a.shape == U.shape for a in arrays
    ):
        out = np.empty_like(U)
        tiny = kernels.flush_tiny()
        args = (out.reshape(-1), U.reshape(-1), Ui.reshape(-1), L.reshape(-1), c0, c1, dt)
        if tiny > 0.0:  # on by default (kernels.FLUSH_DEFAULT); set_flush(0) gives the plain update
            kernels.stage_update_flush(*args, tiny)
        else:
            kernels.stage_update(*args)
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
    step_size: Callable[[Array, float], float] | None = None,
    step: Callable[[Array, float], tuple[Array, float, int]] | None = None,
) -> State:
    """Advance from ``t0`` to ``t_end`` with steps ``<= dt_max``, landing on callback times.

    ``step_size(U, t)``, if given, replaces ``dt_max`` at every step (a step that depends on
    the solution, e.g. :class:`AlignedLocalStep`).  ``step(U, dt) -> (U_new, inflow, rhs
    count)``, if given, replaces the Runge-Kutta step of ``scheme`` (the IMEX step of
    ``dg/diffusion.py``); the loop, its callbacks and its stops stay the same.

    ``admissible(U)`` returns an empty string or a message; a message stops the run with
    :class:`SolverDiverged` (after the callbacks were finalized, so nothing saved is lost).

    A SIGINT/SIGTERM recorded by :mod:`dgseg.interrupt` stops the loop at the next step boundary
    (:func:`dgseg.interrupt.check`), even if its first ``KeyboardInterrupt`` was lost; an
    exception raised after such a signal (numba's compiler may wrap the interrupt in its own
    error on the first step) is re-raised as that stop.
    """
    state = State(U=U0.copy(), t=t0)
    if step is None:

        def step(U: Array, dt: float) -> tuple[Array, float, int]:
            U_new, inflow, nrhs, _ = ssp_step(U, dt, rhs, limit, scheme, backend)
            return U_new, inflow, nrhs

    with callbacks_running(state, callbacks):
        _loop(state, t_end, dt_max, step, callbacks, admissible, step_size)
    return state


@contextmanager
def callbacks_running(state: State, callbacks: Sequence[Callback]) -> Iterator[State]:
    """Around every stepping loop (this module's and the compiled ones of ``column_stepper``,
    ``section_stepper`` and ``runs/adapt_stepping``): the callbacks are initialized, then
    finalized however the loop ends (so nothing saved is lost), and an exception raised after a
    SIGINT/SIGTERM that :mod:`dgseg.interrupt` recorded (numba's compiler may wrap the interrupt
    in its own error) is re-raised as that stop."""
    try:
        for cb in callbacks:
            cb.initialize(state)
        try:
            yield state
        finally:
            for cb in callbacks:
                cb.finalize(state)
    except Exception as e:
        if interrupt.pending() is not None:
            raise interrupt.stop() from e
        raise


def after_step(
    state: State,
    U_old: Array,
    callbacks: Sequence[Callback],
    admissible: Callable[[Array], str] | None,
) -> None:
    """The end of a step of every time loop (this module's, and the compiled ones after each
    chunk): ``admissible`` may stop the run (``SolverDiverged``), then every callback sees the
    step (``after_step(state, U_old)``) and may stop it."""
    if admissible is not None:
        msg = admissible(state.U)
        if msg:
            state.stop_reason = "diverged"
            raise SolverDiverged(f"at t = {state.t:.6g} (step {state.step}): {msg}")
    for cb in callbacks:
        if cb.after_step(state, U_old):
            state.stop_reason = state.stop_reason or "callback"


def _loop(
    state: State,
    t_end: float,
    dt_max: float,
    step: Callable[[Array, float], tuple[Array, float, int]],
    callbacks: Sequence[Callback],
    admissible: Callable[[Array], str] | None,
    step_size: Callable[[Array, float], float] | None = None,
) -> None:
    """The stepping loop of :func:`integrate` (inside :func:`callbacks_running`)."""
    while state.t < t_end * (1.0 - 1e-14) and not state.stop_reason:
        interrupt.check()  # a step boundary: a stop whose first raise was lost ends here
        t_stop = min([t_end] + [cb.next_time(state) for cb in callbacks])
        if step_size is not None:
            dt_max = step_size(state.U, state.t)
        dt = min(dt_max, t_stop - state.t)
        # do not leave a sliver of a step before an output time
        if state.t + dt < t_stop and t_stop - (state.t + dt) < 1e-9 * dt_max:
            dt = t_stop - state.t
        U_old = state.U
        state.U, inflow, nrhs = step(U_old, dt)
        state.t = (
            t_stop if abs(state.t + dt - t_stop) <= 1e-12 * max(1.0, t_stop) else (state.t + dt)
        )
        state.dt = dt
        state.step += 1
        state.rhs_evaluations += nrhs
        state.inflow_integral += inflow
        after_step(state, U_old, callbacks, admissible)


class AlignedLocalStep:
    """A step from the solution (``semi.stable_dt(U)``, the local wave speeds) that still lands
    on the output grid ``every, 2 every, ..`` in whole, equal steps (the loop cuts the last one
    at ``t_end``).

    At the start of every output interval the step is ``remaining / ceil(remaining / allowed)``
    with ``allowed = scale * semi.stable_dt(U)``, so within an interval it stays constant (the
    reason of ``runs.transient.output_aligned_step``: a changing step kicks a converging
    steady state); inside an interval it is kept unless the solution's speeds outgrow it, when
    the rest of the interval is split anew into equal steps below the new limit.  The choice at
    an interval start depends on the state only, so a ``--restart`` from a saved step takes the
    steps the uninterrupted run took.  The grid is the case's own, whether or not the run
    writes outputs, so writing changes no result.
    """

    def __init__(self, semi, scale: float, every: float) -> None:
        self.semi = semi
        self.scale = scale
        self.every = every
        self.dt = math.nan
        self.interval_end = -math.inf
        self.dt_min = math.inf
        self.dt_max = 0.0

    def _next_output(self, t: float) -> float:
        # the grid of ``runs.transient.output_aligned_step`` (not cut at t_end: the loop's last
        # step is), so a state whose local speeds are the global ones gets the global step
        n = math.floor(t / self.every + 1e-9) + 1
        return n * self.every

    def __call__(self, U: Array, t: float) -> float:
        """The step to take from ``(U, t)``."""
        allowed = self.scale * self.semi.stable_dt(U)
        if not math.isfinite(allowed):
            allowed = self.every
        if t >= self.interval_end * (1.0 - 1e-13) or self.dt > allowed:
            self.interval_end = self._next_output(t)
            rem = self.interval_end - t
            self.dt = rem / math.ceil(rem / allowed * (1.0 - 1e-12))
            self.dt_min = min(self.dt_min, self.dt)
            self.dt_max = max(self.dt_max, self.dt)
        return self.dt
