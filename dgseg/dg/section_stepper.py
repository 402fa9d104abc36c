"""A compiled multi-step loop for the x-z section (``solver.stepper = "compiled"``).

``timestepping.integrate`` runs every Runge-Kutta stage from Python: per stage it dispatches
the volume and face kernels, the stage combination and the limiter kernels, and per step the
callbacks (balance, steady residual, admissibility, progress).  On the section at 80 x 40 that
Python work was most of what the kernels leave (``docs/performance.md``, "Section speed").

:func:`integrate_section` runs the same steps inside one numba function, :func:`_advance`,
which calls the same kernels (``kernels.volume_2d``/``faces_2d`` of the flux law, the stage
updates, the limiter kernels) in the same order with the same arguments, and checks after
every step what the per-step callbacks check: the steady residual of
``callbacks.SteadyStateCallback``, the species-1 balance of ``callbacks.BalanceCallback`` and
the admissibility test of ``callbacks.admissibility_check`` (finite values, means in range).
It returns to Python only at a callback time (an output time, ``t_end``), when one of those
tests fires, or after ``chunk`` steps or about :data:`CHUNK_SECONDS` (so that progress is
reported and an interrupt is seen between chunks); there the Python callbacks see the state
and the step before it, exactly as after a step of ``timestepping._loop``, and make the
decisions (save, stop, raise).  The
step sizes follow ``_loop``'s rules (land on callback times, no sliver before them), so a run
takes the same steps and gives the same solution to round-off (``tests/test_section_stepper.py``
compares whole runs).

Covered: the uniform section (``semidiscretisation.Section2D``) without diffusion or sub-cell
blending, the global step, the Shu-Osher schemes of ``timestepping`` (not the 2N-storage
``ck2n54``), the limiters ``none``, ``bounds``, ``venkat`` and ``venkat_fused``;
:func:`unsupported` names what is not.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numba
import numpy as np

from .. import interrupt
from . import kernels
from .callbacks import BalanceCallback, SteadyStateCallback
from .fields import domain_measure
from .limiters import _convex_check_points, _kernel_tables
from .section_lean import lean_section
from .semidiscretisation import Section2D
from .timestepping import (
    SCHEMES,
    SHU_OSHER,
    Callback,
    State,
    _butcher_cached,
    after_step,
    callbacks_running,
)

Array = np.ndarray

#: ``solver.limiter`` values the compiled loop runs.
LIMITERS = ("none", "bounds", "venkat", "venkat_fused")

# limiter codes inside the loop
_NONE, _BOUNDS, _VENKAT, _FUSED = 0, 1, 2, 3
# why the loop returned
RETURN_CODES = ("chunk", "time", "steady", "balance", "admissible", "end")

_FM = {"reassoc", "contract"}

#: Wall seconds a chunk of steps should take at most (after the first chunk): the loop sees an
#: interrupt, and reports progress, between chunks.
CHUNK_SECONDS = 0.5


def unsupported(semi, limiter: str, scheme: str, dt: str = "global") -> str:
    """Why the compiled loop cannot run this section, or an empty string."""
    if type(semi) is not Section2D:
        return "the compiled stepper runs the uniform x-z section (scene xz, mesh.levels = 0)"
    if semi.backend != "numba":
        return "the compiled stepper needs the numba backend"
    if semi.D or semi.D_of_z is not None:
        return "the compiled stepper has no diffusion (flow.D = 0)"
    if semi.subcell is not None or limiter not in LIMITERS:
        return f"the compiled stepper runs the limiters {', '.join(LIMITERS)}"
    if scheme not in SHU_OSHER and (scheme not in SCHEMES or SCHEMES[scheme].low_storage):
        return "the compiled stepper runs the Shu-Osher schemes (not ck2n54)"
    if dt != "global":
        return "the compiled stepper takes the global step (solver.dt = 'global')"
    if limiter != "none" and semi.tables.p > 0 and semi.ghost_west is None:
        return "the compiled stepper's slope limiter needs inflow data at x = 0"
    return ""


def _scheme_arrays(scheme: str):
    """The scheme as arrays: Shu-Osher (c0, c1) pairs (``mode`` 0), or the terms of the rows of
    :data:`timestepping.SCHEMES` (``mode`` 1) in the order ``timestepping._general_step`` sums
    them: ``start[i]:start[i+1]`` are row i's terms, ``src`` the state (j >= 0, Y_j) or RHS
    (-1 - j, L(Y_j)), ``w`` the weight, ``bydt`` whether it is multiplied by dt."""
    b = np.asarray(_butcher_cached(scheme), dtype=float)
    if scheme in SHU_OSHER:
        st = SHU_OSHER[scheme]
        c = np.array(st, dtype=float).reshape(-1, 2)
        none = np.zeros(1, np.int64)
        return 0, len(st), c[:, 0].copy(), c[:, 1].copy(), none, none, np.zeros(1), none, b
    rows = SCHEMES[scheme].rows
    start, src, w, bydt = [0], [], [], []
    for row in rows:
        for j, alpha, beta in row:
            if alpha != 0.0:
                src.append(j)
                w.append(alpha)
                bydt.append(0)
            if beta != 0.0:
                src.append(-1 - j)
                w.append(beta)
                bydt.append(1)
        start.append(len(src))
    z = np.zeros(1)
    return (
        1,
        len(rows),
        z,
        z,
        np.array(start, np.int64),
        np.array(src, np.int64),
        np.array(w, float),
        np.array(bydt, np.int64),
        b,
    )


# The templates below are compiled once per flux law and thread choice (:func:`_compiled`),
# with the kernels as globals ``_vol``, ``_faces`` (the law's volume and face kernels), ``_kb``,
# ``_kv``, ``_kf`` (bounds, venkat, fused limiter kernels): numba caches a function that calls
# other compiled functions through its globals, not one that takes them as arguments.


def _rhs(Y, out, vargs, fargs):
    _vol(Y, out, *vargs)  # noqa: F821  (a global of the compiled copy)
    return _faces(out, *fargs)  # noqa: F821


def _limit(code, Y, tabs, eps2x, eps2z, gm, m):
    if code == _NONE:
        return
    mean, slope_x, slope_z, one, lin_x, lin_z, Vc, vcmax = tabs
    if code == _FUSED:
        _kf(Y, mean, slope_x, slope_z, one, lin_x, lin_z, eps2x, eps2z, gm, m, 0.0, 1.0)  # noqa: F821
        return
    if code == _VENKAT:
        _kv(Y, mean, slope_x, slope_z, one, lin_x, lin_z, eps2x, eps2z, gm, m)  # noqa: F821
    nb = Y.shape[2]
    _kb(Y.reshape((-1, nb)), Vc, mean, one, vcmax, 0.0, 1.0)  # noqa: F821


def _advance(
    U,
    t,
    t_stop,
    t_end,
    dt_max,
    nmax,
    vargs,
    fargs,
    lim,
    tabs,
    eps2x,
    eps2z,
    gm,
    mode,
    ns,
    c0s,
    c1s,
    start,
    src,
    wts,
    bydt,
    bw,
    tiny,
    measure,
    domain,
    steady_tol,
    mass0,
    inflow_before,
    inflow_integral,
    bal_tol,
    adm_lo,
    adm_hi,
):
    """Up to ``nmax`` steps from ``(U, t)`` (module docstring); returns ``(U, U_old, t, dt,
    steps, rhs, inflow_integral, code)`` with ``code`` an index of :data:`RETURN_CODES`."""
    nz, nx, nb = U.shape
    n = nz * nx * nb
    m = np.empty((nz, nx))
    Ys = np.empty((ns + 1, nz, nx, nb))
    Ls = np.empty((ns, nz, nx, nb))
    Yf = Ys.reshape((ns + 1, n))  # the same memory, flat per stage
    Lf = Ls.reshape((ns, n))
    wq = np.empty(max(src.size, 1))
    Uc = U.copy()
    Uold = U.copy()
    steps = 0
    nrhs = 0
    dt = 0.0
    code = 0
    while True:
        if not (t < t_end * (1.0 - 1e-14)):
            code = 5
            break
        if steps >= nmax:
            code = 0
            break
        # the step of timestepping._loop
        dt = min(dt_max, t_stop - t)
        if t + dt < t_stop and t_stop - (t + dt) < 1e-9 * dt_max:
            dt = t_stop - t
        Uold[...] = Uc
        inflow = 0.0
        if mode == 0:  # timestepping.ssp_step: c1 (Ui + dt L) + c0 U
            Ys[0] = Uc
            for i in range(ns):
                rate = _rhs(Ys[i], Ls[0], vargs, fargs)
                inflow += dt * bw[i] * rate
                c0 = c0s[i]
                c1 = c1s[i]
                yo = Ys[i + 1].reshape(n)
                yi = Ys[i].reshape(n)
                u0 = Ys[0].reshape(n)
                lv = Ls[0].reshape(n)
                if tiny > 0.0:
                    for k in range(n):
                        v = c1 * (yi[k] + dt * lv[k]) + c0 * u0[k]
                        yo[k] = v if abs(v) >= tiny else 0.0
                elif c0 != 0.0:
                    for k in range(n):
                        yo[k] = c1 * (yi[k] + dt * lv[k]) + c0 * u0[k]
                else:
                    for k in range(n):
                        yo[k] = c1 * (yi[k] + dt * lv[k])
                _limit(lim, Ys[i + 1], tabs, eps2x, eps2z, gm, m)
        else:  # timestepping._general_step: the terms of each row, summed in their order
            Ys[0] = Uc
            for i in range(ns):
                rate = _rhs(Ys[i], Ls[i], vargs, fargs)
                inflow += dt * bw[i] * rate
                q0, q1 = start[i], start[i + 1]
                for q in range(q0, q1):  # the row's weights, as _general_step makes them
                    wq[q - q0] = wts[q] * dt if bydt[q] else wts[q]
                # term by term over all values (vectorised): per value the same sum,
                # 0 + w_0 a_0 + w_1 a_1 + ..., in the same order as kernels.combine
                yo = Yf[i + 1]
                for q in range(q0, q1):
                    j = src[q]
                    w = wq[q - q0]
                    a = Yf[j] if j >= 0 else Lf[-1 - j]
                    if q == q0:
                        for k in range(n):
                            yo[k] = w * a[k]
                    else:
                        for k in range(n):
                            yo[k] += w * a[k]
                for k in range(n):
                    v = yo[k]
                    yo[k] = v if abs(v) >= tiny else 0.0
                _limit(lim, Ys[i + 1], tabs, eps2x, eps2z, gm, m)
        Uc[...] = Ys[ns]
        t = t_stop if abs(t + dt - t_stop) <= 1e-12 * max(1.0, t_stop) else t + dt
        steps += 1
        nrhs += ns
        inflow_integral += inflow
        # callbacks.admissibility_check, BalanceCallback, SteadyStateCallback
        nan = 0.0  # NaN if any value is NaN or infinite (0 * inf is NaN)
        mlo = np.inf
        mhi = -np.inf
        msum = 0.0
        dsum = 0.0
        mean = tabs[0]
        uc = Uc.reshape((nz * nx, nb))
        uo = Uold.reshape((nz * nx, nb))
        for e in range(nz * nx):
            a = 0.0
            d = 0.0
            for b in range(nb):
                v = uc[e, b]
                nan += 0.0 * v
                a += v * mean[b]
                d += (v - uo[e, b]) * mean[b]
            mlo = min(mlo, a)
            mhi = max(mhi, a)
            msum += a
            dsum += abs(d)
        if not np.isfinite(nan) or mlo < adm_lo or mhi > adm_hi:
            code = 4
            break
        mass = msum * measure
        total = inflow_before + inflow_integral
        scale = max(abs(mass0), abs(mass), abs(total), 1e-300)
        if abs(mass - mass0 - total) / scale > bal_tol:
            code = 3
            break
        rate = dsum * measure / (domain * dt)
        if steady_tol > 0.0 and rate < steady_tol:
            code = 2
            break
        if t >= t_stop * (1.0 - 1e-13):
            code = 1
            break
    return Uc, Uold, t, dt, steps, nrhs, inflow_integral, code


_COMPILED: dict[tuple[str, str], object] = {}
_KERNELS_DIGEST = hashlib.sha1(Path(kernels.__file__).read_bytes()).hexdigest()[:10]


def _compiled(fk: kernels.FluxKernels, pick: str):
    """:func:`_advance` compiled for the flux kernels ``fk`` (``kernels.flux_kernels``) and
    ``pick`` = "serial" or "parallel" (the kernels' copies), memoised and cached on disk."""
    key = (fk.tag, pick)
    if key not in _COMPILED:
        g = dict(globals())
        g.update(
            _vol=getattr(fk.volume_2d, pick),
            _faces=getattr(fk.faces_2d, pick),
            _kb=getattr(kernels.bounds_kernel, pick),
            _kv=getattr(kernels.venkat_2d_kernel, pick),
            _kf=getattr(kernels.venkat_bounds_2d_kernel, pick),
        )
        inline = {"fastmath": _FM, "inline": "always"}
        # numba's disk cache checks this file only: the kernels' source is part of the name
        suffix = f"{fk.tag}_{_KERNELS_DIGEST}_{pick}"
        g["_rhs"] = numba.njit(**inline)(kernels._copy(_rhs, g, suffix))
        g["_limit"] = numba.njit(**inline)(kernels._copy(_limit, g, suffix))
        _COMPILED[key] = numba.njit(fastmath=_FM, cache=True)(kernels._copy(_advance, g, suffix))
    return _COMPILED[key]


class SectionStepper:
    """The compiled loop's fixed arguments for one section, limiter and scheme."""

    def __init__(
        self, semi: Section2D, limiter: str, scheme: str, venkat_K: float = 5.0, lean: bool = True
    ):
        why = unsupported(semi, limiter, scheme)
        if why:
            raise ValueError(why)
        t = semi.tables
        self.semi = semi
        self.lean = False
        if lean and t.p == 0:  # one face point where that is exact (dg/section_lean.py)
            try:
                semi = lean_section(semi)
                self.lean = True
            except ValueError:
                pass
        pick = "parallel" if kernels.threads() > 1 else "serial"
        self.advance_kernel = _compiled(semi._kernels, pick)
        self.vargs = tuple(semi._kvol) + tuple(semi._traces)
        self.fargs = tuple(semi._traces) + tuple(semi._kface)
        k = _kernel_tables(t)
        if "convex" not in k:
            k["convex"] = _convex_check_points(t)
        self.tabs = tuple(
            k[n] for n in ("mean", "slope_x", "slope_z", "one", "lin_x", "lin_z", "Vc", "vcmax")
        )
        # as limiters.stage_limiter / venkat_bounds_limiter_2d choose (p = 0: no limiter)
        code = {"none": _NONE, "bounds": _BOUNDS, "venkat": _VENKAT, "venkat_fused": _VENKAT}
        self.lim = code[limiter] if t.p > 0 else _NONE
        if limiter == "venkat_fused" and t.p > 0 and k["convex"]:
            self.lim = _FUSED
        semi = self.semi
        if semi.ghost_west is not None:  # the inflow means, as runs.compose.make_limiter
            gm = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)
        else:
            gm = np.zeros(semi.nz)
        self.gm = np.ascontiguousarray(np.broadcast_to(gm, (semi.nz,)), dtype=float)
        self.eps2x, self.eps2z = (venkat_K * semi.hx) ** 3, (venkat_K * semi.hz) ** 3
        self.scheme = _scheme_arrays(scheme)
        self.adm = (-1.0, 2.0) if limiter == "none" else (-1e-10, 1.0 + 1e-10)

    def advance(
        self,
        state: State,
        t_stop: float,
        t_end: float,
        dt_max: float,
        nmax: int,
        steady_tol: float,
        balance: tuple[float, float, float],
    ) -> tuple[Array, str]:
        """Up to ``nmax`` steps of ``state`` in place, to ``t_stop`` at most; returns the state
        before the last step and why the loop returned (:data:`RETURN_CODES`)."""
        semi = self.semi
        mode, ns, c0s, c1s, start, src, wts, bydt, bw = self.scheme
        U = np.ascontiguousarray(state.U, dtype=float)
        mass0, inflow_before, bal_tol = balance
        out = self.advance_kernel(
            U, state.t, t_stop, t_end, dt_max, nmax, self.vargs, self.fargs, self.lim,
            self.tabs, self.eps2x, self.eps2z,
            self.gm, mode, ns, c0s, c1s, start, src, wts, bydt, bw, kernels.flush_tiny(),
            float(semi.cell_measure), float(domain_measure(semi)), steady_tol, mass0,
            inflow_before, state.inflow_integral, bal_tol, *self.adm,
        )  # fmt: skip
        Un, Uold, t, dt, steps, nrhs, integral, code = out
        if steps:
            state.U, state.t, state.dt = Un, t, dt
            state.step += steps
            state.rhs_evaluations += nrhs
            state.inflow_integral = integral
        return Uold, RETURN_CODES[code]


def integrate_section(
    semi: Section2D,
    limiter: str,
    U0: Array,
    t0: float,
    t_end: float,
    dt_max: float,
    scheme: str,
    callbacks: Sequence[Callback] = (),
    admissible: Callable[[Array], str] | None = None,
    *,
    venkat_K: float = 5.0,
    chunk: int = 200,
    lean: bool = True,
) -> State:
    """``timestepping.integrate`` for the section with the steps in :func:`_advance`.

    The callbacks see the state after the last step of every chunk (and the state before it):
    at every callback time, after a step where the steady residual of a
    :class:`SteadyStateCallback` among them falls below its tolerance, or the balance of a
    :class:`BalanceCallback` opens, or ``admissible`` could fail, and after ``chunk`` steps
    (fewer, from the second chunk on, where steps are slow: about :data:`CHUNK_SECONDS` of wall
    time per chunk).  How the steps are cut into chunks changes no result.

    ``lean``: at p = 0, the right-hand side of ``section_lean.lean_section`` (one Gauss point
    per face) where that integrates the face fluxes exactly; the same fluxes to round-off, 1.4
    to 1.6 times cheaper (``docs/performance.md``, "Section speed").
    """
    stepper = SectionStepper(semi, limiter, scheme, venkat_K, lean)
    steady_tol = 0.0
    balance = (0.0, 0.0, math.inf)
    for cb in callbacks:
        if isinstance(cb, SteadyStateCallback):
            steady_tol = cb.tol
        if isinstance(cb, BalanceCallback):
            balance = (cb.mass0, cb.inflow_before, cb.tol)
    state = State(U=U0.copy(), t=t0)
    n = chunk
    with callbacks_running(state, callbacks):
        while state.t < t_end * (1.0 - 1e-14) and not state.stop_reason:
            interrupt.check()
            t_stop = min([t_end] + [cb.next_time(state) for cb in callbacks])
            w0, s0 = time.perf_counter(), state.step
            U_old, _ = stepper.advance(state, t_stop, t_end, dt_max, n, steady_tol, balance)
            # about CHUNK_SECONDS per chunk (an interrupt waits for the chunk's end)
            per_step = (time.perf_counter() - w0) / max(state.step - s0, 1)
            n = max(1, min(chunk, int(CHUNK_SECONDS / max(per_step, 1e-9))))
            after_step(state, U_old, callbacks, admissible)
    return state
