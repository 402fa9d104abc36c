"""Figures of the paper's kind from a case and its outputs (``dgseg plot``, ``[plot]`` tables).

* ``plot.figure = "field"``: phi(x, z) snapshots (TBT14 figure 2) at ``plot.times`` and at the
  last saved step, read back from ``NAME.h5`` (the DG coefficients, evaluated on a sampling grid
  of 2 (p + 1) points per element edge) with the exact shock lines over the last step where an
  exact solution exists (constant S).  Scene z: one space-time picture phi(t, z).
* ``plot.figure = "shock-lines"`` (kind exact, scene xz): TBT14 figure 1, the shock lines of the
  case's flux beside Gray & Thornton's for each ``plot.phi0``.
* ``plot.mesh = true``: the element edges over the colours, those of the mesh of the step each
  picture shows (:func:`mesh_edges`); scene z: the element ends of every saved step as
  horizontal lines over the time that step covers in the space-time picture
  (:func:`column_mesh_edges`), so the refinement is seen following the shocks.

Adapted meshes (``[mesh] levels > 0``): every saved step has its own mesh, and the pictures are
drawn from what the output file holds, read through :mod:`dgseg.io.series_mesh` (the point field
phi on the step's cells), so they depend on the layout of the output only, not on the scheme that
wrote it: phi is sampled on a regular grid fine enough for the smallest element (2 (p + 1) points
per edge, at most ``MAX_SAMPLES`` along an axis), linearly (bilinearly) inside each output cell,
which is the DG solution itself for p <= 1 with one sub-cell per element.  Uniform meshes keep
the evaluation of the DG coefficients described above.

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
from .io.series_mesh import (
    SeriesStep,
    column_faces,
    element_boxes,
    element_edges,
    read_series_steps,
    sample_1d,
    sample_2d,
    uniform_boxes,
)
from .physics import make_velocity
from .plots import exact_overlay, plot_field, plot_figure1
from .runs.compose import build_semidiscretisation
from .runs.exact import exact_at, exact_solution
from .runs.steady import run_steady

Array = np.ndarray

#: the most samples along one axis of an adapted mesh's picture (a few per pixel of the PNG)
MAX_SAMPLES = {"z": 4096, "x": 2400}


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
    plot = case.data.get("plot") or {"figure": "field", "exact_lines": True, "mesh": False}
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


def mesh_edges(step: SeriesStep, subcells: int | None = None) -> Array:
    """The element edges of a saved x-z step as segments (m, 2, 2) ``[(x0, z0), (x1, z1)]``:
    every face once, a hanging face as its finer halves (``series_mesh.element_edges``)."""
    return element_edges(*element_boxes(step.points, step.cells, subcells))


def _time_spans(times: Array) -> tuple[Array, Array]:
    """The time each saved step covers in the space-time picture: the cells matplotlib's
    ``pcolormesh`` draws around the given times (midway to the neighbours)."""
    t = np.asarray(times, dtype=float)
    if t.size == 1:
        return t - 0.5, t + 0.5
    half = 0.5 * np.diff(t)
    edges = np.r_[t[0] - half[0], t[:-1] + half, t[-1] + half[-1]]
    return edges[:-1], edges[1:]


def _column_segments(starts: Array, ends: Array, faces: list[Array]) -> Array:
    """Horizontal segments ``[(t0, z), (t1, z)]``: the faces of each run of steps."""
    segs = [
        np.stack(
            [np.column_stack([np.full(f.size, t0), f]), np.column_stack([np.full(f.size, t1), f])],
            axis=1,
        )
        for t0, t1, f in zip(starts, ends, faces, strict=True)
    ]
    return np.concatenate(segs) if segs else np.empty((0, 2, 2))


def column_mesh_edges(steps: list[SeriesStep], times: Array, subcells: int | None = None) -> Array:
    """The element ends of a column's saved steps as segments ``[(t0, z), (t1, z)]`` of the
    space-time picture phi(t, z): for each run of consecutive steps on one mesh, one segment per
    face (both walls included) over the time the run covers (:func:`_time_spans`)."""
    lo_t, hi_t = _time_spans(times)
    faces: dict[str, Array] = {}
    starts, ends, runs = [], [], []
    for i, step in enumerate(steps):
        if step.mesh not in faces:
            faces[step.mesh] = column_faces(*element_boxes(step.points, step.cells, subcells))
        if runs and step.mesh == steps[i - 1].mesh:
            ends[-1] = hi_t[i]
            continue
        starts.append(lo_t[i])
        ends.append(hi_t[i])
        runs.append(faces[step.mesh])
    return _column_segments(np.array(starts), np.array(ends), runs)


def _has_step_meshes(h5_path: Path) -> bool:
    """Whether a saved step names its own mesh (an adapted run, whatever the case says now)."""
    with h5py.File(h5_path, "r") as f:
        return any("mesh" in g.attrs for g in f.get("steps", {}).values())


def _plot_dg_fields(case: Case, outdir: Path, plot: dict) -> list[dict[str, Any]]:
    h5 = outdir / f"{case.name}.h5"
    times = _steps(h5)
    if case.mesh.get("levels", 0) > 0 or _has_step_meshes(h5):
        return _plot_adapted_fields(case, outdir, plot, h5, times)
    semi = build_semidiscretisation(case)
    per = 2 * (case.solver.order + 1)
    x, z = sampling_grid(semi, per)
    nsub = case.output.subcells
    out = []
    with h5py.File(h5, "r") as f:
        if case.scene == "z":
            U = np.stack([f[f"raw/{i:06d}/coefficients"][()] for i in range(len(times))])
            phi = np.stack([evaluate(semi, u, None, z) for u in U], axis=1)  # (nz, nt)
            edges = None
            if plot["mesh"]:
                edges = column_mesh_edges(read_series_steps(h5), times, nsub)
            res = plot_field(
                outdir / f"{case.name}.png",
                times,
                z,
                phi,
                title=f"{case.name}: phi(t, z)",
                xlabel="t",
                edges=edges,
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
            edges = mesh_edges(read_series_steps(h5, [i])[0], nsub) if plot["mesh"] else None
            res = plot_field(
                outdir / (f"{case.name}.png" if steady else f"{case.name}-t{times[i]:g}.png"),
                x,
                z,
                phi,
                shocks=lines,
                title=_title(case, when),
                figsize=(10.0, 3.0),
                edges=edges,
            )
            res["time"] = float(times[i])
            res["step"] = i
            out.append(res)
    return out


def _samples(lo: Array, hi: Array, start: float, stop: float, per: int, cap: int) -> Array:
    """Cell centres of a regular grid on [start, stop] with ``per`` cells across the smallest
    element (``hi - lo``), at most ``cap`` of them."""
    h = float(np.min(hi - lo))
    n = min(cap, max(1, int(np.ceil((stop - start) / h - 1e-9)) * per))
    return start + (np.arange(n) + 0.5) * (stop - start) / n


def _plot_adapted_fields(
    case: Case, outdir: Path, plot: dict, h5: Path, times: Array
) -> list[dict[str, Any]]:
    """The figures of an adapted run, from the meshes and phi of its saved steps (module
    docstring); each result also carries ``elements``, the element count of the step shown."""
    nsub = case.output.subcells
    per = 2 * (case.solver.order + 1)
    levels = case.mesh.levels
    if case.scene == "z":
        steps = read_series_steps(h5)
        boxes = {s.mesh: element_boxes(s.points, s.cells, nsub) for s in steps}
        lo = np.concatenate([b[0] for b in boxes.values()])
        hi = np.concatenate([b[1] for b in boxes.values()])
        z = _samples(lo[:, 0], hi[:, 0], float(lo.min()), float(hi.max()), per, MAX_SAMPLES["z"])
        phi = np.stack([sample_1d(s, z) for s in steps], axis=1)  # (nz, nt)
        edges = column_mesh_edges(steps, times, nsub) if plot["mesh"] else None
        n_last = boxes[steps[-1].mesh][0].shape[0]
        res = plot_field(
            outdir / f"{case.name}.png",
            times,
            z,
            phi,
            title=f"{case.name}: phi(t, z), {case.mesh.nz} elements, {levels} levels "
            f"({n_last} at the end)",
            xlabel="t",
            edges=edges,
        )
        res["elements"] = n_last
        return [res]
    picked = _pick(times, plot.get("times", []))
    out = []
    for i, step in zip(picked, read_series_steps(h5, picked), strict=True):
        lo, hi = element_boxes(step.points, step.cells, nsub)
        x = _samples(lo[:, 0], hi[:, 0], float(lo[:, 0].min()), float(hi[:, 0].max()), per,
                     MAX_SAMPLES["x"])  # fmt: skip
        z = _samples(lo[:, 1], hi[:, 1], float(lo[:, 1].min()), float(hi[:, 1].max()), per,
                     MAX_SAMPLES["z"] // 4)  # fmt: skip
        phi = sample_2d(step, x, z)
        last = i == len(times) - 1
        lines = _exact_lines(case, x) if (last and plot["exact_lines"]) else None
        steady = case.time.mode == "steady"
        when = "steady mode" if steady else f"t = {times[i]:g}"
        title = _title(case, when).removesuffix(")") + f", {levels} levels: {lo.shape[0]} elements)"
        res = plot_field(
            outdir / (f"{case.name}.png" if steady else f"{case.name}-t{times[i]:g}.png"),
            x,
            z,
            phi,
            shocks=lines,
            title=title,
            figsize=(10.0, 3.0),
            edges=element_edges(lo, hi) if plot["mesh"] else None,
        )
        res.update(time=float(times[i]), step=i, elements=lo.shape[0])
        out.append(res)
    return out


def _plot_exact_field(case: Case, outdir: Path, plot: dict) -> list[dict[str, Any]]:
    mesh = plot["mesh"]
    if case.scene == "z":
        t = np.linspace(0.0, case.time.end, 201)
        z = (np.arange(4 * case.mesh.nz) + 0.5) / (4 * case.mesh.nz)
        phi = np.stack([exact_at(case, ti, None, z) for ti in t], axis=1)
        edges = None
        if mesh:  # the case's mesh over the whole time
            faces = column_faces(*uniform_boxes(case.mesh.nz))
            lo_t, hi_t = _time_spans(t)
            edges = _column_segments(lo_t[:1], hi_t[-1:], [faces])
        res = plot_field(
            outdir / f"{case.name}.png", t, z, phi, xlabel="t", title=case.name, edges=edges
        )
        return [res]
    x = (np.arange(4 * case.mesh.nx) + 0.5) * case.mesh.length / (4 * case.mesh.nx)
    z = (np.arange(4 * case.mesh.nz) + 0.5) / (4 * case.mesh.nz)
    X, Z = np.meshgrid(x, z)
    lines = _exact_lines(case, x) if plot["exact_lines"] else None
    edges = None
    if mesh:
        edges = element_edges(*uniform_boxes(case.mesh.nz, case.mesh.nx, case.mesh.length))
    res = plot_field(
        outdir / f"{case.name}.png",
        x,
        z,
        exact_at(case, 0.0, X, Z),
        shocks=lines,
        title=f"{case.name} (exact)",
        figsize=(10.0, 3.0),
        edges=edges,
    )
    return [res]
