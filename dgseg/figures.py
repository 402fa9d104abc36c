"""Figures of the paper's kind from a case and its outputs (``dgseg plot``, ``[plot]`` tables).

* ``plot.figure = "field"``: phi(x, z) snapshots (TBT14 figure 2) at ``plot.times`` and at the
  last saved step, read back from ``NAME.h5`` (the DG coefficients, evaluated on a sampling grid
  of 2 (p + 1) points per element edge) with the exact shock lines over the last step where an
  exact solution exists (constant S).  Scene z: one space-time picture phi(t, z).
* ``plot.figure = "shock-lines"`` (kind exact, scene xz): TBT14 figure 1, the shock lines of the
  case's flux beside Gray & Thornton's for each ``plot.phi0``.

Every function returns what it drew (``dgseg.plots`` reads it back from the artists), so tests can
compare the picture's data with the solver's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .case import Case
from .dg.fields import evaluate, midpoint_grid
from .errors import CaseError
from .physics import make_velocity
from .plots import exact_overlay, plot_field, plot_figure1
from .runs.compose import build_semidiscretisation
from .runs.exact import exact_at, exact_solution
from .runs.steady import run_steady

Array = np.ndarray


def _steps(h5_path: Path) -> Array:
    if not h5_path.exists():
        raise CaseError("plot", str(h5_path), "no outputs to plot: run the case first")
    with h5py.File(h5_path, "r") as f:
        return f["time"][()]


def _pick(times: Array, wanted: list[float]) -> list[int]:
    """Indices of the saved steps nearest to the wanted times, plus the last step."""
    idx = [int(np.argmin(np.abs(times - t))) for t in wanted]
    idx.append(len(times) - 1)
    return sorted(set(idx))


def sampling_grid(semi, per_element: int) -> tuple[Array | None, Array]:
    """Cell centres of a grid with ``per_element`` cells per element edge (1-D x, z arrays)."""
    return midpoint_grid(semi, per_element)


def plot_case(case: Case, outdir: str | Path = "out") -> list[dict[str, Any]]:
    """Write the PNGs the case's ``[plot]`` table asks for; returns what each one drew."""
    outdir = Path(outdir)
    plot = case.data.get("plot") or {"figure": "field", "exact_lines": True}
    if plot["figure"] == "shock-lines":
        phi0s = plot.get("phi0") or [case.inflow.phi0]
        res = plot_figure1(
            outdir / f"{case.name}.png",
            s=case.mixture.size_ratio,
            a=case.mixture.a,
            S=case.S,
            phi0s=phi0s,
            alpha=case.flow.alpha,
        )
        return [res]
    if case.kind == "exact":
        return _plot_exact_field(case, outdir, plot)
    return _plot_dg_fields(case, outdir, plot)


def _exact_lines(case: Case, x: Array) -> dict | None:
    """Exact shock lines (constant S); for the Bagnold shear rate, which has no exact solution,
    a contour of the steady-mode solution instead (:func:`march_lines`)."""
    if case.scene != "xz":
        return None
    if case.flow.shear_rate != "constant":
        return march_lines(case, x)
    velocity = make_velocity(case.flow.velocity, case.flow.alpha)
    sol = exact_solution(case)
    return exact_overlay(sol, x, velocity, fan_edges=case.inflow.kind != "homogeneous")


def march_lines(case: Case, x: Array) -> dict:
    """A contour of the x-marched steady state (``time.mode = "steady"``), as a reference line:
    homogeneous inflow, the lower shock (lowest height where phi falls below (1 + phi0) / 2);
    graded inflow, the middle of the fan (highest height where phi is below 1/2)."""
    res = run_steady(case.replace({"time.mode": "steady"}), write=False, quiet=True)
    z = np.linspace(0.0, 1.0, 2001)
    X, Z = np.meshgrid(x, z)
    phi = res.phi_at_points(X, Z)
    homogeneous = case.inflow.kind == "homogeneous"
    level = 0.5 * (1.0 + case.inflow.phi0) if homogeneous else 0.5
    zs = np.full(x.size, np.nan)
    for i in range(x.size):
        below = np.nonzero(phi[:, i] < level)[0]
        if below.size:
            k = below[0] if homogeneous else below[-1]
            if 0 < k < z.size - 1:
                zs[i] = z[k]
    name = "steady mode: lower shock" if homogeneous else "steady mode: phi = 1/2"
    return {name: (x, zs)}


def _title(case: Case, when: str) -> str:
    kind = "homogeneous" if case.inflow.kind == "homogeneous" else "normally graded"
    if case.flow.shear_rate == "constant":
        rate = f"constant S = {case.S:g}"
    else:
        rate = f"Bagnold shear rate, M = {case.flow.M:g}"
    return f"{case.name}: {kind} inflow, {rate}, {when} ({case.mesh.nx} x {case.mesh.nz})"


def _plot_dg_fields(case: Case, outdir: Path, plot: dict) -> list[dict[str, Any]]:
    h5 = outdir / f"{case.name}.h5"
    times = _steps(h5)
    semi = build_semidiscretisation(case)
    per = 2 * (case.solver.order + 1)
    x, z = sampling_grid(semi, per)
    out = []
    with h5py.File(h5, "r") as f:
        if case.scene == "z":
            U = np.stack([f[f"raw/{i:06d}/coefficients"][()] for i in range(len(times))])
            phi = np.stack([evaluate(semi, u, None, z) for u in U], axis=1)  # (nz, nt)
            res = plot_field(
                outdir / f"{case.name}.png",
                times,
                z,
                phi,
                title=f"{case.name}: phi(t, z)",
                xlabel="t",
            )
            return [res]
        X, Z = np.meshgrid(x, z)
        for i in _pick(times, plot.get("times", [])):
            U = f[f"raw/{i:06d}/coefficients"][()]
            phi = evaluate(semi, U, X, Z)
            last = i == len(times) - 1
            lines = _exact_lines(case, x) if (last and plot["exact_lines"]) else None
            steady = case.time.mode == "steady"
            when = "steady mode" if steady else f"t = {times[i]:g}"
            res = plot_field(
                outdir / (f"{case.name}.png" if steady else f"{case.name}-t{times[i]:g}.png"),
                x,
                z,
                phi,
                shocks=lines,
                title=_title(case, when),
                figsize=(10.0, 3.0),
            )
            res["time"] = float(times[i])
            res["step"] = i
            out.append(res)
    return out


def _plot_exact_field(case: Case, outdir: Path, plot: dict) -> list[dict[str, Any]]:
    if case.scene == "z":
        t = np.linspace(0.0, case.time.end, 201)
        z = (np.arange(4 * case.mesh.nz) + 0.5) / (4 * case.mesh.nz)
        phi = np.stack([exact_at(case, ti, None, z) for ti in t], axis=1)
        return [plot_field(outdir / f"{case.name}.png", t, z, phi, xlabel="t", title=case.name)]
    x = (np.arange(4 * case.mesh.nx) + 0.5) * case.mesh.length / (4 * case.mesh.nx)
    z = (np.arange(4 * case.mesh.nz) + 0.5) / (4 * case.mesh.nz)
    X, Z = np.meshgrid(x, z)
    lines = _exact_lines(case, x) if plot["exact_lines"] else None
    res = plot_field(
        outdir / f"{case.name}.png",
        x,
        z,
        exact_at(case, 0.0, X, Z),
        shocks=lines,
        title=f"{case.name} (exact)",
        figsize=(10.0, 3.0),
    )
    return [res]
