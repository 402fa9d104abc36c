"""A case becomes objects: the semidiscretisation (mesh + equation + solver tables), the inflow
and initial profiles, and the stage limiter.

This is the only place where case keys become DG objects (``dgseg.dg`` knows nothing of case
files), shared by the time-dependent run, the x-marching steady mode and the figures.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..case import Case
from ..dg import subcell
from ..dg.adaptive_column import AdaptiveColumn1D
from ..dg.adaptive_section import AdaptiveSection2D
from ..dg.limiters import stage_limiter
from ..dg.marching import PsiMarch1D
from ..dg.semidiscretisation import Column1D, Section2D
from ..dg.tables import tables_1d, tables_2d, tables_2d_lobatto_faces
from ..physics import bagnold_D, bagnold_S, make_flux, make_velocity

Array = np.ndarray
Profile = Callable[[Array], Array]


def inflow_profile(case: Case) -> Profile:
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


def initial_profile(case: Case) -> Profile:
    """Initial fill phi(z): uniform, or species 1 above the interface z = 1 - phi."""
    phi = case.initial.phi
    if case.initial.kind == "uniform":
        return lambda z: np.full(np.shape(z), phi)
    return lambda z: np.where(np.asarray(z) > 1.0 - phi, 1.0, 0.0)


def segregation_number(case: Case) -> tuple[float | None, Profile | None]:
    """(S, S_of_z): the constant S, or the Bagnold profile S(z) of TBT14 (3.12)."""
    if case.flow.shear_rate == "constant":
        return case.S, None
    m = case.mixture
    M = case.flow.M
    return None, lambda z: bagnold_S(z, m.size_ratio, m.density_ratio, m.a, M)


def diffusivity(case: Case) -> tuple[float, Profile | None]:
    """(D, D_of_z): the constant ``flow.D``, or ``D sqrt(1 - z)`` with the Bagnold shear rate
    (the same shear-rate factor as S(z), docs/equations.md section 3)."""
    D = case.flow.get("D", 0.0)
    if case.flow.shear_rate == "constant" or D == 0.0:
        return D, None
    return D, lambda z: bagnold_D(z, D)


def with_subcell(case: Case, semi: Column1D | Section2D | PsiMarch1D):
    """``semi`` with the sub-cell blended right-hand side if ``solver.limiter = "subcell"``."""
    if case.solver.limiter == "subcell":
        subcell.attach(semi, case.solver.subcell_alpha_max)
    return semi


def build_semidiscretisation(
    case: Case,
) -> Column1D | Section2D | AdaptiveColumn1D | AdaptiveSection2D:
    """Mesh + equation + solver tables for a ``kind = "dg"`` case (``mesh.levels > 0``: the
    coarse mesh of an adapted column or section).

    With ``solver.limiter = "subcell"`` the section's face term uses the Lobatto face points
    (``tables.tables_2d_lobatto_faces``, why in ``dg/subcell.py``) and the right-hand side is
    the blended one of ``dg/subcell.py``.
    """
    flux = make_flux(case.mixture.flux, case.k, case.flow.shear_rate)
    S, S_of_z = segregation_number(case)
    D, D_of_z = diffusivity(case)
    p = case.solver.order
    levels = case.mesh.get("levels", 0)
    if case.scene == "z" and levels > 0:
        return AdaptiveColumn1D(tables_1d(p), case.mesh.nz, levels, flux, S=S, S_of_z=S_of_z)
    if case.scene == "z":
        column = Column1D(tables_1d(p), case.mesh.nz, flux, S=S, S_of_z=S_of_z, D=D, D_of_z=D_of_z)
        return with_subcell(case, column)
    if levels > 0 and case.time.mode == "transient":  # (the steady mode adapts its psi march,
        # runs/steady.py, and takes the uniform section for its output mesh)
        return AdaptiveSection2D(
            tables_2d(p),
            case.mesh.nx,
            case.mesh.nz,
            case.mesh.length,
            levels,
            flux,
            make_velocity(case.flow.velocity, case.flow.alpha),
            inflow_profile(case),
            S=S,
            S_of_z=S_of_z,
        )
    tables = tables_2d_lobatto_faces(p) if case.solver.limiter == "subcell" else tables_2d(p)
    semi = Section2D(
        tables,
        case.mesh.nx,
        case.mesh.nz,
        case.mesh.length,
        flux,
        make_velocity(case.flow.velocity, case.flow.alpha),
        inflow_profile(case),
        S=S,
        S_of_z=S_of_z,
        D=D,
        D_of_z=D_of_z,
    )
    return with_subcell(case, semi)


def limiter_for(
    case: Case, tables, h: float | tuple[float, float], inflow_means: Array | None = None
) -> Callable[[Array], int]:
    """The stage limiter of ``solver.limiter`` with the case's ``tvb_M`` and ``venkat_K``."""
    s = case.solver
    return stage_limiter(
        s.limiter, tables, h, tvb_M=s.tvb_M, venkat_K=s.venkat_K, inflow_means=inflow_means
    )


def make_limiter(case: Case, semi: Column1D | Section2D) -> Callable[[Array], int]:
    """The stage limiter of a scene: element size h (column) or (hx, hz) with the inflow data
    as the x-neighbour of the first column (section); an adapted mesh's own (sizes per
    element, read from its current mesh)."""
    if isinstance(semi, AdaptiveColumn1D | AdaptiveSection2D):
        s = case.solver
        return semi.limiter(s.limiter, tvb_M=s.tvb_M, venkat_K=s.venkat_K)
    if isinstance(semi, Column1D):
        return limiter_for(case, semi.tables, semi.h)
    means = (semi.ghost_west[:, 0, :] * semi.tables.wf).sum(axis=-1)  # the inflow as x-neighbour
    return limiter_for(case, semi.tables, (semi.hx, semi.hz), means)
