"""Figures (matplotlib, Agg canvas; no global backend state is touched).

* :func:`plot_figure1` -- TBT14 figure 1: shock lines in (x, z) for simple shear (alpha = 0),
  homogeneous inflow phi0 = 0.5 and 0.1, the paper's flux with a = 1, S = 1 beside Gray &
  Thornton (2005) with S = 1.  The paper does not state the size ratio; ``s = 2`` is the default
  (see ``docs/exact.md``: it gives the "factor of 2" the text quotes for phi0 = 0.1 to within 5 %,
  and is the largest s for which the paper holds the model valid).
* :func:`plot_field` -- a phi(x, z) snapshot (pcolormesh, rainbow colour map as in the paper's
  figure 2, colour bar 0..1) with optional exact shock lines on top; :func:`exact_overlay` builds
  those lines from :mod:`dgseg.exact`.  ``edges`` draws the element edges of the mesh over the
  colours (``[plot] mesh = true``): thin, dark grey, one ``LineCollection`` of segments, so that
  a mesh of 1e5 faces costs one artist; they sit above the colours and below the shock lines.

Every function returns the data it drew, read back from the matplotlib artists, so a test can
compare them with the solver's or with :mod:`dgseg.exact`.  Figures are written at exactly
``figsize * dpi`` pixels (no tight bounding box).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from .exact import GradedInflow, HomogeneousInflow, Solution, shock_lines_xz
from .physics import LinearShear, SegregationFlux, VelocityProfile, mixture_k

Array = NDArray[np.float64]

__all__ = ["exact_overlay", "figure1_data", "plot_field", "plot_figure1"]

_MODEL_STYLE = {"color": "k", "linestyle": "-", "linewidth": 1.8}
_GT_STYLE = {"color": "tab:blue", "linestyle": "--", "linewidth": 1.5}
# element edges: neutral on the rainbow map; the width is set by the smallest element on the
# picture (:func:`_edge_width`), so a refined band shows its elements instead of a dark smear
_EDGE_STYLE = {"colors": "0.15", "alpha": 0.8}
_EDGE_WIDTH = (0.1, 0.5)  # points: the thinnest and the widest edge line
_EDGE_SHARE = 0.15  # of the smallest element's size on the picture


def _edge_width(ax, segments: Array, dpi: float) -> float:
    """Line width (points) for the element edges: ``_EDGE_SHARE`` of the shortest segment as
    drawn (pixels of the axes after layout), within ``_EDGE_WIDTH``."""
    box = ax.get_window_extent()
    (x0, x1), (z0, z1) = ax.get_xlim(), ax.get_ylim()
    scale = np.array([box.width / abs(x1 - x0), box.height / abs(z1 - z0)])
    lengths = np.linalg.norm((segments[:, 1] - segments[:, 0]) * scale, axis=1)
    shortest = float(np.min(lengths[lengths > 0])) if np.any(lengths > 0) else 1.0
    return float(np.clip(_EDGE_SHARE * shortest * 72.0 / dpi, *_EDGE_WIDTH))


def _new_figure(figsize: tuple[float, float], dpi: float) -> Figure:
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path, dpi: float) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def figure1_data(
    *,
    s: float = 2.0,
    a: float = 1.0,
    S: float = 1.0,
    phi0s: Sequence[float] = (0.5, 0.1),
    alpha: float = 0.0,
    x_max: float | None = None,
    n: int = 401,
) -> list[dict[str, Any]]:
    """The exact shock lines of figure 1, one dict per phi0 (no plotting).

    Each dict: ``phi0``, ``x`` (a uniform grid on [0, x_max] with both triple points added, so
    the lines meet exactly), and for ``"model"`` (``k = s**a``) and ``"gray-thornton"`` (k = 1)
    the triple point ``x_s``, its height ``z_s`` and the lines ``{"psi1", "psi2", "psi3"}`` as
    heights z (NaN where a shock does not exist).
    """
    velocity = LinearShear(alpha)
    models = {"model": SegregationFlux(mixture_k(s, a)), "gray-thornton": SegregationFlux(1.0)}
    sols = [{m: HomogeneousInflow(S, f, p) for m, f in models.items()} for p in phi0s]
    if x_max is None:
        x_max = float(np.ceil(2.4 * max(sol.x_s for d in sols for sol in d.values())) / 2.0)
    panels = []
    for phi0, d in zip(phi0s, sols, strict=True):
        x = np.union1d(np.linspace(0.0, x_max, n), [sol.x_s for sol in d.values()])
        panel: dict[str, Any] = {"phi0": phi0, "x": x}
        for m, sol in d.items():
            panel[m] = {
                "x_s": sol.x_s,
                "z_s": float(velocity.z_of_psi(sol.psi3)),
                "lines": shock_lines_xz(sol, x, velocity),
            }
        panels.append(panel)
    return panels


def plot_figure1(
    path: str | Path,
    *,
    s: float = 2.0,
    a: float = 1.0,
    S: float = 1.0,
    phi0s: Sequence[float] = (0.5, 0.1),
    alpha: float = 0.0,
    x_max: float | None = None,
    n: int = 401,
    figsize: tuple[float, float] = (10.0, 4.0),
    dpi: float = 100,
) -> dict[str, Any]:
    """Write TBT14 figure 1 to ``path`` (PNG of ``figsize * dpi`` pixels).

    One panel per ``phi0``: the paper's model (``k = s**a``, solid) and Gray & Thornton (k = 1,
    dashed), both with segregation number ``S``, mapped to z through ``u = alpha + 2(1-alpha) z``
    (``z = sqrt(psi)`` for simple shear), triple points marked.  Returns ``{"path", "panels"}``
    where ``panels`` is :func:`figure1_data`'s list with the line heights replaced by the y-data
    read back from the drawn lines (so they are what is on the picture).
    """
    panels = figure1_data(s=s, a=a, S=S, phi0s=phi0s, alpha=alpha, x_max=x_max, n=n)
    fig = _new_figure(figsize, dpi)
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    labels = {
        "model": f"TBT14, a = {a:g}, s = {s:g} (k = {mixture_k(s, a):.3g})",
        "gray-thornton": "Gray & Thornton (2005)",
    }
    styles = {"model": _MODEL_STYLE, "gray-thornton": _GT_STYLE}
    for i, (ax, panel) in enumerate(zip(axes, panels, strict=True)):
        x = panel["x"]
        for m in ("model", "gray-thornton"):
            drawn = {}
            for j, (name, z) in enumerate(panel[m]["lines"].items()):
                label = f"{labels[m]}: $x_s$ = {panel[m]['x_s']:.3g}" if j == 0 else None
                (line,) = ax.plot(x, z, label=label, **styles[m])
                drawn[name] = np.asarray(line.get_ydata(), dtype=float)
                assert np.array_equal(np.asarray(line.get_xdata()), x)
            panel[m]["lines"] = drawn
            ax.plot(panel[m]["x_s"], panel[m]["z_s"], "o", color=styles[m]["color"], ms=5)
        ax.set_xlim(0.0, float(x[-1]))
        ax.set_ylim(0.0, 1.0)
        ax.set_xlabel("x")
        if i == 0:
            ax.set_ylabel("z")
        ax.set_title(f"({chr(ord('a') + i)}) $\\phi_0$ = {100 * panel['phi0']:g}%")
        ax.legend(loc="upper right", fontsize=7, framealpha=0.9)
        z_s = panel["model"]["z_s"]
        ax.text(0.98 * x[-1], z_s - 0.03, "species 1 only", ha="right", va="top", fontsize=7)
        ax.text(0.98 * x[-1], z_s + 0.03, "species 2 only", ha="right", va="bottom", fontsize=7)
        ax.text(0.02 * x[-1], 0.5, "mixed", ha="left", va="center", fontsize=7)
    fig.suptitle(f"Simple shear ($\\alpha$ = {alpha:g}), homogeneous inflow, S = {S:g}", fontsize=9)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.13, top=0.85, wspace=0.08)
    return {"path": _save(fig, path, dpi), "panels": panels}


def exact_overlay(
    solution: Solution,
    x: ArrayLike,
    velocity: VelocityProfile,
    fan_edges: bool = False,
) -> dict[str, tuple[Array, Array]]:
    """Exact shock lines (and optionally fan edges) as ``{name: (x, z)}`` for :func:`plot_field`."""
    x = np.asarray(x, dtype=float)
    extra = [solution.x_full] if np.isfinite(solution.x_full) else []
    if isinstance(solution, GradedInflow) and solution.unstable:
        extra += [solution.x_base, solution.x_surface]
    xx = np.union1d(x, [e for e in extra if x.min() <= e <= x.max()])
    lines = shock_lines_xz(solution, xx, velocity, fan_edges=fan_edges)
    return {name: (xx, z) for name, z in lines.items() if np.any(np.isfinite(z))}


def plot_field(
    path: str | Path,
    x: ArrayLike,
    z: ArrayLike,
    phi: ArrayLike,
    shocks: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    title: str = "",
    *,
    cmap: str = "jet",
    figsize: tuple[float, float] = (8.0, 3.0),
    dpi: float = 100,
    xlabel: str = "x",
    ylabel: str = "z",
    edges: ArrayLike | None = None,
) -> dict[str, Any]:
    """Write a phi(x, z) snapshot to ``path``.

    ``x`` (nx or nx + 1) and ``z`` (nz or nz + 1) are 1-D cell centres or edges, or 2-D arrays of
    the shape matplotlib's ``pcolormesh`` accepts; ``phi`` has shape (nz, nx) (rows are heights).
    The colour scale is fixed to 0..1 (``cmap``, default the rainbow "jet" of the paper's
    figure 2).  ``shocks``: ``{name: (x_line, z_line)}`` drawn as white lines over a black
    halo (e.g. :func:`exact_overlay`).  ``edges``: segments (m, 2, 2), ``[(x0, z0), (x1, z1)]`` in
    the axes' coordinates, drawn as thin grey lines (the element edges,
    ``dgseg.io.series_mesh.element_edges``).  Returns ``{"path", "x", "z", "phi", "shocks",
    "edges"}`` read back from the artists (``edges`` (0, 2, 2) when none were drawn).
    """
    x, z, phi = (np.asarray(v, dtype=float) for v in (x, z, phi))
    fig = _new_figure(figsize, dpi)
    ax = fig.add_subplot(1, 1, 1)
    mesh = ax.pcolormesh(x, z, phi, cmap=cmap, vmin=0.0, vmax=1.0, shading="auto")
    fig.colorbar(mesh, ax=ax, label=r"$\phi$", ticks=np.linspace(0.0, 1.0, 6))
    drawn_edges = np.empty((0, 2, 2))
    mesh_lines = None
    if edges is not None and len(edges):
        segs = np.asarray(edges, dtype=float)
        mesh_lines = ax.add_collection(LineCollection(segs, **_EDGE_STYLE), autolim=False)
        drawn_edges = np.array(mesh_lines.get_segments(), dtype=float).reshape(-1, 2, 2)
    drawn: dict[str, tuple[Array, Array]] = {}
    for name, (xs, zs) in (shocks or {}).items():
        ax.plot(xs, zs, color="k", linewidth=2.6)
        (line,) = ax.plot(xs, zs, color="w", linewidth=1.2, label=name)
        drawn[name] = (
            np.asarray(line.get_xdata(), dtype=float),
            np.asarray(line.get_ydata(), dtype=float),
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    fig.tight_layout()
    if mesh_lines is not None:  # sized on the final layout
        mesh_lines.set_linewidth(_edge_width(ax, drawn_edges, dpi))
    plotted = np.ma.getdata(mesh.get_array()).reshape(phi.shape)
    return {
        "path": _save(fig, path, dpi),
        "x": x,
        "z": z,
        "phi": plotted,
        "shocks": drawn,
        "edges": drawn_edges,
    }
