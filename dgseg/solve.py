"""Compose a case into a semidiscretisation, run it with callbacks, and write the outputs.

This is the Python API behind ``dgseg run``::

    import dgseg
    case = dgseg.Case.from_toml("cases/fig2a-homogeneous-simple-shear.toml")
    result = dgseg.run(case.replace({"mesh.nx": 80}), outdir="out", quiet=True)
    result.summary["wall_time"], result.phi_at(x, z)

The pieces (``dgseg.dg``) know nothing of TOML; this module is the only place where case keys
become objects.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .case import Case
from .dg.limiters import bounds_limiter, tvb_limiter_1d, tvb_limiter_2d
from .dg.semidiscretisation import Column1D, Section2D
from .dg.tables import eval_basis, gauss, tables_1d, tables_2d
from .dg.timestepping import Callback, SolverDiverged, State, integrate
from .errors import CaseError
from .interrupt import deferred
from .io.xdmf import XdmfSeriesWriter, atomic_write_text
from .physics import bagnold_S, make_flux, make_velocity

Array = np.ndarray


# --------------------------------------------------------------------------------------------
# Composition
# --------------------------------------------------------------------------------------------


def inflow_profile(case: Case):
    """The inflow data phi_in(z) at x = 0 (scene xz).

    Homogeneous: ``phi0``.  Normally graded: species 1 on top, ``phi = 1`` above the interface
    ``z0 = z(psi0)`` with ``psi0 = 1 - phi0`` (so that the species-1 flux fraction is phi0).
    """
    phi0 = case.inflow.phi0
    if case.inflow.kind == "homogeneous":
        return lambda z: np.full(np.shape(z), phi0)
    velocity = make_velocity(case.flow.velocity, case.flow.get("alpha", 0.0))
    z0 = float(velocity.z_of_psi(np.array(1.0 - phi0)))
    return lambda z: np.where(np.asarray(z) > z0, 1.0, 0.0)


def initial_profile(case: Case):
    """Initial fill phi(z): uniform, or species 1 above the interface z = 1 - phi."""
    phi = case.initial.phi
    if case.initial.kind == "uniform":
        return lambda z: np.full(np.shape(z), phi)
    return lambda z: np.where(np.asarray(z) > 1.0 - phi, 1.0, 0.0)


def segregation_number(case: Case):
    """(S, S_of_z): the constant S, or the Bagnold profile S(z) of TBT14 (3.12)."""
    if case.flow.shear_rate == "constant":
        return case.S, None
    m = case.mixture
    M = case.flow.M
    return None, lambda z: bagnold_S(z, m.size_ratio, m.density_ratio, m.a, M)


def build_semidiscretisation(case: Case) -> Column1D | Section2D:
    """Mesh + equation + solver tables for a ``kind = "dg"`` case."""
    flux = make_flux(case.mixture.flux, case.k, case.flow.shear_rate)
    S, S_of_z = segregation_number(case)
    p = case.solver.order
    if case.scene == "z":
        return Column1D(tables_1d(p), case.mesh.nz, flux, S=S, S_of_z=S_of_z)
    return Section2D(
        tables_2d(p),
        case.mesh.nx,
        case.mesh.nz,
        case.mesh.length,
        flux,
        make_velocity(case.flow.velocity, case.flow.alpha),
        inflow_profile(case),
        S=S,
        S_of_z=S_of_z,
    )


def project_initial(semi: Column1D | Section2D, f_of_z) -> Array:
    """L2 projection of an x-independent initial profile, with a fine Gauss rule per element.

    64 points per element resolve a step inside an element to 1/64 of its height; the bounds
    limiter then removes the projection's overshoot.
    """
    t = semi.tables
    Xf, wf = gauss(64)
    if isinstance(semi, Column1D):
        V = eval_basis_1d(t.p, Xf)
        vals = f_of_z(semi.z0[:, None] + semi.h * Xf[None, :])
        U = (vals * wf) @ V @ t.Minv
        bounds_limiter(U, t)
        return U
    # tensor rule: the profile depends on z only, so X can use the coarse rule exactly
    s, w = gauss(t.p + 1)
    X = np.repeat(s, Xf.size)
    Z = np.tile(Xf, s.size)
    W = np.repeat(w, Xf.size) * np.tile(wf, s.size)
    V = eval_basis_2d(t.p, X, Z)
    vals = f_of_z(semi.z0[:, None] + semi.hz * Z[None, :])  # (nz, npts)
    col = (vals * W) @ V @ t.Minv  # (nz, nb)
    U = np.repeat(col[:, None, :], semi.nx, axis=1)
    bounds_limiter(U, t)
    return U


def eval_basis_1d(p: int, X: Array) -> Array:
    """Line basis values (npts, nb) at reference points X."""
    from .dg.tables import _line_element

    return eval_basis(_line_element, p, np.atleast_2d(X))[0]


def eval_basis_2d(p: int, X: Array, Z: Array) -> Array:
    """Square basis values (npts, nb) at reference points (X, Z)."""
    from .dg.tables import _quad_element

    return eval_basis(_quad_element, p, np.vstack([X, Z]))[0]


def line_limiter(case: Case, t, h: float):
    """The stage limiter of ``solver.limiter`` on a line mesh of element size ``h``, followed
    by the bounds limiter (the column, and the psi mesh of the steady mode)."""
    kind = case.solver.limiter
    if kind == "none":
        return lambda U: 0
    if kind == "bounds":
        return lambda U: bounds_limiter(U, t)
    if kind == "tvb":
        M = case.solver.tvb_M
        return lambda U: tvb_limiter_1d(U, t, h, M) + bounds_limiter(U, t)
    from .dg.smooth_limiter import venkat_limiter_1d

    K = case.solver.venkat_K
    return lambda U: venkat_limiter_1d(U, t, h, K) + bounds_limiter(U, t)


def make_limiter(case: Case, semi: Column1D | Section2D):
    """The stage limiter named by ``solver.limiter`` (see ``dg/limiters.py``)."""
    if isinstance(semi, Column1D):
        return line_limiter(case, semi.tables, semi.h)
    t = semi.tables
    kind = case.solver.limiter
    if kind == "none":
        return lambda U: 0
    if kind == "bounds":
        return lambda U: bounds_limiter(U, t)
    means = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)  # the inflow as x-neighbour
    if kind == "tvb":
        M = case.solver.tvb_M
        return lambda U: tvb_limiter_2d(U, t, semi.hx, semi.hz, M, means) + bounds_limiter(U, t)
    from .dg.smooth_limiter import venkat_limiter_2d

    K = case.solver.venkat_K
    return lambda U: venkat_limiter_2d(U, t, semi.hx, semi.hz, K, means) + bounds_limiter(U, t)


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


def mass(semi: Column1D | Section2D, U: Array) -> float:
    """Species-1 volume ``int phi`` over the domain."""
    return float((U @ semi.tables.mean).sum() * semi.cell_measure)


def domain_measure(semi: Column1D | Section2D) -> float:
    """Area (length) of the domain."""
    return 1.0 if isinstance(semi, Column1D) else semi.length


def admissibility_check(semi: Column1D | Section2D, limiter: str):
    """Divergence test after every step: NaN/Inf anywhere, or a cell mean far outside [0, 1].

    With a bounds limiter the means stay in [0, 1] below the stable CFL (Zhang & Shu 2010); the
    limiter clips means that leave it, which :class:`BalanceCallback` then sees as lost mass.
    Without a limiter, means beyond [-1, 2] can only come from an unstable step.
    """
    t = semi.tables
    lo_ok, hi_ok = (-1.0, 2.0) if limiter == "none" else (-1e-10, 1.0 + 1e-10)

    def check(U: Array) -> str:
        if not np.all(np.isfinite(U)):
            return "the solution is not finite (NaN/Inf): reduce solver.cfl to 1 or below"
        m = U @ t.mean
        lo, hi = float(m.min()), float(m.max())
        if lo < lo_ok or hi > hi_ok:
            return (
                f"a cell mean left [0, 1] (min {lo:.3g}, max {hi:.3g}): the time step is above "
                "the stable limit, reduce solver.cfl to 1 or below"
            )
        return ""

    return check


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
        scale = max(abs(self.mass0), abs(m), abs(inflow), 1e-300)
        defect = abs(m - self.mass0 - inflow) / scale
        if defect > self.tol:
            state.stop_reason = "diverged"
            raise SolverDiverged(
                f"at t = {state.t:.6g} (step {state.step}): the species-1 balance is off by "
                f"{defect:.2e} (relative): the time step is above the stable limit, reduce "
                "solver.cfl to 1 or below"
            )
        return False


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------


@dataclass
class OutputMesh:
    """Discontinuous output mesh: every element cut into nsub x nsub sub-cells, own points."""

    points: Array
    cells: Array
    V: Array  # (points per element, nb): basis at the sub-cell nodes

    def values(self, U: Array) -> Array:
        """phi at the output points (element by element)."""
        nb = self.V.shape[1]
        return (U.reshape(-1, nb) @ self.V.T).ravel()


def output_mesh(semi: Column1D | Section2D, nsub: int) -> OutputMesh:
    """Sub-cell mesh for faithful pictures of high-order, discontinuous solutions."""
    Xs = np.linspace(0.0, 1.0, nsub + 1)
    n1 = nsub + 1
    if isinstance(semi, Column1D):
        V = eval_basis_1d(semi.tables.p, Xs)
        z = (semi.z0[:, None] + semi.h * Xs[None, :]).ravel()
        pts = np.column_stack([z, np.zeros_like(z), np.zeros_like(z)])
        local = np.column_stack([np.arange(nsub), np.arange(1, n1)])
        cells = (np.arange(semi.nz)[:, None, None] * n1 + local[None]).reshape(-1, 2)
        return OutputMesh(pts, cells, V)
    X = np.repeat(Xs, n1)  # X slow
    Z = np.tile(Xs, n1)
    V = eval_basis_2d(semi.tables.p, X, Z)
    xe = semi.x0[None, :, None] + semi.hx * X[None, None, :]
    ze = semi.z0[:, None, None] + semi.hz * Z[None, None, :]
    xe, ze = np.broadcast_arrays(xe, ze)
    pts = np.column_stack([xe.ravel(), ze.ravel(), np.zeros(xe.size)])
    i, j = np.meshgrid(np.arange(nsub), np.arange(nsub), indexing="ij")
    a = (i * n1 + j).ravel()  # node (i, j) -> X index i, Z index j
    local = np.column_stack([a, a + n1, a + n1 + 1, a + 1])  # counter-clockwise in (x, z)
    ne = semi.nx * semi.nz
    cells = (np.arange(ne)[:, None, None] * n1 * n1 + local[None]).reshape(-1, 4)
    return OutputMesh(pts, cells, V)


class SaveCallback(Callback):
    """Write the state every ``every`` time units (and at the end) to XDMF/HDF5 and JSON."""

    def __init__(
        self, writer: XdmfSeriesWriter, omesh: OutputMesh, every: float, t_end: float, on_save
    ):
        self.t_end = t_end
        self.writer = writer
        self.omesh = omesh
        self.every = every
        self.on_save = on_save
        self.last_saved = -math.inf

    def _save(self, state: State) -> None:
        # the step and its record for the JSON together: an interrupt cannot fall in between
        with deferred():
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
        dm = np.abs((state.U - U_old) @ t.mean).sum() * self.semi.cell_measure
        self.rate = float(dm / (domain_measure(self.semi) * state.dt))
        if self.tol > 0.0 and self.rate < self.tol:
            self.steady = True
            state.stop_reason = "steady"
            return True
        return False


class ProgressCallback(Callback):
    """Print simulated time, steps, wall time and the estimated time left every few seconds."""

    def __init__(self, t_end: float, interval: float = 2.0, stream=None, may_stop_early=False):
        import sys

        self.t_end = t_end
        self.bound = "<=" if may_stop_early else "~"  # a steady-state stop can come sooner
        self.interval = interval
        self.stream = stream or sys.stderr
        self.last = 0.0

    def initialize(self, state: State) -> None:  # noqa: D102
        self.t0 = state.t
        self.last = time.perf_counter()

    def after_step(self, state: State, U_old: Array) -> bool:  # noqa: D102
        now = time.perf_counter()
        if now - self.last >= self.interval:
            self.last = now
            frac = (state.t - self.t0) / max(self.t_end - self.t0, 1e-300)
            eta = state.wall * (1.0 - frac) / frac if frac > 0 else math.inf
            print(
                f"  t = {state.t:.4g} / {self.t_end:.4g} ({100 * frac:.0f}%)  steps {state.step}"
                f"  wall {state.wall:.1f} s  left {self.bound}{eta:.0f} s",
                file=self.stream,
                flush=True,
            )
        return False


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


@dataclass
class Result:
    """What a run gives back: the summary (the JSON), the final coefficients and the pieces."""

    summary: dict[str, Any]
    U: Array
    semi: Any
    case: Case
    paths: dict[str, Path] = field(default_factory=dict)

    def phi_at_points(self, x: Array | None, z: Array) -> Array:
        """Evaluate the final DG solution at physical points (x ignored for scene z)."""
        return evaluate(self.semi, self.U, x, z)


def evaluate(semi: Column1D | Section2D, U: Array, x: Array | None, z: Array) -> Array:
    """Point values of a DG solution (points on element faces take the element above/right)."""
    z = np.asarray(z, dtype=float)
    if isinstance(semi, Column1D):
        j = np.clip((z / semi.h).astype(int), 0, semi.nz - 1)
        Z = z / semi.h - j
        out = np.empty(z.shape)
        for jj in np.unique(j):
            sel = j == jj
            out[sel] = eval_basis_1d(semi.tables.p, Z[sel]) @ U[jj]
        return out
    x = np.asarray(x, dtype=float)
    x, z = np.broadcast_arrays(x, z)
    i = np.clip((x / semi.hx).astype(int), 0, semi.nx - 1)
    j = np.clip((z / semi.hz).astype(int), 0, semi.nz - 1)
    X = (x / semi.hx - i).ravel()
    Z = (z / semi.hz - j).ravel()
    V = eval_basis_2d(semi.tables.p, X, Z)
    return np.einsum("pb,pb->p", V, U[j.ravel(), i.ravel()]).reshape(x.shape)


def midpoint_grid(semi: Column1D | Section2D, n: int) -> tuple[Array | None, Array]:
    """Midpoints of n sub-cells per element edge, as 1-D arrays x (None for scene z) and z."""
    s = (np.arange(n) + 0.5) / n
    if isinstance(semi, Column1D):
        return None, (semi.z0[:, None] + semi.h * s).ravel()
    return (semi.x0[:, None] + semi.hx * s).ravel(), (semi.z0[:, None] + semi.hz * s).ravel()


def phi_range(semi: Column1D | Section2D, U: Array) -> tuple[float, float]:
    """Min and max of phi over the check points (quadrature and face points) of all elements."""
    vals = U @ semi.tables.Vc.T
    return float(vals.min()), float(vals.max())


def output_paths(case: Case, outdir: Path) -> dict[str, Path]:
    """The files a run writes."""
    name = case.name
    return {k: outdir / f"{name}.{k}" for k in ("xdmf", "h5", "json")}


def prepare_outdir(case: Case, outdir: Path, force: bool, restart: bool = False) -> dict:
    """Create the output directory; refuse to overwrite outputs unless ``force``."""
    paths = output_paths(case, outdir)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise CaseError(
            "output directory", str(outdir), f"cannot be created ({e.strerror})"
        ) from None
    if not os.access(outdir, os.W_OK):
        raise CaseError("output directory", str(outdir), "is not writable")
    existing = [p for p in paths.values() if p.exists()]
    if existing and not (force or restart):
        raise CaseError("output", str(existing[0]), "exists already: use --force to overwrite it")
    if restart and not paths["h5"].exists():
        raise CaseError("--restart", str(paths["h5"]), "no earlier run to continue from")
    return paths


def machine_info() -> dict[str, Any]:
    """CPU and library versions, recorded in every JSON output."""
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import scipy
    import skfem

    return {
        "cpu": cpu,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "scikit-fem": skfem.__version__ if hasattr(skfem, "__version__") else "?",
    }


@dataclass
class Summary:
    """What a run of another kind gives back: its JSON summary and output paths."""

    summary: dict[str, Any]
    paths: dict[str, Path] = field(default_factory=dict)


def run_case(
    case: Case,
    outdir: str | os.PathLike = "out",
    *,
    force: bool = False,
    quiet: bool = False,
    restart: bool = False,
    scheduler: str | None = None,
) -> Result | Summary:
    """Run a case of any kind, as ``dgseg run`` does: DG (:func:`run`), exact, DEM or sweep.

    Every result has ``.summary`` (the JSON document written next to the outputs).
    """
    outdir = Path(outdir)
    if restart and case.kind != "dg":
        raise CaseError("--restart", case.kind, "only for kind = 'dg' cases")
    if scheduler is not None and case.kind != "sweep":
        raise CaseError("--scheduler", scheduler, "only for kind = 'sweep' cases")
    if case.kind == "exact":
        from .exact_run import run_exact

        return run_exact(case, outdir, force=force)
    if case.kind in ("dpm", "sweep"):
        from . import dpm

        doc = case.data["_input"]
        if case.kind == "dpm":
            return Summary(dpm.run_dpm_case(doc, outdir, force=force, quiet=quiet))
        return Summary(
            dpm.run_sweep_case(doc, outdir, force=force, quiet=quiet, scheduler=scheduler)
        )
    return run(case, outdir, force=force, quiet=quiet, restart=restart)


def run(
    case: Case,
    outdir: str | os.PathLike = "out",
    *,
    force: bool = False,
    quiet: bool = False,
    restart: bool = False,
    write: bool = True,
) -> Result:
    """Run a ``kind = "dg"`` case and write ``NAME.xdmf``, ``NAME.h5`` and ``NAME.json``.

    ``write = False`` runs in memory only (tests, refinement studies).  ``restart`` continues
    from the last saved step of an earlier run of the same case in ``outdir``.
    """
    if case.kind != "dg":
        raise CaseError("kind", case.kind, "dgseg.run takes kind = 'dg' cases")
    if case.time.mode == "steady":
        from .steady import run_steady

        return run_steady(case, outdir, force=force, quiet=quiet, write=write)
    outdir = Path(outdir)
    paths = prepare_outdir(case, outdir, force, restart) if write else {}
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, initial_profile(case))
    t0 = 0.0
    summary: dict[str, Any] = {
        "version": __version__,
        "case": case.to_dict(),
        "status": "running",
        "dofs": semi.ndofs,
        "dt": None,
        "machine": machine_info(),
    }
    omesh = output_mesh(semi, case.output.subcells)
    callbacks: list[Callback] = []
    mass0 = mass(semi, U0)
    inflow_before = 0.0
    if write:
        if restart:
            writer = XdmfSeriesWriter(outdir, case.name, omesh.points, omesh.cells, restart=True)
            U0, t0, mass0, inflow_before = _restart_state(paths, writer, semi)
        else:
            writer = XdmfSeriesWriter(
                outdir, case.name, omesh.points, omesh.cells, attrs={"dgseg": __version__}
            )

    dt = output_aligned_step(case.solver.cfl * semi.stable_dt(), case.output.every)
    summary["dt"] = dt if math.isfinite(dt) else None
    steady_cb = SteadyStateCallback(semi, case.time.steady_tol)
    state_box: dict[str, State] = {}

    def fill_summary(state: State, status: str) -> None:
        lo, hi = phi_range(semi, state.U)
        m = mass(semi, state.U)
        inflow = inflow_before + state.inflow_integral
        scale = max(abs(mass0), abs(m), abs(inflow), 1e-300)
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
            mass_balance=abs(m - mass0 - inflow) / scale,
            steady=steady_cb.steady,
            steady_rate=steady_cb.rate if math.isfinite(steady_cb.rate) else None,
            saved_steps=len(writer.steps) if write else 0,
        )

    def on_save(state: State) -> None:
        # a snapshot: the State object itself keeps changing after this step
        state_box["s"] = dataclasses.replace(state, U=state.U.copy())
        fill_summary(state, "running")
        summary["mass_integral_at_save"] = {
            "time": state.t,
            "mass": mass(semi, state.U),
            "inflow": inflow_before + state.inflow_integral,
        }
        atomic_write_text(paths["json"], json.dumps(summary, indent=2, default=float))

    if write:
        callbacks.append(SaveCallback(writer, omesh, case.output.every, case.time.end, on_save))
    callbacks.append(steady_cb)
    callbacks.insert(0, BalanceCallback(semi, mass0, inflow_before))
    if not quiet:
        callbacks.append(ProgressCallback(case.time.end, may_stop_early=case.time.steady_tol > 0.0))
    limiter = make_limiter(case, semi)
    status = "completed"
    final: State | None = None
    try:
        final = integrate(
            U0,
            t0,
            case.time.end,
            dt,
            semi.rhs,
            limiter,
            case.solver.integrator,
            callbacks,
            admissible=admissibility_check(semi, case.solver.limiter),
        )
    except SolverDiverged as e:
        status = "diverged"
        summary["message"] = str(e)
        raise
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except Exception as e:  # e.g. a full disk: say so in the JSON, keep what was saved
        status = "failed"
        summary["message"] = f"{type(e).__name__}: {e}"
        raise
    finally:
        st = final or state_box.get("s")
        if st is not None and write:
            fill_summary(st, status)
            if status != "completed":
                summary["stopped_at"] = st.t
            try:
                atomic_write_text(paths["json"], json.dumps(summary, indent=2, default=float))
            except OSError:
                pass  # the disk may be full; the HDF5/XDMF files stay consistent
    if not write:
        fill_summary(final, status)
    if case.compare == "exact":
        from .exact_run import errors_against_exact

        summary.update(errors_against_exact(case, semi, final.U, final.t))
        if write:
            atomic_write_text(paths["json"], json.dumps(summary, indent=2, default=float))
    return Result(summary, final.U, semi, case, paths)


def _restart_state(paths, writer: XdmfSeriesWriter, semi) -> tuple[Array, float, float, float]:
    """Coefficients and time of the last saved step of an earlier run, and its mass record."""
    import h5py

    if not writer.steps:
        raise CaseError("--restart", str(paths["h5"]), "holds no saved step")
    last = len(writer.steps) - 1
    with h5py.File(paths["h5"], "r") as f:
        U = f[f"raw/{last:06d}/coefficients"][()]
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
    return U, writer.steps[-1][0], mass0, inflow
