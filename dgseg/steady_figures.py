"""Figure 2 of TBT14 from the outputs of a run: transient and steady phi(x, z) snapshots.

:func:`figure2_panels` reads ``NAME.h5`` of a finished run of a scene-xz case (time-dependent or
``mode = "steady"``), evaluates the DG solution of the chosen steps on a sampling grid (``nsub``
points per element and direction, at the sub-cell centres) and writes one PNG per step with
:func:`dgseg.plots.plot_field`.  For constant S the exact shock lines of :mod:`dgseg.exact` are
drawn on the steady panel; for the Bagnold shear rate there is no exact solution, and the
panels carry a contour of the x-march instead when ``march_overlay`` is set (the lower shock
for homogeneous inflow, the middle of the fan for graded inflow).

Meant to be wired into ``dgseg plot``; the benchmark script ``benchmarks/fig2_bagnold.py`` uses
it for figure 2(e-h).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np

from .case import Case
from .plots import exact_overlay, plot_field
from .solve import build_semidiscretisation, evaluate, output_paths

Array = np.ndarray

__all__ = ["figure2_panels", "load_steps", "sample_grid"]


def load_steps(case: Case, outdir: str | Path) -> tuple[Array, list[Array]]:
    """Times and (nz, nx, nb) coefficients of every saved step of ``case`` in ``outdir``."""
    h5 = output_paths(case, Path(outdir))["h5"]
    with h5py.File(h5, "r") as f:
        times = f["time"][()]
        coeffs = [f[f"raw/{i:06d}/coefficients"][()] for i in range(times.size)]
    return times, coeffs


def sample_grid(semi, U: Array, nsub: int = 2) -> tuple[Array, Array, Array]:
    """Cell edges in x (nx*nsub + 1) and z (nz*nsub + 1) and phi at the sub-cell centres."""
    s = (np.arange(nsub) + 0.5) / nsub
    xc = (semi.x0[:, None] + semi.hx * s).ravel()
    zc = (semi.z0[:, None] + semi.hz * s).ravel()
    X, Z = np.meshgrid(xc, zc)
    phi = evaluate(semi, U, X, Z)
    xe = np.linspace(0.0, semi.length, semi.nx * nsub + 1)
    ze = np.linspace(0.0, 1.0, semi.nz * nsub + 1)
    return xe, ze, phi


def _exact_lines(case: Case, semi) -> dict:
    if case.flow.shear_rate != "constant":
        return {}
    from .exact import steady_solution
    from .physics import SegregationFlux

    sol = steady_solution(case.S, SegregationFlux(case.k), case.inflow.phi0, case.inflow.kind)
    x = np.linspace(0.0, semi.length, 401)
    return exact_overlay(sol, x, semi.velocity, fan_edges=case.inflow.kind != "homogeneous")


def _march_line(case: Case, semi) -> dict:
    """A contour of the steady-mode solution: homogeneous inflow, the lower shock (the first
    height where phi falls below (1 + phi0) / 2); graded inflow, the middle of the fan (the
    highest point where phi is below 1/2)."""
    from .steady import run_steady

    res = run_steady(case, write=False, quiet=True)
    x = np.linspace(0.5 * semi.hx, semi.length - 0.5 * semi.hx, 200)
    z = np.linspace(0.0, 1.0, 2001)
    X, Z = np.meshgrid(x, z)
    phi = res.phi_at_points(X, Z)
    homogeneous = case.inflow.kind == "homogeneous"
    level = 0.5 * (1.0 + case.inflow.phi0) if homogeneous else 0.5
    zs = np.full(x.size, np.nan)
    for i in range(x.size):
        below = np.nonzero(phi[:, i] < level)[0]
        if not below.size:
            continue
        k = below[0] if homogeneous else below[-1]
        if 0 < k < z.size - 1:
            zs[i] = z[k]
    name = "steady mode: lower shock" if homogeneous else "steady mode: phi = 1/2"
    return {name: (x, zs)}


def figure2_panels(
    case: Case,
    outdir: str | Path,
    times: Sequence[float] | None = None,
    *,
    figdir: str | Path | None = None,
    nsub: int = 2,
    labels: Sequence[str] | None = None,
    march_overlay: bool = False,
    dpi: float = 100,
) -> list[Path]:
    """PNG snapshots of the saved steps nearest to ``times`` and of the last (steady) step.

    ``times = None``: the last step only.  Files go to ``figdir`` (default ``outdir``) as
    ``NAME-t<time>.png`` and ``NAME-steady.png``; ``labels`` (e.g. ``["(e)", "(f)"]``) prefix
    the titles.  Returns the paths written.
    """
    outdir = Path(outdir)
    figdir = Path(figdir) if figdir is not None else outdir
    semi = build_semidiscretisation(case)
    saved_t, coeffs = load_steps(case, outdir)
    picks: list[tuple[int, str]] = []
    for t in times or ():
        i = int(np.argmin(np.abs(saved_t - t)))
        picks.append((i, f"t = {saved_t[i]:g}"))
    picks.append((saved_t.size - 1, "steady state"))
    labels = list(labels or [])
    shocks = _exact_lines(case, semi)
    if march_overlay and not shocks:
        shocks = _march_line(case, semi)
    kind = "homogeneous" if case.inflow.kind == "homogeneous" else "normally graded"
    if case.flow.shear_rate == "constant":
        rate = f"constant S = {case.S:g}"
    else:
        rate = f"Bagnold shear rate, M = {case.flow.M:g}"
    paths = []
    for n, (i, when) in enumerate(picks):
        xe, ze, phi = sample_grid(semi, coeffs[i], nsub)
        last = n == len(picks) - 1
        label = labels[n] + " " if n < len(labels) else ""
        title = f"{label}{kind} inflow, {rate}: {when} ({semi.nx} x {semi.nz})"
        stem = "steady" if last else f"t{saved_t[i]:g}"
        path = figdir / f"{case.name}-{stem}.png"
        plot_field(path, xe, ze, phi, shocks if last else None, title, dpi=dpi)
        paths.append(path)
    return paths
