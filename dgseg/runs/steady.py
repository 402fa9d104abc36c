"""``[time] mode = "steady"``: the steady state of a scene-xz case by marching in x.

The steady law ``(u phi)_x - (S F(phi))_z = 0`` becomes ``phi_x + (-S(z(psi)) F(phi))_psi = 0`` in
the depth-integrated coordinate ``psi = int_0^z u`` (``dgseg.dg.marching``, ``docs/steady.md``):
x plays the role of time, the inflow profile at x = 0 is the initial condition, and the same DG
machinery as the time-dependent solver (``tables_1d``, the Godunov flux, the TVB and Zhang-Shu
limiters, ``ssp_step`` through ``integrate``) advances it from x = 0 to x = length.  There is no
time and no approach to the steady state: the slow layers near the base (u -> 0 for alpha = 0
and for the Bagnold profile), which set how long the time-dependent run takes, cost nothing
extra here.

The marched solution is sampled at the Gauss points in x of the case's 2-D mesh (the march lands
on them) and L2-projected onto the same Q_p elements, (nz, nx, nb) coefficients, so that
:meth:`dgseg.io.outputs.Result.phi_at_points`, the XDMF/HDF5 writer and whatever reads a
time-dependent run work unchanged.  The projection of a shock overshoots; the Zhang-Shu scaling
(which keeps the cell means) brings it back into [0, 1] as the time-dependent run's limiter does.

Outputs are those of the transient run (``runs/transient.py``) with one step (written at time
0.0, as the exact steady solutions of ``runs/exact.py`` are): ``NAME.xdmf``, ``NAME.h5``
(``raw/000000/coefficients`` plus the march itself: ``psi_faces``, ``march_x``,
``march_coefficients``) and ``NAME.json`` with every key the transient run writes.  Their
steady-mode meaning: ``steps``/``rhs_evaluations`` count x-steps, ``final_time`` is 0.0,
``mass_balance`` is ``|int phi dpsi (x = L) - int phi dpsi (x = 0)|`` relative (the species-1
flux, conserved by the march), ``mass_initial = mass_final`` is ``int phi dx dz`` of the
projection and ``boundary_inflow = 0`` (no time elapses), so a transient ``--restart`` from a
steady output keeps a consistent balance; ``steady_rate`` is None (no time step) and
``residual_2d`` the mean |d phi/dt| of the 2-D scheme at the projection.

With ``[mesh] levels > 0`` the march runs on an adapted psi mesh (:func:`march_x_adaptive`,
``dg/adaptive_march.py``, ``docs/steady.md`` section 6): a binary tree over ``nz`` equal psi
elements, refined where the ``[adapt]`` indicator sees the shocks (points in psi) and coarsened
behind them as x advances.  The written field is then the march on its own x-z mesh
(:func:`march_field`, ``dg/march_mesh.py``: one column per station, the leaves of its tree mapped
to z, the level as a cell field), and :meth:`SteadyResult.phi_at_points` answers from it; the
projection onto the ``nx x nz`` mesh (each station evaluated on its own psi mesh) stays in
``Result.U`` and ``raw/000000/coefficients``.  The raw step adds every station's state and tree
(:func:`adaptive_raw`) and the JSON the psi element counts (:func:`adaptive_summary`).  With a
psi-dependent S the default ``[adapt]`` thresholds are 10x lower (:func:`march_thresholds`).
``levels = 0`` takes the fixed psi meshes above, unchanged.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..case import Case
from ..dg.adapt import Tree
from ..dg.adaptive_column import INDICATORS, marks_from_indicator
from ..dg.adaptive_march import (
    AdaptivePsiMarch1D,
    PsiStations,
    evaluate_on_tree,
    initial_march_mesh,
)
from ..dg.callbacks import AdaptCallback, ProgressCallback, StationsCallback, admissibility_check
from ..dg.fields import eval_basis_1d, eval_basis_2d, mass, output_mesh, phi_range
from ..dg.limiters import bounds_limiter
from ..dg.march_mesh import MarchField
from ..dg.marching import PsiMarch1D, graded_faces, mapped_faces, uniform_faces
from ..dg.semidiscretisation import Section2D
from ..dg.tables import cfl_coefficient, gauss, tables_1d
from ..dg.timestepping import Callback, State, integrate, ssp_step, step_factor
from ..errors import CaseError
from ..io.outputs import Result, element_counts, new_summary, prepare_outdir, write_summary
from ..io.progress import Progress
from ..io.xdmf import XdmfSeriesWriter
from .compose import (
    build_semidiscretisation,
    inflow_profile,
    limiter_for,
    make_limiter,
    with_subcell,
)

Array = np.ndarray

PSI_MESHES = ("graded", "mapped", "uniform")
GRADED_FLOOR = 8  # graded mesh: no element shorter than 1 / (GRADED_FLOOR * n) in psi
# adapted march with a psi-dependent S (the Bagnold shear rate): the [adapt] thresholds'
# defaults times this, unless the case sets adapt.refine or adapt.coarsen (docs/steady.md
# section 6: at the column's thresholds the error stops following the uniform mesh's from L = 4)
VARYING_S_THRESHOLD_SCALE = 0.1


@dataclass
class March:
    """A finished x-march: the psi discretisation, the states at the stations and counters."""

    march: PsiMarch1D | AdaptivePsiMarch1D
    x: Array  # (nst,) stations (the Gauss points in x of the 2-D mesh), ascending
    states: Array | list[Array]  # (nst, n, nb) at the stations; adapted: one (n_k, nb) each
    U_end: Array  # (n, nb) coefficients at x = length
    dx: float
    steps: int
    rhs_evaluations: int
    wall: float
    flux_in: float
    flux_out: float
    trees: list[Tree] | None = None  # adapted march: the psi mesh of every station
    elements_max: int = 0  # adapted march: most psi elements at once, and their DOFs
    dofs_max: int = 0


def psi_discretisation(
    case: Case, semi: Section2D, psi_mesh: str = "graded", refine: int = 1
) -> PsiMarch1D:
    """The 1-D DG discretisation on psi for a scene-xz case (same flux, S, degree).

    ``n = refine * nz`` elements at most.  ``psi_mesh``:

    * ``"mapped"``: the faces are psi of the z faces of the case's mesh (each row cut into
      ``refine``): the z resolution of the time-dependent solver everywhere.  Where u -> 0 at
      the base the elements shrink like ``hz**2`` in psi, and they set the x-step (72 000 steps
      for figure 2(a) on 160 x 60).
    * ``"graded"`` (default): the mapped faces, with rows merged from the base up until no
      element is shorter than ``1 / (8 n)``: as accurate as mapped (figure 2(e), 80 x 30: L1
      error 0.0128 against a fine reference vs 0.0131 mapped) with at most 8x the x-steps of
      the uniform mesh.
    * ``"uniform"``: n equal elements in psi, the fewest x-steps; for constant S as accurate as
      the others, but coarse in z near the base (``z ~ sqrt(psi)``), which the slow Bagnold
      segregation exposes (error 0.032 in the same test).
    """
    if psi_mesh not in PSI_MESHES:
        raise ValueError(f"psi_mesh must be one of {PSI_MESHES}, got {psi_mesh!r}")
    if refine < 1:
        raise ValueError(f"refine must be a positive integer, got {refine}")
    n = semi.nz * refine
    z_faces = np.linspace(0.0, 1.0, n + 1)
    if psi_mesh == "mapped":
        faces = mapped_faces(z_faces, semi.velocity.psi)
    elif psi_mesh == "graded":
        faces = graded_faces(z_faces, semi.velocity.psi, 1.0 / (GRADED_FLOOR * n))
    else:
        faces = uniform_faces(n)
    tables = tables_1d(semi.tables.p)
    if semi.S_of_z is None:
        return with_subcell(case, PsiMarch1D(tables, faces, semi.flux, S=semi.S))
    S_of_z, z_of_psi = semi.S_of_z, semi.velocity.z_of_psi
    march = PsiMarch1D(tables, faces, semi.flux, S_of_psi=lambda psi: S_of_z(z_of_psi(psi)))
    return with_subcell(case, march)


def march_limiter(case: Case, march: PsiMarch1D):
    """The stage limiter of ``solver.limiter`` on the psi mesh, followed by the bounds limiter.

    The length scale of the TVB threshold ``M h**2`` and of the smooth limiter's
    ``eps**2 = (K h)**3`` is ``h = 1 / n`` (n psi elements): the z row height of the case's mesh
    on the mapped mesh, where neighbouring means differ as much as in the 2-D solver's z
    direction, and the element length on the uniform one.
    """
    return limiter_for(case, march.tables, 1.0 / march.n)


def _integrate_march(
    case: Case,
    march: PsiMarch1D | AdaptivePsiMarch1D,
    U0: Array,
    limit,
    rec: StationsCallback | PsiStations,
    more: list[Callback],
    n_stations: int,
    quiet: bool,
) -> tuple[State, float, float]:
    """The x-march of :func:`march_x` and :func:`march_x_adaptive` from ``U0`` to
    ``case.mesh.length``: the step, ``integrate`` with the station recorder ``rec`` first, then
    ``more`` and the progress line; returns the final state, the step dx and the wall time."""
    # the scheme's step (timestepping.STEP_FACTORS; 1 for ssprk3) times the user's fraction
    dx = case.solver.cfl * step_factor(case.solver.integrator, march.tables.p) * march.stable_dx()
    if not math.isfinite(dx):  # no segregation: phi(x, psi) = phi_in(psi)
        dx = case.mesh.length
    callbacks: list[Callback] = [rec, *more]
    if not quiet:
        callbacks.append(ProgressCallback(Progress(case.mesh.length, label="x")))
    t0 = time.perf_counter()
    final = integrate(
        U0,
        0.0,
        case.mesh.length,
        dx,
        march.rhs,
        limit,
        case.solver.integrator,
        callbacks,
        admissible=admissibility_check(march.means, case.solver.limiter, case.solver.cfl),
    )
    wall = time.perf_counter() - t0
    if len(rec.states) != n_stations:
        raise RuntimeError(f"march recorded {len(rec.states)} of {n_stations} stations")
    return final, dx, wall


def march_x(
    case: Case,
    semi: Section2D,
    stations: Array,
    *,
    psi_mesh: str = "graded",
    refine: int = 1,
    quiet: bool = True,
) -> March:
    """March the inflow profile from x = 0 to ``case.mesh.length``, landing on ``stations``."""
    march = psi_discretisation(case, semi, psi_mesh, refine)
    phi_in = inflow_profile(case)
    z_of_psi = semi.velocity.z_of_psi
    U0 = march.project(lambda psi: phi_in(z_of_psi(psi)))
    limit = march_limiter(case, march)
    limit(U0)  # the projection of a step overshoots
    rec = StationsCallback(stations)
    final, dx, wall = _integrate_march(case, march, U0, limit, rec, [], len(stations), quiet)
    return March(
        march=march,
        x=np.asarray(stations, dtype=float),
        states=np.stack(rec.states),
        U_end=final.U,
        dx=dx,
        steps=final.step,
        rhs_evaluations=final.rhs_evaluations,
        wall=wall,
        flux_in=march.flux_integral(U0),
        flux_out=march.flux_integral(final.U),
    )


def adaptive_psi_discretisation(
    case: Case, semi: Section2D, refine: int = 1, levels: int | None = None
) -> AdaptivePsiMarch1D:
    """The psi discretisation of an adapted march (``dg/adaptive_march.py``): a binary tree
    over ``refine * nz`` equal psi elements, halved up to ``levels`` (default
    ``case.mesh.levels``) times; same flux, S and degree as :func:`psi_discretisation`."""
    if refine < 1:
        raise ValueError(f"refine must be a positive integer, got {refine}")
    L = case.mesh.get("levels", 0) if levels is None else levels
    tables = tables_1d(semi.tables.p)
    n = semi.nz * refine
    if semi.S_of_z is None:
        return AdaptivePsiMarch1D(tables, n, L, semi.flux, S=semi.S)
    S_of_z, z_of_psi = semi.S_of_z, semi.velocity.z_of_psi
    return AdaptivePsiMarch1D(tables, n, L, semi.flux, S_of_psi=lambda psi: S_of_z(z_of_psi(psi)))


def march_thresholds(case: Case, semi: Section2D) -> tuple[float, float]:
    """``(refine, coarsen)`` of the adapted march: those of ``[adapt]``, except that with a
    psi-dependent S (Bagnold) and neither key given in the case, the defaults times
    :data:`VARYING_S_THRESHOLD_SCALE`.

    Why: there most of the field is smooth (only the lower shock is a jump, ``docs/steady.md``
    section 4) and its mean jumps stay below the column's threshold 0.02, so the jump indicator
    leaves it coarse; measured on figure 2(e) (``benchmarks/adaptive_march.py``, 15 psi elements,
    L = 5): L1 3.44e-3 at the column's thresholds, 1.70e-3 at 10x lower ones, against 1.61e-3 on
    the uniform psi mesh of the same finest h (480 elements; the adapted one holds 111 at most).
    A given threshold is the user's choice and is kept."""
    a = case.adapt
    given = case.data.get("_input", {}).get("adapt", {}) or {}
    if semi.S_of_z is None or "refine" in given or "coarsen" in given:
        return float(a.refine), float(a.coarsen)
    return a.refine * VARYING_S_THRESHOLD_SCALE, a.coarsen * VARYING_S_THRESHOLD_SCALE


def march_marks(case: Case, semi: Section2D):
    """``(march, U) -> marks`` of the adapted march: the ``[adapt]`` indicator against
    :func:`march_thresholds` (``dg.adaptive_column.marks_from_indicator``, as the column)."""
    indicator = INDICATORS[case.adapt.indicator]
    refine, coarsen = march_thresholds(case, semi)
    return lambda semi_, U: marks_from_indicator(indicator(semi_, U), refine, coarsen)


def march_x_adaptive(
    case: Case,
    semi: Section2D,
    stations: Array,
    *,
    refine: int = 1,
    levels: int | None = None,
    quiet: bool = True,
) -> March:
    """:func:`march_x` on an adapted psi mesh (``[mesh] levels``, ``[adapt]``).

    The inflow profile is projected on a mesh refined for it and for the shocks the first
    x-steps make (``adaptive_march.initial_march_mesh``: up to ``levels`` rounds), then the march
    adapts every ``adapt.every`` x-steps (``AdaptCallback``, steps counted from x = 0) with the
    indicator and thresholds of ``[adapt]`` (:func:`march_marks`: as the column, with 10x lower
    default thresholds where S depends on psi).
    The step is that of the finest element the tree may hold (``dg/adaptive_march.py``); the
    state and its mesh are kept at every station.
    """
    march = adaptive_psi_discretisation(case, semi, refine, levels)
    phi_in = inflow_profile(case)
    z_of_psi = semi.velocity.z_of_psi
    marks = march_marks(case, semi)
    limit = make_limiter(case, march)  # thresholds per element, read from the current mesh
    scheme = case.solver.integrator
    fraction = (
        case.solver.cfl * step_factor(scheme, march.tables.p) * cfl_coefficient(march.tables.p)
    )

    def trial(U: Array, dx: float) -> Array:
        return ssp_step(U, dx, march.rhs, limit, scheme)[0]

    U0 = initial_march_mesh(march, lambda psi: phi_in(z_of_psi(psi)), marks, trial, fraction, limit)
    flux_in = march.flux_integral(U0)
    rec = PsiStations(march, stations)
    adapt_cb = AdaptCallback(march, marks, case.adapt.every, math.inf)  # counts x-steps
    # stations first (each kept state on the tree it is kept with), then the adaptation
    final, dx, wall = _integrate_march(
        case, march, U0, limit, rec, [adapt_cb], len(stations), quiet
    )
    return March(
        march=march,
        x=np.asarray(stations, dtype=float),
        states=rec.states,
        U_end=final.U,
        dx=dx,
        steps=final.step,
        rhs_evaluations=final.rhs_evaluations,
        wall=wall,
        flux_in=flux_in,
        flux_out=march.flux_integral(final.U),
        trees=rec.trees,
        elements_max=march.elements_max,
        dofs_max=adapt_cb.dofs_max,
    )


def station_values(m: March, psi: Array) -> Array:
    """phi of the march at every station and the points psi, (nst, npts)."""
    if m.trees is None:
        mar = m.march
        j = np.clip(np.searchsorted(mar.faces, psi, side="right") - 1, 0, mar.n - 1)
        X = np.clip((psi - mar.psi0[j]) / mar.h[j], 0.0, 1.0)
        V1 = eval_basis_1d(mar.tables.p, X)  # (npts, nb1)
        return np.einsum("pb,spb->sp", V1, m.states[:, j, :])
    p = m.march.tables.p
    return np.stack(
        [evaluate_on_tree(tr, U, p, psi) for tr, U in zip(m.trees, m.states, strict=True)]
    )


def x_quadrature(semi: Section2D, nqx: int) -> tuple[Array, Array, Array]:
    """Gauss points and weights on [0, 1] and the physical stations (nx * nqx,), ascending."""
    sx, wx = gauss(nqx)
    xs = (semi.x0[:, None] + semi.hx * sx[None, :]).ravel()
    return sx, wx, xs


def project_to_section(
    semi: Section2D, m: March, sx: Array, wx: Array, nqz: int = 16, limit: bool = True
) -> Array:
    """L2 projection of the marched phi(x, psi(z)) onto the Q_p elements of ``semi``.

    Tensor Gauss rule: the ``nqx`` stations per element in x (where the march stopped) times
    ``nqz`` points per row in z (the psi-element containing each is found once).  ``limit``
    applies the Zhang-Shu scaling into [0, 1] (cell means unchanged).
    """
    t = semi.tables
    nqx = sx.size
    sz, wz = gauss(nqz)
    z = (semi.z0[:, None] + semi.hz * sz[None, :]).ravel()  # (nz * nqz,)
    psi = semi.velocity.psi(z)
    vals = station_values(m, psi)  # (nst, npts)
    f = vals.reshape(semi.nx, nqx, semi.nz, nqz).transpose(2, 0, 1, 3)
    f = f.reshape(semi.nz, semi.nx, nqx * nqz)
    V2 = eval_basis_2d(t.p, np.repeat(sx, nqz), np.tile(sz, nqx))
    W = np.repeat(wx, nqz) * np.tile(wz, nqx)
    U = (f * W) @ V2 @ t.Minv
    if limit:
        bounds_limiter(U, t)
    return U


def adaptive_summary(m: March) -> dict[str, Any]:
    """The JSON keys of an adapted march: the psi mesh at x = length (``psi_elements``), the
    most psi elements and DOFs at once over the march, the psi elements at every station and
    the deepest level reached.  ``elements_final``/``elements_max``/``dofs_max`` stay those of
    the 2-D output mesh (what the XDMF file holds)."""
    return {
        "psi_mesh": "adaptive",
        "psi_elements_max": int(m.elements_max),
        "psi_dofs_max": int(m.dofs_max),
        "psi_elements_per_station": [int(t.n) for t in m.trees],
        "psi_level_max": int(max(int(t.level.max()) for t in m.trees)),
    }


def adaptive_raw(m: March) -> dict[str, Array]:
    """The adapted march in the raw step: the stations' states one after the other
    (``march_coefficients``, (sum n_k, nb)), station k's rows ``march_offsets[k]`` to
    ``march_offsets[k + 1]``, and their trees (``march_tree_level``, ``march_tree_index``, in
    the same rows; ``dg.adapt.Tree`` over ``march_tree_n0`` equal psi elements)."""
    counts = np.array([t.n for t in m.trees])
    return {
        "march_coefficients": np.concatenate(m.states),
        "march_offsets": np.concatenate([[0], np.cumsum(counts)]),
        "march_tree_n0": np.asarray(m.trees[0].n0),
        "march_tree_level": np.concatenate([t.level for t in m.trees]),
        "march_tree_index": np.concatenate([t.index for t in m.trees]),
    }


def march_field(semi: Section2D, m: March, length: float) -> MarchField:
    """phi(x, z) of an adapted march at its own resolution (``dg/march_mesh.py``): station k's
    tree and state over the x between the midpoints to its neighbours."""
    vel = semi.velocity
    return MarchField(m.x, m.trees, m.states, m.march.tables.p, length, vel.psi, vel.z_of_psi)


@dataclass
class SteadyResult(Result):
    """The :class:`Result` of an adapted steady run: ``U``/``semi`` hold the projection onto the
    case's ``nx x nz`` mesh (for the 2-D residual and a transient restart), while
    :meth:`phi_at_points` answers from the adapted march itself (``field``), as the written
    output does."""

    field: MarchField | None = None

    def phi_at_points(self, x: Array | None, z: Array) -> Array:
        """phi of the adapted march at (x, z) (:meth:`MarchField.phi`)."""
        if self.field is None:
            return super().phi_at_points(x, z)
        return self.field.phi(x, z)


def residual_2d(semi: Section2D, U: Array) -> float:
    """Domain mean of |d(cell mean)/dt| of the 2-D scheme at U (0 for its own steady state)."""
    L, _ = semi.rhs(U)
    return float(np.abs(L @ semi.tables.mean).sum() * semi.cell_measure / semi.length)


def run_steady(
    case: Case,
    outdir: str | os.PathLike = "out",
    *,
    force: bool = False,
    quiet: bool = False,
    write: bool = True,
    psi_mesh: str = "graded",
    refine: int = 1,
    nqx: int | None = None,
    nqz: int = 16,
) -> Result:
    """Steady state of a scene-xz case by x-marching (module docstring); writes like ``run``.

    ``psi_mesh``/``refine``: see :func:`psi_discretisation`.  ``nqx`` (default ``p + 2``, at
    least 3) Gauss stations per element in x and ``nqz`` points per row in z for the L2
    projection onto the case's mesh.
    """
    if case.kind != "dg" or case.scene != "xz":
        raise CaseError("time.mode", "steady", "only for kind = 'dg', scene = 'xz'")
    start = time.perf_counter()
    outdir = Path(outdir)
    paths = prepare_outdir(case.name, outdir, force) if write else {}
    semi = build_semidiscretisation(case)
    p = semi.tables.p
    sx, wx, xs = x_quadrature(semi, nqx or max(p + 2, 3))
    adaptive = case.mesh.get("levels", 0) > 0
    if adaptive:
        m = march_x_adaptive(case, semi, xs, refine=refine, quiet=quiet)
    else:
        m = march_x(case, semi, xs, psi_mesh=psi_mesh, refine=refine, quiet=quiet)
    U = project_to_section(semi, m, sx, wx, nqz, limit=case.solver.limiter != "none")
    lo, hi = phi_range(semi, U)
    scale = max(abs(m.flux_in), 1e-300)
    m2d = mass(semi, U)
    summary: dict[str, Any] = new_summary(
        case.to_dict(), status="completed", mode="steady", dofs=semi.ndofs, dt=None
    )
    summary |= {
        "wall_time": 0.0,
        "march_wall_time": m.wall,
        "steps": m.steps,
        "rhs_evaluations": m.rhs_evaluations,
        "final_time": 0.0,
        "phi_min": lo,
        "phi_max": hi,
        "mass_initial": m2d,
        "mass_final": m2d,
        "boundary_inflow": 0.0,
        "mass_integral_at_save": {"time": 0.0, "mass": m2d, "inflow": 0.0},
        "species_flux_in": m.flux_in,
        "species_flux_out": m.flux_out,
        "mass_balance": abs(m.flux_out - m.flux_in) / scale,
        "steady": True,
        "steady_rate": None,
        "residual_2d": residual_2d(semi, U),
        "saved_steps": 1 if write else 0,
        "psi_mesh": psi_mesh,
        "psi_elements": m.march.n,
        "march_dofs": m.march.ndofs,
        "march_length": case.mesh.length,
        "dx": m.dx,
        "stations": int(xs.size),
        **element_counts(semi.ndofs // semi.tables.nb, semi.tables.nb),
    }
    if adaptive:
        summary |= adaptive_summary(m)
        summary["adapt_thresholds"] = list(march_thresholds(case, semi))
    field = march_field(semi, m, case.mesh.length) if adaptive else None
    if field is not None:
        summary["output_elements"] = field.elements
    if write:
        omesh = output_mesh(semi, case.output.subcells)
        writer = XdmfSeriesWriter(
            outdir, case.name, omesh.points, omesh.cells, attrs={"dgseg": summary["version"]}
        )
        raw = {"coefficients": U, "psi_faces": m.march.faces, "march_x": m.x}
        raw |= adaptive_raw(m) if adaptive else {"march_coefficients": m.states}
        if field is None:
            writer.write_step(0.0, {"phi": omesh.values(U)}, raw)
        else:  # the adapted march's own mesh, with the level of every cell
            pts, cells, phi, level = field.output_mesh(case.output.subcells)
            writer.write_step(
                0.0, {"phi": phi}, raw, mesh=(pts, cells), cell_fields={"level": level}
            )
    summary["wall_time"] = time.perf_counter() - start
    if write:
        write_summary(paths["json"], summary)
    if not quiet:
        print(
            f"  steady: {m.steps} x-steps of {m.dx:.3g} on {m.march.n} psi elements, "
            f"wall {summary['wall_time']:.2f} s",
            file=sys.stderr,
        )
    if field is not None:
        return SteadyResult(summary, paths, U=U, semi=semi, case=case, field=field)
    return Result(summary, paths, U=U, semi=semi, case=case)
