"""The verification problems shared by the tests and the benchmarks, with their oracles.

Each problem is a small case (a dict in the case-file format, built with :func:`column_case` or
:func:`section_case`), the way it is run, and the exact solution that judges the answer:

* the **uniform column** (scene z): ``phi_t - (S F(phi))_z = 0`` from ``phi(0, z) = phi0``;
  oracle ``dgseg.exact.column_solution`` / ``column_shocks`` (docs/equations.md section 2,
  column form: lower shock ``z1 = S phi0 t / D``, upper ``z2 = 1 - S (1 - phi0) t / D``,
  ``D = phi0 + (1 - phi0) k``; for k = 1 Gray & Thornton 2005).  :func:`column_run`,
  :func:`column_shock_heights`, :func:`l1_error_column`.
* the **smooth column**: the same law from a smooth normally graded profile, which spreads as an
  expansion and never breaks; oracle: the characteristics of TBT14 (3.5) (sign corrected, as in
  docs/equations.md section 2), solved by bisection.  :func:`smooth_run`, :func:`smooth_exact`.
* the **steady chute section** (scene xz) with homogeneous inflow, figure 2(a) parameters of
  TBT14 on a short domain; oracle ``dgseg.exact.HomogeneousInflow`` (TBT14 section 3.1.3,
  shocks (3.9), corrected as in docs/equations.md section 2) mapped to z with TBT14 (3.10).
  :func:`section_steady`, :func:`section_shock_lines`, :func:`l1_error_section`.

Only the public API is used (``dgseg.Case``, ``dgseg.run``, the Result's ``semi``, ``U``,
``phi_at_points``, ``summary``), ``dgseg.exact`` and ``dgseg.physics``, except where
:func:`smooth_run` sets an initial profile the case format cannot express.  Nothing inside
``dgseg`` imports this module (it sits at the top of the import graph, beside the API).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

import dgseg
from dgseg.dg.fields import project_initial
from dgseg.dg.timestepping import integrate
from dgseg.exact import HomogeneousInflow, Solution, column_shocks, column_solution, field_xz
from dgseg.physics import LinearShear, SegregationFlux, make_velocity
from dgseg.runs.compose import build_semidiscretisation, make_limiter

Array = NDArray[np.float64]

# ---------------------------------------------------------------------------- case builders


def _merge(base: dict, changes: dict) -> dict:
    """A deep copy of ``base`` with dotted keys set (``None`` removes the key)."""
    out = copy.deepcopy(base)
    for dotted, value in changes.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    return out


#: The uniform column: k = s = 2 (a = 1, r = 1), S = 1, phi0 = 0.5, 50 elements, p = 1.
#: Oracle: ``dgseg.exact.column_solution`` / ``column_shocks``.
COLUMN = {
    "name": "column",
    "scene": "z",
    "mixture": {"flux": "tunuguntla", "size_ratio": 2.0, "density_ratio": 1.0, "a": 1.0},
    "flow": {"S": 1.0},
    "initial": {"kind": "uniform", "phi": 0.5},
    "mesh": {"nz": 50},
    "solver": {"order": 1, "limiter": "tvb", "cfl": 0.9, "integrator": "ssprk3"},
    "time": {"end": 1.0},
    "output": {"every": 1.0},
}

#: Figure 2(a) of TBT14 (s = 1.26, r = 0.5, a = 3, S = 1.5, phi0 = 0.6) on a domain of length
#: 1.4 (past x_s = 0.933), run from the fill to the steady state.  Oracle: the steady
#: ``dgseg.exact.HomogeneousInflow`` (:func:`section_exact`) mapped to z by the linear shear.
SECTION = {
    "name": "section",
    "scene": "xz",
    "mixture": {"flux": "tunuguntla", "size_ratio": 1.26, "density_ratio": 0.5, "a": 3},
    "flow": {"velocity": "linear", "alpha": 0.0, "shear_rate": "constant", "S": 1.5},
    "inflow": {"kind": "homogeneous", "phi0": 0.6},
    "initial": {"kind": "uniform", "phi": 0.6},
    "mesh": {"length": 1.4, "nx": 14, "nz": 10},
    "solver": {"order": 1, "limiter": "venkat", "cfl": 0.9, "integrator": "ssprk3"},
    "time": {"end": 8.0, "steady_tol": 1e-9},
    "output": {"every": 8.0},
}


def column_case(**changes) -> dgseg.Case:
    """The uniform column :data:`COLUMN` with changes; '__' stands for '.', e.g. mesh__nz=100.

    Oracle (for a uniform or normally graded fill): ``dgseg.exact.column_solution``.
    """
    return dgseg.Case.from_dict(
        _merge(COLUMN, {k.replace("__", "."): v for k, v in changes.items()})
    )


def section_case(**changes) -> dgseg.Case:
    """The figure 2(a) section :data:`SECTION` with changes; '__' stands for '.'.

    Oracle at the steady state: ``dgseg.exact.steady_solution`` for the case's inflow (constant
    S, linear shear), mapped to z by TBT14 (3.10).
    """
    return dgseg.Case.from_dict(
        _merge(SECTION, {k.replace("__", "."): v for k, v in changes.items()})
    )


# ---------------------------------------------------------------------------- measures


def l1_error_column(
    result: dgseg.Result, exact_of_z: Callable[[Array], Array], npts: int = 16
) -> float:
    """int_0^1 |phi_h - phi| dz with an npts Gauss rule per element (scene z)."""
    semi = result.semi
    s, w = np.polynomial.legendre.leggauss(npts)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = (semi.z0[:, None] + semi.h * s[None, :]).ravel()
    err = np.abs(result.phi_at_points(None, z) - exact_of_z(z))
    return float((err.reshape(semi.nz, npts) * w).sum() * semi.h)


def observed_orders(h: ArrayLike, err: ArrayLike) -> Array:
    """log(e_i / e_{i+1}) / log(h_i / h_{i+1}) for a refinement sequence."""
    h, err = np.asarray(h, float), np.asarray(err, float)
    return np.log(err[:-1] / err[1:]) / np.log(h[:-1] / h[1:])


def crossing(z: Array, phi: Array, level: float) -> Array:
    """Heights where phi crosses ``level`` (linear interpolation between samples)."""
    s = np.sign(phi - level)
    idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
    return z[idx] + (level - phi[idx]) * (z[idx + 1] - z[idx]) / (phi[idx + 1] - phi[idx])


def crossings_in_z(res: dgseg.Result, x: float, level: float, z: Array) -> Array:
    """Heights where the scene-xz solution crosses ``level`` along the vertical line at x."""
    return crossing(z, res.phi_at_points(np.full_like(z, x), z), level)


# ---------------------------------------------------------------------------- uniform column


def column_run(
    k: float, phi0: float, nz: int, order: int, t: float, S: float = 1.0
) -> dgseg.Result:
    """The uniform column (k = s^a, fill phi0, S) on nz elements of degree order, run to t.

    Oracle: ``dgseg.exact.column_solution(t, z, S, SegregationFlux(k), phi0)``.
    """
    case = column_case(
        flow__S=S,
        mixture__size_ratio=k,
        initial__phi=phi0,
        mesh__nz=nz,
        solver__order=order,
        time__end=t,
    )
    return dgseg.run(case, write=False, quiet=True)


def column_error(
    kind: str, k: float, phi: float, t: float, nz: int, p: int, limiter: str
) -> tuple[dgseg.Result, float]:
    """A column (``initial.kind`` ``kind``, k = s^a, fill phi, S = 1) on nz elements of degree p
    with ``limiter``, run to t, and its L1 error against ``dgseg.exact.column_solution``."""
    case = column_case(
        mixture__size_ratio=k,
        initial__kind=kind,
        initial__phi=phi,
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=limiter,
        time__end=t,
        output__every=t,
    )
    res = dgseg.run(case, write=False, quiet=True)
    flux = SegregationFlux(k)
    return res, l1_error_column(res, lambda z: column_solution(t, z, 1.0, flux, phi, kind))


def column_shock_heights(
    k: float, phi0: float, nz: int, order: int, t: float, z: Array, S: float = 1.0
) -> tuple[dgseg.Result, Array, Array, dict[str, Array]]:
    """Run the uniform column to time t (:func:`column_run`); ``(result, lower, upper, exact)``.

    ``lower`` and ``upper`` are the crossings of the mid-levels ``(1 + phi0) / 2`` (the lower
    shock, phi = 1 below, phi0 above) and ``phi0 / 2`` (the upper shock, phi0 below, 0 above)
    sampled at the heights z; ``exact`` is ``dgseg.exact.column_shocks`` (keys ``psi1``,
    ``psi2``: ``z1 = S phi0 t / D``, ``z2 = 1 - S (1 - phi0) t / D``, docs/equations.md
    section 2).
    """
    res = column_run(k, phi0, nz, order, t, S)
    phi = res.phi_at_points(None, z)
    lower = crossing(z, phi, 0.5 * (1 + phi0))
    upper = crossing(z, phi, 0.5 * phi0)
    return res, lower, upper, column_shocks(t, S, SegregationFlux(k), phi0)


# ---------------------------------------------------------------------------- smooth column
# phi(0, z) = sigma((z - 0.3) / 0.4): 0 below z = 0.3, 1 above z = 0.7, C-infinity between.
# -S F' increases with phi, so the data spread as a smooth expansion and never break; the flat
# ends reach the walls only at t = min(0.3 k / S, 0.3 / S), after SMOOTH_T_END.
SMOOTH_S, SMOOTH_K, SMOOTH_T_END = 1.0, 2.0, 0.15
#: (p, meshes nz, cfl) of the refinement study: for p = 3 the step is reduced (cfl 0.3) so that
#: the third-order time error stays below the fourth-order space error on these meshes.
SMOOTH_SEQUENCES = [
    (0, [40, 80, 160, 320], 0.9),
    (1, [20, 40, 80, 160], 0.9),
    (2, [10, 20, 40, 80], 0.9),
    (3, [10, 20, 40, 80], 0.3),
]


def sigma(x: ArrayLike) -> Array:
    """C-infinity step from 0 (x <= 0) to 1 (x >= 1): f(x) / (f(x) + f(1 - x)), f = exp(-1/x)."""
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        f = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        g = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return f / (f + g)


def smooth_phi_initial(z: ArrayLike) -> Array:
    """Initial profile of the smooth column: ``sigma((z - 0.3) / 0.4)``."""
    return sigma((np.asarray(z) - 0.3) / 0.4)


def smooth_exact(z: Array, t: float = SMOOTH_T_END) -> Array:
    """Exact smooth-column solution at time t (the oracle of :func:`smooth_run`).

    ``phi_t - (S F(phi))_z = 0`` carries ``phi`` along the characteristics
    ``z = xi + t c(phi(0, xi))``, ``c = -S F'`` (TBT14 (3.5) with the sign corrected,
    docs/equations.md section 2); z(xi) is increasing, so xi is found by bisection.
    """
    c = lambda phi: -SMOOTH_S * SegregationFlux(SMOOTH_K).dF(phi)  # noqa: E731
    lo = np.full_like(z, -1.0)
    hi = np.full_like(z, 2.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        zz = mid + t * c(smooth_phi_initial(mid))
        lo = np.where(zz < z, mid, lo)
        hi = np.where(zz >= z, mid, hi)
    return smooth_phi_initial(0.5 * (lo + hi))


def smooth_run(order: int, nz: int, cfl: float) -> dgseg.Result:
    """The smooth column (k = 2, S = 1, bounds limiter, SSP-RK3) to SMOOTH_T_END.

    Oracle: :func:`smooth_exact`.  The summary holds only ``cpu_time`` (process time of the time
    loop), ``wall_time`` and ``rhs_evaluations`` of the time loop.
    """
    case = column_case(
        mixture__size_ratio=SMOOTH_K,
        mesh__nz=nz,
        solver__order=order,
        solver__limiter="bounds",
        solver__cfl=cfl,
        time__end=SMOOTH_T_END,
    )
    # the case format has no smooth initial profile; set it through the solver's own pieces
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, smooth_phi_initial)
    c0 = time.process_time()
    st = integrate(
        U0, 0.0, SMOOTH_T_END, cfl * semi.stable_dt(), semi.rhs, make_limiter(case, semi), "ssprk3"
    )
    cpu = time.process_time() - c0
    summary = {"cpu_time": cpu, "wall_time": st.wall, "rhs_evaluations": st.rhs_evaluations}
    return dgseg.Result(summary, U=st.U, semi=semi, case=case)


# ---------------------------------------------------------------------------- steady section


def section_steady(
    alpha: float, nx: int, nz: int, order: int = 1
) -> tuple[dgseg.Case, dgseg.Result]:
    """Run the figure 2(a) section (linear shear ``alpha``) to its steady state; (case, result)."""
    case = section_case(flow__alpha=alpha, mesh__nx=nx, mesh__nz=nz, solver__order=order)
    res = dgseg.run(case, write=False, quiet=True)
    return case, res


def section_exact(case: dgseg.Case) -> HomogeneousInflow:
    """The exact steady state of a homogeneous-inflow section (TBT14 section 3.1.3, corrected)."""
    return HomogeneousInflow(case.S, SegregationFlux(case.k), case.inflow.phi0)


def l1_error_section(
    case: dgseg.Case, res: dgseg.Result, n: int = 6, solution: Solution | None = None
) -> float:
    """int |phi_h - phi| dx dz over [0, L] x [0, 1] with n x n midpoints per element.

    Midpoints, not Gauss points: the exact field is discontinuous.  ``solution`` defaults to
    :func:`section_exact`; it is mapped to z with the case's linear shear (TBT14 (3.10)).
    Summed row by row of elements so that the memory stays bounded on fine meshes.
    """
    semi = res.semi
    sol = section_exact(case) if solution is None else solution
    vel = LinearShear(case.flow.alpha)
    s = (np.arange(n) + 0.5) / n
    x = (semi.x0[:, None] + semi.hx * s).ravel()
    err = 0.0
    for j in range(semi.nz):
        X, Z = np.meshgrid(x, semi.z0[j] + semi.hz * s)
        err += float(np.abs(res.phi_at_points(X, Z) - field_xz(X, Z, sol, vel)).sum())
    return err * (semi.length / (x.size * n * semi.nz))


def section_error(
    p: int, limiter: str, mode: str = "transient", nx: int = 20, nz: int = 10
) -> tuple[dgseg.Result, float]:
    """:data:`SECTION` with basal slip alpha = 0.5 on nx x nz elements of degree p with
    ``limiter``, run by ``mode`` (time stepping to the steady state, tolerance 1e-8, at most
    t = 20, or the x-marching steady mode), and its L1 error (:func:`l1_error_section`)."""
    case = section_case(
        flow__alpha=0.5,
        mesh__nx=nx,
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=limiter,
        time__mode=mode,
        time__end=20.0,
        time__steady_tol=1e-8,
        output__every=20.0,
    )
    res = dgseg.run(case, write=False, quiet=True)
    return res, l1_error_section(case, res)


def section_shock_lines(case: dgseg.Case, res: dgseg.Result) -> dict[str, Any]:
    """Numerical shock heights of a steady homogeneous-inflow section beside the exact ones.

    Before the triple point, at 12 stations x in [0.15, 0.8] x_s: the crossings ``low`` of
    ``(1 + phi0) / 2`` (lower shock psi1) and ``up`` of ``phi0 / 2`` (upper shock psi2), with
    the exact heights ``z1``, ``z2`` (TBT14 (3.9) mapped by (3.10)).  After it, at 5 stations
    from 1.1 x_s to L - hx: the crossings ``interface`` of 1/2, exact height ``z3`` (psi3 =
    phi0).  ``x_s``: where the straight fits of the measured psi1(x) and psi2(x) meet (nan
    unless every station before x_s has exactly one crossing of each level); ``x_s_exact``.
    """
    sol = section_exact(case)
    vel = LinearShear(case.flow.alpha)
    hx, hz = case.mesh.length / case.mesh.nx, 1.0 / case.mesh.nz
    phi0 = case.inflow.phi0
    z = np.linspace(0.5 * hz, 1 - 0.5 * hz, 3000)
    before = np.linspace(0.15, 0.8, 12) * sol.x_s
    after = np.linspace(1.1 * sol.x_s, case.mesh.length - hx, 5)
    low = [crossings_in_z(res, x, 0.5 * (1 + phi0), z) for x in before]
    up = [crossings_in_z(res, x, 0.5 * phi0, z) for x in before]
    x_s = float("nan")
    if all(c.size == 1 for c in low + up):
        # triple point: where the straight fits of psi1(x) and psi2(x) meet
        a1 = np.polyfit(before, [vel.psi(c[0]) for c in low], 1)
        a2 = np.polyfit(before, [vel.psi(c[0]) for c in up], 1)
        x_s = (a2[1] - a1[1]) / (a1[0] - a2[0])
    return {
        "hx": hx,
        "hz": hz,
        "before": before,
        "low": low,
        "up": up,
        "z1": [vel.z_of_psi(sol.psi1(x)) for x in before],
        "z2": [vel.z_of_psi(sol.psi2(x)) for x in before],
        "after": after,
        "interface": [crossings_in_z(res, x, 0.5, z) for x in after],
        "z3": vel.z_of_psi(phi0),
        "x_s": x_s,
        "x_s_exact": sol.x_s,
    }


# ---------------------------------------------------------------------------- the x-march itself


def l1_error_march(case: dgseg.Case, m: Any, n: int = 8, solution: Solution | None = None) -> float:
    """int |phi_h - phi| dx dz of an x-march (``dgseg.runs.steady.March``) itself, before its
    projection onto the case's 2-D mesh: at every station the psi mesh it was on (uniform or
    adapted), n midpoints per psi element, each weighted by the z-length of its sub-interval
    (psi -> z by the case's velocity profile, TBT14 (3.10) for the linear shear); in x the
    Gauss rule of the stations (``steady.x_quadrature``).  The oracle defaults to
    :func:`section_exact`; any object with ``phi(x, psi)`` will do."""
    from dgseg.runs.steady import station_values

    sol = section_exact(case) if solution is None else solution
    vel = make_velocity(case.flow.velocity, case.flow.get("alpha", 0.0))
    nqx = m.x.size // case.mesh.nx
    _, wx = np.polynomial.legendre.leggauss(nqx)
    wx = np.tile(0.5 * wx * case.mesh.length / case.mesh.nx, case.mesh.nx)
    s = np.arange(n + 1) / n
    total = 0.0
    for k, x in enumerate(m.x):
        faces = m.trees[k].corner()[:, 0] if m.trees is not None else m.march.faces[:-1]
        faces = np.append(faces, 1.0)
        edges = (faces[:-1, None] + np.diff(faces)[:, None] * s[None, :]).ravel()
        edges = np.unique(edges)
        mid = 0.5 * (edges[:-1] + edges[1:])
        dz = np.diff(vel.z_of_psi(edges))
        one = _station(m, k)
        phi_h = station_values(one, mid)[0]
        total += wx[k] * float((np.abs(phi_h - sol.phi(np.full_like(mid, x), mid)) * dz).sum())
    return total


def _station(m: Any, k: int) -> Any:
    """The march ``m`` restricted to its station k (for :func:`l1_error_march`)."""
    import dataclasses

    if m.trees is None:
        return dataclasses.replace(m, x=m.x[k : k + 1], states=m.states[k : k + 1])
    return dataclasses.replace(m, x=m.x[k : k + 1], states=[m.states[k]], trees=[m.trees[k]])


def march_error(
    case: dgseg.Case, levels: int | None, refine: int = 1, psi_mesh: str = "uniform"
) -> tuple[Any, float, float]:
    """The x-march of a homogeneous-inflow steady ``case`` alone: ``levels`` (>= 0) on the psi
    mesh adapted from ``refine * nz`` equal elements (``steady.march_x_adaptive``; the case
    needs an ``[adapt]`` table), ``None`` on the fixed ``psi_mesh`` of ``refine * nz`` elements
    (``steady.march_x``).  Returns (march, :func:`l1_error_march`, CPU seconds of the march)."""
    from dgseg.runs.steady import march_x, march_x_adaptive, x_quadrature

    semi = build_semidiscretisation(case)
    _, _, xs = x_quadrature(semi, max(case.solver.order + 2, 3))
    c0 = time.process_time()
    if levels is None:
        m = march_x(case, semi, xs, psi_mesh=psi_mesh, refine=refine)
    else:
        m = march_x_adaptive(case, semi, xs, refine=refine, levels=levels)
    cpu = time.process_time() - c0
    return m, l1_error_march(case, m), cpu


def section_march(
    levels: int | None,
    p: int = 1,
    limiter: str = "venkat",
    nx: int = 20,
    nz: int = 10,
    refine: int = 1,
    psi_mesh: str = "uniform",
    alpha: float = 0.5,
) -> tuple[Any, float, float]:
    """:func:`march_error` on :func:`section_error`'s section (basal slip ``alpha``, steady
    mode, ``[adapt]`` defaults) on nx x nz elements of degree p with ``limiter``."""
    case = section_case(
        flow__alpha=alpha,
        mesh__nx=nx,
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=limiter,
        time__mode="steady",
        mesh__levels=levels or 0,
        adapt__every=2,  # the [adapt] defaults, also at levels = 0 (an unrefined adapted march)
    )
    return march_error(case, levels, refine, psi_mesh)
