"""Work-precision: L1 error against CPU time, dgseg p = 0..3, adaptive and cheaper-step dgseg
curves, beside a second-order FV peer.

    python benchmarks/work_precision.py            # four problems, full mesh ladders, the peer
    python benchmarks/work_precision.py --quick    # two coarse meshes per order (tests)
    python benchmarks/work_precision.py --limiter venkat,subcell --integrator ssprk3,ck45
    python benchmarks/work_precision.py --only graded --no-peer

Problems (exact solutions from ``dgseg.exact`` are the oracle; the verification problems of
``dgseg.problems``):

* ``smooth``: the column from a smooth normally graded profile (``dgseg.problems.smooth_run``'s
  set-up): ``phi(0, z) = sigma((z - 0.3) / 0.4)``, k = 2, S = 1, t = 0.15, bounds limiter;
  exact solution by characteristics.  CFL 0.9 (0.3 for p = 3, so the RK3 time error stays below
  the space error).
* ``shocks``: the column from a uniform ``phi0 = 0.3 + 0.05 sqrt(2)`` (k = 2, S = 1; irrational
  so that z = phi0 is never an element face): two shocks meet at
  ``t_s = (phi0 + (1 - phi0) k) / S`` and leave a stationary shock at z = phi0; compared at
  ``t = 1.25 t_s`` with ``dgseg.exact.column_solution``.  TVB limiter (M = 0), CFL 0.9.
* ``graded``: the normally graded column (``initial.kind = "normally-graded"``, species 1 on
  top, phi0 = 0.5, k = 2, S = 1, the :data:`dgseg.problems.COLUMN` case with the bounds
  limiter) at t = 1: shocks and an expansion fan in flight; ``column_solution(...,
  "normally-graded")``.
* ``xz``: the figure 2(a) section of ``dgseg.problems.SECTION`` (s = 1.26, r = 0.5, a = 3,
  S = 1.5, phi0 = 0.6, simple shear, length 1.4 past the triple point x_s = 0.93, venkat) from
  the fill to its steady state (``steady_tol = 1e-8``, at most to t = 20; runs that stop there
  are flagged ``steady: false``) against ``HomogeneousInflow`` through ``field_xz``
  (``dgseg.problems.l1_error_section``), by both routes: time stepping (``runs``) and the
  x-marching steady mode of ``dgseg.runs.steady`` (``steady_mode``).  Meshes nx = 2 nz.

More dgseg curves (``--no-extra`` leaves them out): :data:`FAST_CURVES`, the cheaper-step
uniform configurations of issue 13 on the x-z problem (p = 0 ``ssprk10_2``, p = 1
``venkat_fused`` + ``ssprk3_2``, as ``benchmarks/section_speed.py``), on the meshes of the
default curve of the same p; and :data:`ADAPTIVE_CURVES`, one dict of case changes per curve,
one run per ``mesh.levels``: on the x-z problem the settings of ``benchmarks/adaptive_section.py``
(10 x 5 coarse mesh; its fast p = 1 and its p = 0 rows) and the adapted psi march of
``benchmarks/adaptive_march.py`` (error of the march on its own psi meshes,
``dgseg.problems.march_error``; cost the whole ``dgseg.run``), on the graded column the settings
of ``cases/column-graded-1e-5.toml`` (local time steps, kink indicator).  The adaptive curves
have the pointwise error only.  Per curve and target the JSON adds ``peer_over_curve`` (the
peer's interpolated CPU time to the target over the curve's) and, per route (time stepping,
x-march), ``best``: the fastest dgseg curve, its time, the peer's and their ratio.

The peer (``benchmarks/peer/pyclaw_peer.py``): Clawpack's PyClaw classic solver, MC limiter,
CFL 0.9, transverse corrections, with the exact Godunov Riemann solver of
``benchmarks/peer/rp_segregation.f90`` (checked against ``dgseg.dg.riemann.godunov_flux`` on
random states before the runs), same problems, same initial cell averages, same exact
solutions.  Skipped with a one-line note where clawpack is not installed (``pip install
.[peer]``) or with ``--no-peer``.

Errors.  dgseg: ``error`` = int |phi_h - phi| with 16 Gauss points per element (column) or 6 x 6
midpoints (x-z: the exact field is discontinuous), as before; ``error_means`` = its cell means
against the exact cell averages of the same quadrature.  Peer: ``error`` = its cell averages
against the exact cell averages (the natural FV measure; the same quadrature), and
``error_pointwise`` = the piecewise-constant field against the exact one at the same points
(the measure of dgseg's ``error``).

Cost: ``wall`` = wall seconds of the time loop (``state.wall``; for the peer its
``evolve_to_time`` loop, for the steady mode the whole ``dgseg.run``) and ``cpu`` = the process
time of the same runs, one thread, fast kernels, after a warm-up; each the median of ``REPEATS``
runs for runs under ``REPEAT_BELOW`` seconds wall, one run above (``repeats`` in each row).  The
figure's time axis and the cheapest runs use the CPU time (``--cost wall`` redraws with the wall
time): on the shared benchmark machine other jobs inflate the wall time by a factor that changes
from minute to minute, while the CPU time of a one-thread run is its wall time on an idle core.
Reported: observed orders, the cheapest run per target, and the crossovers (first mesh of each
curve at or below each target, and the wall time where the curve crosses it, interpolated in
log-log between the two bracketing meshes).  Writes
benchmarks/results/work_precision{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import statistics
import time

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import adaptive_march as AM
import adaptive_section as AS
import numpy as np

import dgseg
from dgseg.dg.fields import project_initial
from dgseg.dg.timestepping import integrate
from dgseg.errors import CaseError, RunStopped
from dgseg.exact import column_solution, field_xz
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.problems import SMOOTH_K as K_SM
from dgseg.problems import SMOOTH_S as S_SM
from dgseg.problems import SMOOTH_T_END as T_SM
from dgseg.problems import (
    column_case,
    l1_error_column,
    l1_error_section,
    march_error,
    section_case,
    section_exact,
    smooth_exact,
    smooth_phi_initial,
)
from dgseg.runs.compose import build_semidiscretisation, make_limiter
from dgseg.runs.exact import errors_against_exact

TARGETS = (1e-2, 1e-3, 1e-4)
#: the targets of issue 13 per problem (crossovers are reported for these)
CROSS_TARGETS = {
    "smooth": (1e-3, 1e-4),
    "shocks": (1e-3, 1e-4),
    "graded": (1e-3, 1e-4, 1e-5),
    "xz": (1e-2, 3e-3),
}
REPEATS, REPEAT_BELOW = 3, 1.0
PROBLEMS = ("smooth", "shocks", "graded", "xz")
NGAUSS = 16  # points per element of the column L1 (as dgseg.problems.l1_error_column)
NMID = 6  # midpoints per element and direction of the section L1 (l1_error_section)

# ---------------------------------------------------------------------------- configurations
#: the default limiter of each problem (``--limiter`` replaces it for every problem)
# graded: bounds, since TVB (M = 0) lets a p = 1 cell mean leave [0, 1] by round-off at
# nz = 1600 (the run stops as diverged; recorded as ``failed`` when asked for with --limiter)
DEFAULT_LIMITER = {"smooth": "bounds", "shocks": "tvb", "graded": "bounds", "xz": "venkat"}


def _dotted(changes: dict) -> dict:
    """``section_case``-style keys (``solver__limiter``) as ``Case.replace`` keys."""
    return {k.replace("__", "."): v for k, v in changes.items()}


#: the uniform x-z configurations with cheaper steps of issue 13 (``benchmarks/section_speed.py``
#: measured them; docs/numerics.md, "Time stepping"): one dict of case changes per curve, run on
#: the meshes of the default curve of the same p (:func:`ladders`)
FAST_CURVES: dict[str, dict[str, dict]] = {
    "xz": {
        # ten stages, a 9x longer stable step at p = 0 (venkat is a no-op there)
        "dgseg p=0 ssprk10_2": {"solver.order": 0, "solver.integrator": "ssprk10_2"},
        # venkat and bounds in one pass, two stages of a 1.43x longer step
        "dgseg p=1 venkat_fused ssprk3_2": {
            "solver.order": 1,
            "solver.limiter": "venkat_fused",
            "solver.integrator": "ssprk3_2",
        },
    },
}

#: the shipped case of the graded column to L1 <= 1e-5: local time steps (2^6 smallest steps per
#: macro step), the kink indicator below level 7 (the fan's edges), the directed buffer, 50
#: coarse elements halved up to 10 times (as benchmarks/column_speed.py)
GRADED_1E5 = C.ROOT / "cases" / "column-graded-1e-5.toml"


def shipped_curve(path: pathlib.Path) -> dict:
    """An adaptive curve from a shipped column case: its ``[solver]`` and ``[adapt]`` tables as
    case changes, its ``mesh.nz`` as the coarse mesh, levels 0 .. its ``mesh.levels``."""
    import tomllib

    data = tomllib.loads(path.read_text())
    changes = {f"{t}.{k}": v for t in ("solver", "adapt") for k, v in data[t].items()}
    return {
        "route": "transient",
        "base": data["mesh"]["nz"],
        "levels": list(range(data["mesh"]["levels"] + 1)),
        "case": changes,
        "from": str(path.relative_to(C.ROOT)),
    }


#: the adaptive curves: per problem, one dict per curve.  ``route``: time stepping
#: (``transient``) or the x-march (``steady``); ``base``: the coarse mesh (``nz``, or ``(nx,
#: nz)``); ``levels``: the ``mesh.levels`` of its runs (the first two with ``--quick``);
#: ``case``: the case changes
#: (``[adapt]`` and ``[solver]`` keys; a new ``[adapt]`` option is one more entry here or one
#: more curve).  Keys of :data:`CLAMPED` are lowered to the run's ``mesh.levels``.
ADAPTIVE_CURVES: dict[str, dict[str, dict]] = {
    "xz": {
        # benchmarks/adaptive_section.py's fast p = 1 rows (``FAST["p1_fast"]``, every EVERY)
        "adaptive p=1 venkat_fused ssprk3_2": {
            "route": "transient",
            "base": (AS.NX, AS.NZ),
            "levels": [0, 1, 2, 3, 4, 5],
            "case": {**_dotted(AS.FAST["p1_fast"]), "solver.order": 1, "adapt.every": AS.EVERY},
        },
        # and sequenced (``p1_fast_seq``: mesh sequencing, every SEQ_EVERY)
        "adaptive p=1 venkat_fused ssprk3_2 sequenced": {
            "route": "transient",
            "base": (AS.NX, AS.NZ),
            "levels": [1, 2, 3, 4, 5],
            "case": {
                **_dotted(AS.FAST["p1_fast"] | AS.SEQ),
                "solver.order": 1,
                "adapt.every": AS.SEQ_EVERY,
            },
        },
        # its p = 0 rows (``FAST["p0"]``, every P0_EVERY)
        "adaptive p=0 ssprk10_2": {
            "route": "transient",
            "base": (AS.NX, AS.NZ),
            "levels": [0, 1, 2, 3, 4, 5, 6],
            "case": {**_dotted(AS.FAST["p0"]), "adapt.every": AS.P0_EVERY},
        },
        # its sequenced p = 0 rows (``p0_seq``: mesh sequencing, every SEQ_EVERY)
        "adaptive p=0 ssprk10_2 sequenced": {
            "route": "transient",
            "base": (AS.NX, AS.NZ),
            "levels": [1, 2, 3, 4, 5, 6, 7],  # 7: below 3e-3 on the simple-shear section
            "case": {
                **_dotted(AS.FAST["p0"] | AS.SEQ),
                "adapt.every": AS.SEQ_EVERY,
            },
        },
        # benchmarks/adaptive_march.py: the psi march adapted from BASE elements, NX x-elements
        # of stations, the [adapt] defaults (every = 2 as dgseg.problems.section_march); from
        # level 1: with levels = 0 dgseg.run takes the fixed march (the uniform steady curves)
        "adaptive steady p=1": {
            "route": "steady",
            "base": (AM.NX, AM.BASE),
            "levels": [1, 2, 3, 4, 5],
            "case": {"solver.order": 1, "adapt.every": 2},
        },
    },
    "graded": {
        # the fastest column route (docs/performance.md "Column speed"): the [solver] and [adapt]
        # of the shipped case, its coarse mesh and its levels (:func:`shipped_curve`)
        "adaptive p=1 local kink": shipped_curve(GRADED_1E5),
    },
}
#: case keys that may not exceed ``mesh.levels`` (lowered to it, at least 1): the kink level,
#: and the macro step of 2^K smallest steps (as ``column_speed.lts_row``'s ``min(K, levels)``)
CLAMPED = ("adapt.kink_level", "adapt.lts_K")


def adaptive_changes(spec: dict, levels: int) -> dict:
    """The case changes of one run of an adaptive curve at ``mesh.levels = levels``."""
    out = dict(spec["case"])
    for key in CLAMPED:
        if key in out:
            out[key] = max(1, min(out[key], levels))
    out["mesh.levels"] = levels
    return out


def configurations(orders, limiters, integrators, cfl) -> list[dict]:
    """The dgseg configurations: one per (p, limiter, integrator); limiter None = the problem's.

    ``key`` names the configuration in the JSON: ``"p"`` alone when one limiter and one
    integrator are run (the default), else ``"p/limiter/integrator"``.
    """
    plain = len(limiters) == 1 and len(integrators) == 1
    out = []
    for lim in limiters:
        for integ in integrators:
            for p in orders:
                key = str(p) if plain else f"{p}/{lim or 'default'}/{integ}"
                out.append({"key": key, "p": p, "limiter": lim, "integrator": integ, "cfl": cfl})
    return out


def _median_run(f) -> dict:
    """Run ``f()`` (a row with 'wall' and 'cpu'); repeat runs below REPEAT_BELOW s, median.

    A run that stops (``dgseg.errors.RunStopped``: diverged) or that a route refuses
    (``CaseError``, e.g. a limiter the steady mode does not take) gives ``{"failed": message}``.
    """
    try:
        rows = [f()]
    except (RunStopped, CaseError) as e:
        return {"failed": str(e)}
    if rows[0]["wall"] < REPEAT_BELOW:
        rows += [f() for _ in range(REPEATS - 1)]
    walls = [r["wall"] for r in rows]
    out = rows[walls.index(statistics.median_low(walls))] if len(rows) > 1 else rows[0]
    out = dict(out)
    out["wall"] = statistics.median(walls)
    out["cpu"] = statistics.median(r["cpu"] for r in rows)
    out["repeats"] = len(rows)
    return out


def _row(res: dgseg.Result, cpu: float, error: float, error_means: float, **mesh) -> dict:
    return {
        "wall": res.summary["wall_time"],
        "cpu": cpu,
        "rhs": res.summary["rhs_evaluations"],
        "error": error,
        "error_means": error_means,
        "ndofs": res.semi.ndofs,
        "h": 1.0 / mesh["nz"],
        **mesh,
    }


def _gauss_cells(nz: int) -> tuple[np.ndarray, np.ndarray]:
    s, w = np.polynomial.legendre.leggauss(NGAUSS)
    z = (np.arange(nz)[:, None] + 0.5 * (s[None, :] + 1.0)) / nz
    return z, 0.5 * w


def column_errors_of_means(means: np.ndarray, exact) -> tuple[float, float]:
    """(cell averages against exact averages, piecewise constant against exact), 16 Gauss."""
    nz = means.size
    z, w = _gauss_cells(nz)
    ex = exact(z.ravel()).reshape(z.shape)
    avg = ex @ w
    return (
        float(np.abs(means - avg).sum() / nz),
        float((np.abs(means[:, None] - ex) @ w).sum() / nz),
    )


def _dg_means(res: dgseg.Result) -> np.ndarray:
    return res.U @ res.semi.tables.mean


# ---------------------------------------------------------------------------- column problems
PHI0_SH, K_SH, S_SH = 0.3 + 0.05 * math.sqrt(2.0), 2.0, 1.0
T_SH = 1.25 * (PHI0_SH + (1 - PHI0_SH) * K_SH) / S_SH
PHI0_GR, K_GR, S_GR, T_GR = 0.5, 2.0, 1.0, 1.0


def exact_of(name: str):
    if name == "smooth":
        return smooth_exact
    if name == "shocks":
        return lambda z: column_solution(T_SH, z, S_SH, SegregationFlux(K_SH), PHI0_SH)
    return lambda z: column_solution(
        T_GR, z, S_GR, SegregationFlux(K_GR), PHI0_GR, "normally-graded"
    )


def column_problem(name: str) -> tuple[dict, float, float, float]:
    """(case changes, k, S, t) of a column problem."""
    if name == "smooth":
        return {"mixture__size_ratio": K_SM, "time__end": T_SM}, K_SM, S_SM, T_SM
    if name == "shocks":
        return {"initial__phi": PHI0_SH, "time__end": T_SH}, K_SH, S_SH, T_SH
    changes = {"initial__kind": "normally-graded", "initial__phi": PHI0_GR, "time__end": T_GR}
    return changes, K_GR, S_GR, T_GR


def run_column_dg(name: str, cfg: dict, nz: int) -> dict:
    changes, _, _, t_end = column_problem(name)
    p = cfg["p"]
    cfl = cfg["cfl"] or (0.3 if (name == "smooth" and p == 3) else 0.9)
    case = column_case(
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=cfg["limiter"] or DEFAULT_LIMITER[name],
        solver__integrator=cfg["integrator"],
        solver__cfl=cfl,
        output__every=t_end,
        **changes,
    )
    exact = exact_of(name)
    if name == "smooth":
        # the case format has no smooth initial profile: dgseg.problems.smooth_run's set-up,
        # with the configuration's integrator
        semi = build_semidiscretisation(case)
        U0 = project_initial(semi, smooth_phi_initial)
        c0 = time.process_time()
        st = integrate(
            U0, 0.0, t_end, cfl * semi.stable_dt(), semi.rhs, make_limiter(case, semi),
            case.solver.integrator,
        )  # fmt: skip
        cpu = time.process_time() - c0
        summary = {"wall_time": st.wall, "rhs_evaluations": st.rhs_evaluations}
        res = dgseg.Result(summary, U=st.U, semi=semi, case=case)
    else:
        c0 = time.process_time()
        res = dgseg.run(case, write=False, quiet=True)
        cpu = time.process_time() - c0
    em, _ = column_errors_of_means(_dg_means(res), exact)
    return _row(res, cpu, l1_error_column(res, exact), em, nz=nz)


def initial_means_column(name: str, nz: int) -> np.ndarray:
    """Initial cell averages of a column problem (exact for the piecewise-constant fills)."""
    if name == "smooth":
        z, w = _gauss_cells(nz)
        return smooth_phi_initial(z) @ w
    if name == "shocks":
        return np.full(nz, PHI0_SH)
    # species 1 (phi = 1) above z = 1 - phi0, species 2 below: the cell averages of that step
    zf = np.arange(nz + 1) / nz
    top = 1.0 - PHI0_GR
    return (np.clip(zf[1:], top, 1.0) - np.clip(zf[:-1], top, 1.0)) * nz


def run_column_peer(name: str, nz: int) -> dict:
    from peer import pyclaw_peer

    _, k, S, t_end = column_problem(name)
    r = pyclaw_peer.run_column(k, S, initial_means_column(name, nz), t_end)
    em, ep = column_errors_of_means(r["q"], exact_of(name))
    return {
        "wall": r["wall"],
        "cpu": r["cpu"],
        "steps": r["steps"],
        "error": em,
        "error_pointwise": ep,
        "ndofs": nz,
        "h": 1.0 / nz,
        "nz": nz,
    }


# ---------------------------------------------------------------------------- x-z steady state
T_END_XZ = 20.0  # the runs are steady by t ~ 2-4; any that are not stop here (flagged)
TOL_XZ = 1e-8


def xz_case(
    cfg: dict, nx: int, nz: int, tol: float = TOL_XZ, steady: bool = False, extra=None
) -> dgseg.Case:
    """The x-z problem on nx x nz elements with a configuration's p, limiter, integrator, CFL
    and then the case changes ``extra`` (a curve of :data:`FAST_CURVES` or
    :data:`ADAPTIVE_CURVES`)."""
    changes = {
        "mesh.nx": nx,
        "mesh.nz": nz,
        "solver.order": cfg["p"],
        "solver.integrator": cfg["integrator"],
        "time.end": T_END_XZ,
        "time.steady_tol": tol,
        "output.every": T_END_XZ,
    }
    if cfg["limiter"]:
        changes["solver.limiter"] = cfg["limiter"]
    if cfg["cfl"]:
        changes["solver.cfl"] = cfg["cfl"]
    if steady:
        changes["time.mode"] = "steady"
    return section_case().replace(changes | (extra or {}))


def section_means_exact(case: dgseg.Case, nx: int, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact field at the NMID x NMID midpoints of each cell, (nz, nx, n, n), and its means."""
    sol, vel = section_exact(case), LinearShear(case.flow.alpha)
    s = (np.arange(NMID) + 0.5) / NMID
    X = (np.arange(nx)[:, None] + s) * (case.mesh.length / nx)
    Z = (np.arange(nz)[:, None] + s) / nz
    ex = field_xz(X[None, :, None, :], Z[:, None, :, None], sol, vel)
    return ex, ex.mean(axis=(2, 3))


def run_xz_dg(
    cfg: dict, nx: int, nz: int, steady: bool = False, tol: float = TOL_XZ, extra=None
) -> dict:
    case = xz_case(cfg, nx, nz, tol, steady, extra)
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    _, avg = section_means_exact(case, nx, nz)
    em = float(np.abs(_dg_means(res) - avg).sum() * case.mesh.length / (nx * nz))
    return {
        **_row(res, cpu, l1_error_section(case, res), em, nx=nx, nz=nz),
        "limiter": case.solver.limiter,
        "steady": res.summary["steady"],
        "steady_rate": res.summary["steady_rate"],
        "final_time": res.summary["final_time"],
    }


def run_xz_peer(nx: int, nz: int) -> dict:
    from peer import pyclaw_peer

    case = section_case()
    vel = LinearShear(case.flow.alpha)
    r = pyclaw_peer.run_section(
        case.k,
        case.S,
        vel.u,
        lambda z: np.full_like(z, case.inflow.phi0),
        case.initial.phi,
        case.mesh.length,
        nx,
        nz,
        T_END_XZ,
        TOL_XZ,
    )
    ex, avg = section_means_exact(case, nx, nz)
    cell = case.mesh.length / (nx * nz)
    q = r["q"]
    return {
        "wall": r["wall"],
        "cpu": r["cpu"],
        "steps": r["steps"],
        "error": float(np.abs(q - avg).sum() * cell),
        "error_pointwise": float(np.abs(q[:, :, None, None] - ex).mean(axis=(2, 3)).sum() * cell),
        "ndofs": nx * nz,
        "h": 1.0 / nz,
        "nx": nx,
        "nz": nz,
        "steady": r["steady"],
        "steady_rate": r["steady_rate"],
        "final_time": r["final_time"],
    }


# ---------------------------------------------------------------------------- adaptive curves
#: the configuration the adaptive and fast curves start from (their ``case`` changes follow)
BASE_CFG = {"key": "base", "p": 1, "limiter": None, "integrator": "ssprk3", "cfl": None}


def _adaptive_row(res: dgseg.Result, cpu: float, error: float, levels: int, nz: int) -> dict:
    s = res.summary
    return {
        "wall": s["wall_time"],
        "cpu": cpu,
        "rhs": s["rhs_evaluations"],
        "steps": s["steps"],
        "error": error,
        "levels": levels,
        "nz": nz,
        "h": 1.0 / (nz * 2**levels),
        "elements_final": s.get("elements_final", s.get("elements")),
        "elements_max": s.get("elements_max", s.get("elements")),
        "dofs_max": s.get("dofs_max", s.get("dofs")),
    }


def run_adaptive_xz(spec: dict, levels: int) -> dict:
    """One run of an adaptive x-z curve (time stepping) at ``levels``: the x-z problem on the
    coarse mesh ``spec["base"]``; the L1 error of ``dgseg.runs.exact.errors_against_exact`` (6 x 6
    midpoints per element of the adapted mesh, the measure of :func:`l1_error_section`)."""
    nx, nz = spec["base"]
    case = xz_case(BASE_CFG, nx, nz, extra=adaptive_changes(spec, levels))
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    err = errors_against_exact(case, res.semi, res.U, res.summary["final_time"])["l1_error"]
    return {
        **_adaptive_row(res, cpu, err, levels, nz),
        "nx": nx,
        "steady": res.summary["steady"],
        "final_time": res.summary["final_time"],
    }


def run_adaptive_march(spec: dict, levels: int) -> dict:
    """One run of the adaptive steady curve at ``levels`` (``benchmarks/adaptive_march.py``):
    the cost is the CPU time of the whole ``dgseg.run`` (march, projection onto the nx x nz
    output mesh, summary; ``cpu_march`` the march alone), the error that of the march on its
    own adapted psi meshes (``dgseg.problems.march_error``, what the written output holds),
    computed on a second, identical march outside the timing."""
    nx, nz = spec["base"]
    case = xz_case(BASE_CFG, nx, nz, steady=True, extra=adaptive_changes(spec, levels))
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    m, err, cpu_march = march_error(case, levels)
    return {
        **_adaptive_row(res, cpu, err, levels, nz),
        "nx": nx,
        "cpu_march": cpu_march,
        "elements_final": int(m.march.n),
        "elements_max": int(m.elements_max or m.march.n),
        "dofs_max": int(m.dofs_max or m.march.ndofs),
        "steady": True,
    }


def run_adaptive_column(name: str, spec: dict, levels: int) -> dict:
    """One run of an adaptive column curve at ``levels``: the column problem on ``spec["base"]``
    coarse elements; the L1 error with 16 Gauss points per element of the final (adapted)
    mesh (``column_speed.l1_adapted``; ``l1_error_column`` at levels = 0)."""
    from column_speed import l1_adapted

    changes, _, _, t_end = column_problem(name)
    case = column_case(mesh__nz=spec["base"], output__every=t_end, **changes).replace(
        adaptive_changes(spec, levels)
    )
    c0 = time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu = time.process_time() - c0
    err = l1_adapted(res.semi, res.U) if levels else l1_error_column(res, exact_of(name))
    return _adaptive_row(res, cpu, err, levels, spec["base"])


def run_adaptive(name: str, spec: dict, levels: int) -> dict:
    if name != "xz":
        return run_adaptive_column(name, spec, levels)
    if spec["route"] == "steady":
        return run_adaptive_march(spec, levels)
    return run_adaptive_xz(spec, levels)


# ---------------------------------------------------------------------------- mesh ladders
def ladders(quick: bool) -> dict:
    """Meshes per problem: ``dg`` per p, ``steady`` per p (x-z), ``peer``."""
    if quick:
        col = {p: [10, 20] for p in range(4)}
        xz = {0: [(20, 10), (40, 20)], 1: [(20, 10), (40, 20)], 2: [(20, 10)], 3: [(20, 10)]}
        return {
            "smooth": {"dg": col, "peer": [20, 40]},
            "shocks": {"dg": col, "peer": [20, 40]},
            "graded": {"dg": col, "peer": [20, 40]},
            "xz": {"dg": xz, "steady": {1: [(20, 10), (40, 20)]}, "peer": [(20, 10), (40, 20)]},
        }
    smooth = {
        0: [20, 40, 80, 160, 320, 640, 1280],
        1: [10, 20, 40, 80, 160, 320, 640],
        2: [10, 20, 40, 80, 160, 320],
        3: [10, 20, 40, 80, 160],
    }
    shocks = {
        0: [25, 50, 100, 200, 400, 800, 1600],
        1: [25, 50, 100, 200, 400, 800, 1600],
        2: [25, 50, 100, 200, 400, 800],
        3: [25, 50, 100, 200, 400, 800],
    }
    graded = {
        0: [50, 100, 200, 400, 800, 1600, 3200, 6400, 12800],
        1: [50, 100, 200, 400, 800, 1600, 3200, 6400],
        2: [50, 100, 200, 400, 800, 1600, 3200],
        3: [50, 100, 200, 400, 800, 1600],
    }
    sq = [(20 * 2**i, 10 * 2**i) for i in range(6)]  # 20 x 10 .. 640 x 320
    return {
        "smooth": {"dg": smooth, "peer": [25, 50, 100, 200, 400, 800, 1600]},
        "shocks": {"dg": shocks, "peer": [25, 50, 100, 200, 400, 800, 1600, 3200]},
        "graded": {"dg": graded, "peer": [50, 100, 200, 400, 800, 1600, 3200, 6400, 12800]},
        "xz": {
            # time stepping: p = 1 to 320 x 160 (L1 ~ 3e-3; the largest run, minutes)
            "dg": {0: sq[0:5], 1: sq[0:5], 2: sq[0:3], 3: sq[0:2]},
            "steady": {0: sq[0:6], 1: sq[0:5], 2: sq[0:5], 3: sq[0:4]},
            # to 640 x 320: the peer's 320 x 160 grid stops just above 3e-3
            "peer": sq[0:6],
        },
    }


# ---------------------------------------------------------------------------- summaries
def observed_orders(runs: list[dict]) -> list[float | None]:
    out = []
    for a, b in zip(runs[:-1], runs[1:], strict=True):
        if a["error"] > 0 and b["error"] > 0:
            out.append(math.log(a["error"] / b["error"]) / math.log(a["h"] / b["h"]))
        else:
            out.append(None)
    return out


def fitted_order(runs: list[dict]) -> float | None:
    """Least-squares slope of log(error) against log(h) over the whole sequence."""
    pts = [(math.log(r["h"]), math.log(r["error"])) for r in runs if r["error"] > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _mesh(r: dict) -> str:
    base = f"{r['nx']}x{r['nz']}" if "nx" in r else f"nz={r['nz']}"
    return f"{base} L={r['levels']}" if "levels" in r else base


def cheapest(runs: list[dict], target: float) -> dict | None:
    ok = [r for r in runs if r["error"] <= target]
    if not ok:
        return None
    r = min(ok, key=lambda r: r["cpu"])
    keys = ("p", "nz", "nx", "ndofs", "cpu", "wall", "error", "rhs")
    return {k: r[k] for k in keys if k in r}


def crossover(runs: list[dict], target: float, key: str = "error") -> dict | None:
    """First mesh of a curve at or below ``target``; wall and CPU time there and, interpolated
    in log-log between the two bracketing meshes, where the curve crosses the target."""
    for i, r in enumerate(runs):
        if r[key] <= target:
            out = {"mesh": _mesh(r), "error": r[key], "wall": r["wall"], "cpu": r["cpu"]}
            a = runs[i - 1] if i > 0 else None
            for t in ("wall", "cpu"):
                if a is not None and a[key] > target and a[t] > 0 and r[t] > 0:
                    f = math.log(a[key] / target) / math.log(a[key] / r[key])
                    out[f"{t}_interpolated"] = math.exp(
                        math.log(a[t]) + f * (math.log(r[t]) - math.log(a[t]))
                    )
                else:
                    out[f"{t}_interpolated"] = r[t]
            return out
    return None


MEASURES = ("pointwise", "means")


def curves(res: dict, measure: str) -> dict[str, tuple[list[dict], str]]:
    """Every curve of a problem in one measure: label -> (runs, error key).

    ``pointwise``: int |phi_h - phi| (dgseg's ``error``; the peer's piecewise-constant field,
    ``error_pointwise``); ``means``: cell averages against exact cell averages (dgseg's
    ``error_means``; the peer's ``error``).
    The cheaper-step curves (``fast``) have both measures; the adaptive ones (``adaptive``) the
    pointwise one only (their elements differ in size, the cell-means measure is not defined
    for them here).
    """
    dg_key = "error" if measure == "pointwise" else "error_means"
    out = {f"dgseg p={k}": (r, dg_key) for k, r in res["runs"].items() if r}
    for k, r in res.get("fast", {}).items():
        if r:
            out[k] = (r, dg_key)
    for k, r in res.get("steady_mode", {}).items():
        if r:
            out[f"dgseg steady p={k}"] = (r, dg_key)
    for k, r in res.get("adaptive", {}).items():
        if r and measure == "pointwise":
            out[k] = (r, "error")
    if res.get("peer"):
        out["peer"] = (res["peer"], "error_pointwise" if measure == "pointwise" else "error")
    return out


def summarise(name: str, res: dict) -> dict:
    runs_by_key = res["runs"]
    allruns = [r for rs in runs_by_key.values() for r in rs]
    res["observed_orders"] = {k: observed_orders(r) for k, r in runs_by_key.items()}
    res["fitted_orders"] = {k: fitted_order(r) for k, r in runs_by_key.items()}
    res["cheapest"] = {f"{t:.0e}": cheapest(allruns, t) for t in TARGETS}
    if res.get("peer"):
        res["peer_orders"] = observed_orders(res["peer"])
    res["crossovers"] = {
        m: {
            label: {f"{t:.0e}": crossover(runs, t, key) for t in CROSS_TARGETS[name]}
            for label, (runs, key) in curves(res, m).items()
        }
        for m in MEASURES
    }
    res["peer_over_curve"] = {m: peer_ratios(res["crossovers"][m]) for m in MEASURES}
    res["best"] = {m: best_curves(res["crossovers"][m]) for m in MEASURES}
    return res


def route_of(label: str) -> str:
    """``steady`` for the x-marching curves, ``transient`` for the time-stepping ones."""
    return "steady" if "steady" in label else "transient"


def _ratio(peer: dict | None, c: dict | None) -> float | None:
    if peer is None or c is None:
        return None
    return peer["cpu_interpolated"] / c["cpu_interpolated"]


def peer_ratios(cx: dict) -> dict:
    """Per dgseg curve and target: the peer's interpolated CPU time to the target over the
    curve's (> 1: dgseg is faster); None where either does not reach it."""
    peer = cx.get("peer", {})
    return {
        label: {t: _ratio(peer.get(t), c) for t, c in x.items()}
        for label, x in cx.items()
        if label != "peer"
    }


def best_curves(cx: dict) -> dict:
    """Per route (time stepping, x-march) and target: the dgseg curve with the smallest
    interpolated CPU time to the target, that time, the peer's, and peer over dgseg."""
    peer = cx.get("peer", {})
    out: dict = {}
    for label, x in cx.items():
        if label == "peer":
            continue
        route = out.setdefault(route_of(label), {})
        for t, c in x.items():
            b = route.get(t)
            if c is not None and (b is None or c["cpu_interpolated"] < b["cpu_interpolated"]):
                p = peer.get(t)
                route[t] = {
                    "curve": label,
                    "mesh": c["mesh"],
                    "error": c["error"],
                    "cpu_interpolated": c["cpu_interpolated"],
                    "peer_cpu_interpolated": None if p is None else p["cpu_interpolated"],
                    "peer_over_dgseg": _ratio(p, c),
                }
            else:
                route.setdefault(t, None)
    return out


def config_note(configs: list[dict]) -> str:
    """'' for the default configurations, else the limiters/integrators/CFL run (figure title)."""
    lims = sorted({c["limiter"] or "each problem's" for c in configs})
    ints = sorted({c["integrator"] for c in configs})
    cfls = sorted({c["cfl"] for c in configs if c["cfl"]})
    if lims == ["each problem's"] and ints == ["ssprk3"] and not cfls:
        return ""
    note = f"dgseg limiter {', '.join(lims)}; integrator {', '.join(ints)}"
    return note + (f"; cfl {', '.join(map(str, cfls))}" if cfls else "")


def curve_style(label: str, res: dict) -> dict:
    """Line style of a curve: the peer black and thick, adaptive dashed, the x-march dotted
    (dash-dotted when adaptive too), the cheaper-step uniform curves thin with diamonds."""
    if label == "peer":
        return dict(color="k", marker="s", ls="-", lw=2)
    adaptive = label in res.get("adaptive", {})
    if "steady" in label:
        return dict(marker="*", ls="-.", lw=1.6) if adaptive else dict(marker="^", ls=":")
    if adaptive:
        return dict(marker="v", ls="--", lw=1.6)
    if label in res.get("fast", {}):
        return dict(marker="D", ls="-", lw=1.0)
    return dict(marker="o", ls="-")


def plot(results: dict, path, quick: bool, cost: str = "cpu", note: str = "") -> None:
    plt = C.matplotlib_agg()
    n = len(results)
    fig, axes = plt.subplots(2, n, figsize=(5.0 * n, 9.6), squeeze=False)
    for row, measure in enumerate(MEASURES):
        for ax, (name, res) in zip(axes[row], results.items(), strict=True):
            for label, (runs, key) in curves(res, measure).items():
                ax.loglog(
                    [r[cost] for r in runs],
                    [r[key] for r in runs],
                    ms=4,
                    label=label,
                    **curve_style(label, res),
                )
            for t in CROSS_TARGETS[name]:
                ax.axhline(t, color="grey", lw=0.6, ls=":")
            ax.set_title(f"{name}: L1 of the " + ("solution" if row == 0 else "cell means"))
            ax.set_xlabel(
                "CPU time of the run, one thread [s]"
                if cost == "cpu"
                else "wall time of the run, one thread [s]"
            )
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=6)
        axes[row][0].set_ylabel("L1 error" + (" (pointwise)" if row == 0 else " (cell means)"))
    fig.suptitle(
        "work-precision: dgseg (numba, 1 thread) and the PyClaw peer (classic, MC, CFL 0.9)"
        + (" (quick)" if quick else "")
        + (f"\n{note}" if note else "")
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report(results: dict) -> None:
    for name, res in results.items():
        print(f"\n== {name}: L1 (pointwise; of cell means) and wall time per mesh")
        rows = []
        by_means = curves(res, "means")
        for label, (runs, key) in curves(res, "pointwise").items():
            means = by_means[label][1] if label in by_means else None
            for r in runs:
                rows.append(
                    {
                        "curve": label,
                        "mesh": _mesh(r),
                        "L1": r[key],
                        "L1 means": r[means] if means else None,
                        "wall": r["wall"],
                        "cpu": r["cpu"],
                        "rep": r.get("repeats"),
                        "steady": r.get("steady"),
                    }
                )
        cols = [
            ("curve", "curve", ""),
            ("mesh", "mesh", ""),
            ("L1", "L1", "{:.2e}"),
            ("L1 means", "L1 of means", "{:.2e}"),
            ("wall", "wall s", "{:.3g}"),
            ("cpu", "cpu s", "{:.3g}"),
            ("rep", "repeats", "{}"),
        ]
        if name == "xz":
            cols.append(("steady", "steady", "{}"))
        print(C.table(rows, cols))
        for m in MEASURES:
            print(f"-- {name}, {m}: crossovers (first mesh at or below; interpolated CPU time)")
            rows = []
            for label, cx in res["crossovers"][m].items():
                row = {"curve": label}
                for t, c in cx.items():
                    row[t] = (
                        "not reached"
                        if c is None
                        else f"{c['mesh']} cpu {c['cpu']:.3g} s (~{c['cpu_interpolated']:.3g}), "
                        f"wall {c['wall']:.3g} s"
                    )
                rows.append(row)
            targets = [f"{t:.0e}" for t in CROSS_TARGETS[name]]
            cols = [("curve", "curve", "")] + [(t, f"L1 <= {t}", "") for t in targets]
            print(C.table(rows, cols))
            print(f"-- {name}, {m}: time to target (interpolated CPU s) and peer / curve")
            rows = []
            for label, cx in res["crossovers"][m].items():
                row = {"curve": label}
                for t, c in cx.items():
                    ratio = res["peer_over_curve"][m].get(label, {}).get(t)
                    row[t] = (
                        "-"
                        if c is None
                        else f"{c['cpu_interpolated']:.3g} s"
                        + ("" if ratio is None else f" (peer/this {ratio:.2f})")
                    )
                rows.append(row)
            print(C.table(rows, cols))
            for route, best in res["best"][m].items():
                for t, b in best.items():
                    if b is not None:
                        ratio = b["peer_over_dgseg"]
                        print(
                            f"   best {route} to {t}: {b['curve']} {b['cpu_interpolated']:.3g} s"
                            + ("" if ratio is None else f", peer/dgseg {ratio:.2f}")
                        )


def warm_up(configs: list[dict], names, extra: bool) -> None:
    if extra:  # compile the kernels of the cheaper-step and adaptive curves
        for name in names:
            for changes in FAST_CURVES.get(name, {}).values():
                run_xz_dg(BASE_CFG, 4, 2, tol=1e-3, extra=changes)
            for spec in ADAPTIVE_CURVES.get(name, {}).values():
                run_adaptive(name, spec, max(spec["levels"][:2]))
    for cfg in configs:
        for name in names:
            if name == "xz":
                run_xz_dg(cfg, 4, 2, tol=1e-3)
                try:
                    run_xz_dg(cfg, 4, 2, steady=True)
                except CaseError as e:  # the steady mode may not take every limiter
                    print(f"steady mode, {cfg['key']}: {e} (its runs will be marked failed)")
            else:
                run_column_dg(name, cfg, 4)


def run_extra_curves(name: str, res: dict, lad: dict, quick: bool) -> None:
    """The curves of :data:`FAST_CURVES` (on the meshes of the default curve of their p) and
    :data:`ADAPTIVE_CURVES` (at their ``levels``, the first two with ``quick``) of one problem,
    into ``res["fast"]`` and ``res["adaptive"]``."""
    for label, changes in FAST_CURVES.get(name, {}).items():
        p = changes["solver.order"]
        res.setdefault("fast", {})[label] = rows = []
        for m in lad[name]["dg"].get(p, []):
            r = _median_run(lambda m=m, e=changes: run_xz_dg(BASE_CFG, *m, extra=e))
            if "failed" in r:
                print(f"{name:6s} {label} {m!s} failed: {r['failed']}")
                res.setdefault("failed", []).append({"key": label, "mesh": m, **r})
                continue
            r.update(p=p, integrator=changes["solver.integrator"])
            rows.append(r)
            print(
                f"{name:6s} {label:36s} {_mesh(r):>10s} cpu={r['cpu']:8.3f} s"
                f" ({r['repeats']}x) L1={r['error']:.3e} means={r['error_means']:.3e}",
                flush=True,
            )
    for label, spec in ADAPTIVE_CURVES.get(name, {}).items():
        res.setdefault("adaptive", {})[label] = rows = []
        for levels in spec["levels"][:2] if quick else spec["levels"]:
            r = _median_run(lambda lv=levels, sp=spec: run_adaptive(name, sp, lv))
            if "failed" in r:
                print(f"{name:6s} {label} L={levels} failed: {r['failed']}")
                res.setdefault("failed", []).append({"key": label, "levels": levels, **r})
                continue
            r.update(route=spec["route"], p=spec["case"]["solver.order"])
            rows.append(r)
            print(
                f"{name:6s} {label:36s} {_mesh(r):>10s} cpu={r['cpu']:8.3f} s"
                f" ({r['repeats']}x) L1={r['error']:.3e} elements_max={r['elements_max']}",
                flush=True,
            )


def peer_status(want: bool) -> tuple[bool, str | None]:
    if not want:
        return False, "peer skipped (--no-peer)"
    from peer import pyclaw_peer

    if not pyclaw_peer.available():
        return False, "peer skipped: clawpack is not installed (pip install .[peer])"
    return True, None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two coarse meshes per order")
    ap.add_argument("--outdir", default=None, help="output directory (default benchmarks/results)")
    ap.add_argument(
        "--only",
        choices=PROBLEMS,
        action="append",
        help="run only these problems; the others are taken from the existing JSON",
    )
    ap.add_argument("--orders", default="0,1,2,3", help="dgseg orders p, comma-separated")
    ap.add_argument(
        "--limiter",
        default=None,
        help="dgseg limiters, comma-separated (solver.limiter); default: each problem's own",
    )
    ap.add_argument("--integrator", default="ssprk3", help="dgseg integrators, comma-separated")
    ap.add_argument("--cfl", type=float, default=None, help="solver.cfl (default: as documented)")
    ap.add_argument("--no-peer", action="store_true", help="leave the PyClaw peer out")
    ap.add_argument(
        "--no-extra",
        action="store_true",
        help="leave the cheaper-step and adaptive curves (FAST_CURVES, ADAPTIVE_CURVES) out",
    )
    ap.add_argument(
        "--report", action="store_true", help="print the tables and redraw the figure from the JSON"
    )
    ap.add_argument("--cost", choices=("cpu", "wall"), default="cpu", help="the figure's time axis")
    args = ap.parse_args(argv)
    old = (C.RESULTS if args.outdir is None else pathlib.Path(args.outdir)) / (
        f"work_precision{'_quick' if args.quick else ''}.json"
    )
    if args.report:
        # the derived parts (orders, cheapest runs, crossovers) are recomputed from the runs in
        # the file, which stay as measured; the file says which command and commit did that
        data = json.loads(old.read_text())
        results = {n: summarise(n, r) for n, r in data["results"].items()}
        report(results)
        png = C.png_path("work_precision", args.outdir, args.quick)
        plot(results, png, args.quick, args.cost, config_note(data.get("configurations", [])))
        data["results"] = results
        data["summary_recomputed"] = C.record(argv, threads=1)["provenance"]
        C.write_json("work_precision", data, args.outdir, args.quick)
        return 0
    C.set_threads(1)
    configs = configurations(
        [int(p) for p in args.orders.split(",")],
        args.limiter.split(",") if args.limiter else [None],
        args.integrator.split(","),
        args.cfl,
    )
    names = args.only or list(PROBLEMS)
    try:  # a misspelt limiter or integrator: one line and exit 2, before anything runs
        for cfg in configs:
            xz_case(cfg, 4, 2)
            column_case(
                solver__limiter=cfg["limiter"] or "tvb", solver__integrator=cfg["integrator"]
            )
    except CaseError as e:
        print(f"error: {e}")
        return 2
    with_peer, note = peer_status(not args.no_peer)
    if note:
        print(note)
    peer_check = None
    if with_peer:
        from peer import pyclaw_peer

        peer_check = max(pyclaw_peer.godunov_check(k) for k in (0.05, 1.0, K_SH, 20.0))
        print(f"peer Riemann solver against dgseg's godunov_flux: max diff {peer_check:.1e}")
        if not peer_check < 1e-12:
            raise SystemExit("the peer's Godunov flux disagrees with godunov_flux")
        pyclaw_peer.run_column(2.0, 1.0, np.full(8, 0.4), 0.1)  # warm-up (imports, build)
        pyclaw_peer.run_section(2.0, 1.0, lambda z: 1 + 0 * z, lambda z: 0.5 + 0 * z, 0.5,
                                1.0, 4, 2, 0.05, 0.0)  # fmt: skip
    warm_up(configs, names, not args.no_extra)
    lad = ladders(args.quick)
    results: dict[str, dict] = {}
    started = time.perf_counter()
    for name in names:
        res: dict = {"runs": {}}
        for cfg in configs:
            meshes = lad[name]["dg"].get(cfg["p"], [])
            res["runs"][cfg["key"]] = rows = []
            for m in meshes:
                if name == "xz":
                    r = _median_run(lambda m=m, c=cfg: run_xz_dg(c, *m))
                else:
                    r = _median_run(lambda m=m, c=cfg, n=name: run_column_dg(n, c, m))
                if "failed" in r:
                    print(f"{name:6s} dgseg {cfg['key']:>6s} {m!s:>10s} failed: {r['failed']}")
                    res.setdefault("failed", []).append({"key": cfg["key"], "mesh": m, **r})
                    continue
                r.update(p=cfg["p"], limiter=cfg["limiter"] or DEFAULT_LIMITER[name])
                r["integrator"] = cfg["integrator"]
                rows.append(r)
                print(
                    f"{name:6s} dgseg {cfg['key']:>6s} {_mesh(r):>10s} wall={r['wall']:8.3f} s"
                    f" ({r['repeats']}x) L1={r['error']:.3e} means={r['error_means']:.3e}",
                    flush=True,
                )
            if name == "xz":
                smeshes = lad[name]["steady"].get(cfg["p"], [])
                res.setdefault("steady_mode", {})[cfg["key"]] = srows = []
                for m in smeshes:
                    r = _median_run(lambda m=m, c=cfg: run_xz_dg(c, *m, steady=True))
                    if "failed" in r:
                        print(f"{name:6s} steady {cfg['key']:>5s} {m!s:>10s} failed: {r['failed']}")
                        res.setdefault("failed", []).append({"key": f"steady {cfg['key']}", **r})
                        continue
                    r.update(p=cfg["p"], limiter=cfg["limiter"] or DEFAULT_LIMITER[name])
                    srows.append(r)
                    print(
                        f"{name:6s} steady {cfg['key']:>5s} {_mesh(r):>10s} "
                        f"wall={r['wall']:8.3f} s ({r['repeats']}x) L1={r['error']:.3e}",
                        flush=True,
                    )
        if not args.no_extra:
            run_extra_curves(name, res, lad, args.quick)
        if with_peer:
            res["peer"] = []
            for m in lad[name]["peer"]:
                if name == "xz":
                    r = _median_run(lambda m=m: run_xz_peer(*m))
                else:
                    r = _median_run(lambda m=m, n=name: run_column_peer(n, m))
                res["peer"].append(r)
                print(
                    f"{name:6s} peer         {_mesh(r):>10s} wall={r['wall']:8.3f} s"
                    f" ({r['repeats']}x) L1={r['error']:.3e} pointwise={r['error_pointwise']:.3e}",
                    flush=True,
                )
        results[name] = summarise(name, res)
    run_wall = time.perf_counter() - started
    if args.only and old.exists():
        prev = json.loads(old.read_text())["results"]
        for name in PROBLEMS:
            if name not in results and name in prev:
                results[name] = summarise(name, prev[name])
    results = {name: results[name] for name in PROBLEMS if name in results}
    report(results)
    data = {
        "benchmark": "work_precision",
        "description": "L1 error against CPU time (one thread): dgseg p = 0..3, its cheaper-step "
        "and adaptive curves, and the PyClaw peer (classic, MC limiter, exact Godunov Riemann "
        "solver)",
        "quick": args.quick,
        **C.record(argv, threads=1),
        "runs_wall_s": run_wall,
        "targets": list(TARGETS),
        "crossover_targets": {k: list(v) for k, v in CROSS_TARGETS.items()},
        "timing": f"median of {REPEATS} runs below {REPEAT_BELOW} s wall, one run above",
        "configurations": configs,
        "fast_curves": {} if args.no_extra else FAST_CURVES,
        "adaptive_curves": {} if args.no_extra else ADAPTIVE_CURVES,
        "adaptive_levels_run": "the first two of each curve's levels" if args.quick else "all",
        "peer": {
            "included": with_peer,
            "note": note,
            "solver": "clawpack.pyclaw ClawSolver1D/2D (classic), order 2, MC limiter, "
            "cfl_desired 0.9, cfl_max 1.0, transverse_waves 2 (unsplit), Fortran kernels",
            "riemann": "benchmarks/peer/rp_segregation.f90 (exact Godunov flux)",
            "godunov_check_max_diff": peer_check,
            "clawpack": _clawpack_version() if with_peer else None,
        },
        "problems": {
            "smooth": {
                "k": K_SM,
                "S": S_SM,
                "t": T_SM,
                "limiter": "bounds",
                "cfl": "0.9 (0.3 at p=3)",
            },
            "shocks": {
                "k": K_SH,
                "S": S_SH,
                "phi0": PHI0_SH,
                "t": T_SH,
                "limiter": "tvb",
                "cfl": 0.9,
            },
            "graded": {
                "k": K_GR,
                "S": S_GR,
                "phi0": PHI0_GR,
                "t": T_GR,
                "limiter": DEFAULT_LIMITER["graded"],
                "initial": "normally-graded",
                "cfl": 0.9,
            },
            "xz": {
                "case": "dgseg.problems.SECTION",
                "length": section_case().mesh.length,
                "limiter": section_case().solver.limiter,
                "steady_tol": TOL_XZ,
                "t_end": T_END_XZ,
            },
        },  # fmt: skip
        "results": {
            name: {
                **res,
                "runs": {str(k): r for k, r in res["runs"].items()},
            }
            for name, res in results.items()
        },
    }
    path = C.write_json("work_precision", data, args.outdir, args.quick)
    png = C.png_path("work_precision", args.outdir, args.quick)
    plot(results, png, args.quick, args.cost, config_note(configs))
    print(f"wrote {path} (runs took {run_wall:.0f} s)")
    return 0


def _clawpack_version() -> str | None:
    try:
        from importlib.metadata import version

        return version("clawpack")
    except Exception:  # noqa: BLE001
        return None


if __name__ == "__main__":
    raise SystemExit(main())
