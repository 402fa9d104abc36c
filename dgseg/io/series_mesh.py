"""The meshes of a saved series, read from the output layout alone (``dgseg.io.xdmf``), for the
figures: the elements of each step, their edges, and phi sampled on a regular grid.

Only the layout is used, never a semidiscretisation: ``/time``, and for step N the point field
``/steps/NNNNNN/phi``, the optional cell field ``/steps/NNNNNN/cell_data/level`` and the mesh of
the group named by the step's ``mesh`` attribute (``/mesh`` when it has none: a fixed mesh).  So
the same code reads a uniform run, an adapted column (line cells, points (z, 0, 0)) and an adapted
x-z section (quad cells, points (x, z, 0)), whichever scheme wrote them.

Elements.  The output mesh is discontinuous (``dgseg.dg.fields.output_mesh``): every element has
its own points and is cut into ``subcells`` sub-cells per edge, which share points only inside
their element.  The elements are therefore the connected components of the graph "cells that
share a point" (with one sub-cell per element, every cell is an element, whether or not the
writer shared points between them).  Elements are axis-aligned intervals (z) or rectangles
(x, z): the leaves of the binary tree or quadtree over the coarse mesh, so an element is its
bounding box.

Edges (:func:`element_edges`).  Scene xz: every side of every element, each drawn once; a side
across a hanging face (a coarse element beside two finer ones) is dropped, because the finer
sides cover it exactly: so every drawn segment is a face of the mesh, end to end between two
vertices of the mesh, and no two overlap.  Scene z: the element ends (:func:`column_faces`).
Coordinates are compared after rounding to ``1e-9`` of the domain's extent, because the two
ends of a face come from two elements' own points (``z0 + h`` of one, ``z0`` of the next), which
may differ in the last bits.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

Array = np.ndarray

__all__ = [
    "SeriesStep",
    "column_faces",
    "element_boxes",
    "element_edges",
    "read_series_steps",
    "sample_1d",
    "sample_2d",
    "uniform_boxes",
]

SNAP = 1e-9  # relative tolerance for "the same coordinate" (module docstring)


@dataclass
class SeriesStep:
    """One saved step: its time, mesh (points (npoints, 3), cells (ncells, nverts)), the point
    field phi, the cell field level (None on a fixed mesh) and the group holding its mesh (steps
    with the same ``mesh`` share one mesh)."""

    time: float
    points: Array
    cells: Array
    phi: Array
    level: Array | None
    mesh: str

    @property
    def dim(self) -> int:
        """1 for line cells (scene z), 2 for quads (scene xz)."""
        return 1 if self.cells.shape[1] == 2 else 2

    def coords(self) -> Array:
        """(npoints, dim): z for scene z, (x, z) for scene xz."""
        return self.points[:, : self.dim]


def read_series_steps(
    h5_path: str | os.PathLike, steps: list[int] | None = None
) -> list[SeriesStep]:
    """The steps ``steps`` (default: all) of ``NAME.h5``, each with its own mesh (module
    docstring); a mesh shared by several steps is read once."""
    meshes: dict[str, tuple[Array, Array]] = {}
    out = []
    with h5py.File(Path(h5_path), "r") as f:
        n = f["time"].shape[0]
        for i in range(n) if steps is None else steps:
            g = f[f"steps/{i:06d}"]
            path = str(g.attrs.get("mesh", "/mesh"))
            if path not in meshes:
                meshes[path] = (f[f"{path}/points"][()], f[f"{path}/cells"][()])
            level = g["cell_data/level"][()] if "cell_data/level" in g else None
            pts, cells = meshes[path]
            out.append(SeriesStep(float(f["time"][i]), pts, cells, g["phi"][()], level, path))
    return out


def _groups(cells: Array, npoints: int, subcells: int | None) -> tuple[int, Array]:
    """Element label of every cell: connected components through shared points."""
    ncells = cells.shape[0]
    if subcells == 1:
        return ncells, np.arange(ncells)
    rows = np.repeat(np.arange(ncells), cells.shape[1])
    a = coo_matrix(
        (np.ones(rows.size), (rows, ncells + cells.ravel())),
        shape=(ncells + npoints, ncells + npoints),
    )
    n, labels = connected_components(a, directed=False)
    cell_labels = labels[:ncells]
    _, cell_labels = np.unique(cell_labels, return_inverse=True)
    return int(cell_labels.max()) + 1 if ncells else 0, cell_labels


def element_boxes(points: Array, cells: Array, subcells: int | None = None) -> tuple[Array, Array]:
    """(lo, hi), each (elements, dim): the corners of every element of an output mesh (module
    docstring), sorted by their lower corner (z, or x then z).  ``subcells``, when known, is
    checked: every element must hold ``subcells**dim`` cells."""
    dim = 1 if cells.shape[1] == 2 else 2
    xyz = np.asarray(points, dtype=float)[:, :dim]
    n, labels = _groups(cells, xyz.shape[0], subcells)
    if subcells is not None and subcells > 1:
        counts = np.bincount(labels, minlength=n)
        if not np.all(counts == subcells**dim):
            raise ValueError(
                f"output mesh: elements of {sorted(set(counts.tolist()))} cells, "
                f"not {subcells**dim} ({subcells} sub-cells per edge)"
            )
    cell_lo = xyz[cells].min(axis=1)  # (ncells, dim)
    cell_hi = xyz[cells].max(axis=1)
    lo = np.full((n, dim), np.inf)
    hi = np.full((n, dim), -np.inf)
    np.minimum.at(lo, labels, cell_lo)
    np.maximum.at(hi, labels, cell_hi)
    order = np.lexsort(lo.T[::-1])
    return lo[order], hi[order]


def uniform_boxes(nz: int, nx: int | None = None, length: float = 1.0) -> tuple[Array, Array]:
    """The boxes of the uniform mesh (``nz`` elements on [0, 1]; with ``nx``, ``nx x nz`` on
    [0, length] x [0, 1]), for pictures of a case with no output mesh (``kind = "exact"``)."""
    z = np.linspace(0.0, 1.0, nz + 1)
    if nx is None:
        return z[:-1, None], z[1:, None]
    x = np.linspace(0.0, length, nx + 1)
    X0, Z0 = np.meshgrid(x[:-1], z[:-1], indexing="ij")
    X1, Z1 = np.meshgrid(x[1:], z[1:], indexing="ij")
    lo = np.column_stack([X0.ravel(), Z0.ravel()])
    hi = np.column_stack([X1.ravel(), Z1.ravel()])
    return lo, hi


def _scale(lo: Array, hi: Array) -> float:
    extent = float(np.max(hi) - np.min(lo)) if lo.size else 1.0
    return SNAP * (extent if extent > 0 else 1.0)


def _snap(v: Array, tol: float) -> Array:
    return np.round(np.asarray(v) / tol).astype(np.int64)


def column_faces(lo: Array, hi: Array) -> Array:
    """The sorted heights of the element ends of a column (``element_boxes`` of line cells),
    each once: ``elements + 1`` faces, both walls included."""
    z = np.concatenate([lo[:, 0], hi[:, 0]])
    _, first = np.unique(_snap(z, _scale(lo, hi)), return_index=True)
    return np.sort(z[first])


def element_edges(lo: Array, hi: Array) -> Array:
    """(segments, 2, 2): the faces of a mesh of rectangles as segments ``[(x0, z0), (x1, z1)]``,
    each once, hanging faces as their finer halves (module docstring).  Horizontal faces first
    (sorted by z, then x), then vertical ones (by x, then z)."""
    tol = _scale(lo, hi)
    x0, z0, x1, z1 = lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]
    out = []
    sides = {  # line z = c with an interval in x; line x = c with an interval in z
        "horizontal": (np.r_[z0, z1], np.r_[x0, x0], np.r_[x1, x1]),
        "vertical": (np.r_[x0, x1], np.r_[z0, z0], np.r_[z1, z1]),
    }
    for kind, (line, a, b) in sides.items():
        kl, ka, kb = _snap(line, tol), _snap(a, tol), _snap(b, tol)
        _, first = np.unique(np.column_stack([kl, ka, kb]), axis=0, return_index=True)
        first = first[np.lexsort((ka[first], kl[first]))]
        kl, ka, kb, line, a, b = (v[first] for v in (kl, ka, kb, line, a, b))
        keep = np.ones(kl.size, dtype=bool)
        starts = np.flatnonzero(np.r_[True, kl[1:] != kl[:-1]])
        for s, e in zip(starts, np.r_[starts[1:], kl.size], strict=True):
            ends = np.unique(np.r_[ka[s:e], kb[s:e]])
            # a side with a vertex of the mesh strictly inside it is a hanging face
            inside = np.searchsorted(ends, kb[s:e], "left") - np.searchsorted(
                ends, ka[s:e], "right"
            )
            keep[s:e] = inside == 0
        c, a, b = line[keep], a[keep], b[keep]
        if kind == "horizontal":  # (a, c) -> (b, c)
            seg = np.stack([np.column_stack([a, c]), np.column_stack([b, c])], axis=1)
        else:  # (c, a) -> (c, b)
            seg = np.stack([np.column_stack([c, a]), np.column_stack([c, b])], axis=1)
        out.append(seg)
    return np.concatenate(out)


def sample_1d(step: SeriesStep, z: Array) -> Array:
    """phi of a line-cell step at heights ``z``: linear between the two points of the cell that
    holds each z (exact for p <= 1 with one sub-cell; a point on a face takes the cell above)."""
    zp = step.coords()[:, 0]
    za, zb = zp[step.cells[:, 0]], zp[step.cells[:, 1]]
    va, vb = step.phi[step.cells[:, 0]], step.phi[step.cells[:, 1]]
    flip = za > zb
    za, zb = np.where(flip, zb, za), np.where(flip, za, zb)
    va, vb = np.where(flip, vb, va), np.where(flip, va, vb)
    order = np.argsort(za, kind="stable")
    za, zb, va, vb = za[order], zb[order], va[order], vb[order]
    z = np.asarray(z, dtype=float)
    j = np.clip(np.searchsorted(za, z, side="right") - 1, 0, za.size - 1)
    s = np.clip((z - za[j]) / (zb[j] - za[j]), 0.0, 1.0)
    return (1.0 - s) * va[j] + s * vb[j]


def sample_2d(step: SeriesStep, x: Array, z: Array) -> Array:
    """phi of a quad-cell step on the grid ``x`` (nx,) by ``z`` (nz,), shape (nz, nx):
    bilinear in the (axis-aligned) cell holding each point (exact for p <= 1 with one sub-cell;
    a point on a face takes the cell above / to the right).  NaN where no cell holds a point."""
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    xz = step.coords()
    P = xz[step.cells]  # (ncells, 4, 2)
    lo, hi = P.min(axis=1), P.max(axis=1)
    # which vertex is which corner: (X, Z) in {0, 1}^2 -> index 2 Z + X
    corner = (P[:, :, 0] > 0.5 * (lo[:, None, 0] + hi[:, None, 0])).astype(int)
    corner += 2 * (P[:, :, 1] > 0.5 * (lo[:, None, 1] + hi[:, None, 1]))
    vals = np.empty((step.cells.shape[0], 4))
    np.put_along_axis(vals, corner, step.phi[step.cells], axis=1)
    owner = np.full((z.size, x.size), -1, dtype=np.int64)
    # a cell holds the samples in [lo, hi), both shifted down by the rounding tolerance: the two
    # sides of a face may differ in the last bits, and a sample on the face must not fall between
    tol = _scale(lo, hi)
    ix0, ix1 = np.searchsorted(x, lo[:, 0] - tol), np.searchsorted(x, hi[:, 0] - tol)
    iz0, iz1 = np.searchsorted(z, lo[:, 1] - tol), np.searchsorted(z, hi[:, 1] - tol)
    # the last row/column of the domain belongs to the cells that end there
    ix1[hi[:, 0] >= x.max() - tol] = x.size
    iz1[hi[:, 1] >= z.max() - tol] = z.size
    for c in np.flatnonzero((ix1 > ix0) & (iz1 > iz0)):
        owner[iz0[c] : iz1[c], ix0[c] : ix1[c]] = c
    c = np.maximum(owner, 0)
    X = np.clip((x[None, :] - lo[c, 0]) / (hi[c, 0] - lo[c, 0]), 0.0, 1.0)
    Z = np.clip((z[:, None] - lo[c, 1]) / (hi[c, 1] - lo[c, 1]), 0.0, 1.0)
    v = vals[c]
    out = (1 - Z) * ((1 - X) * v[..., 0] + X * v[..., 1]) + Z * (
        (1 - X) * v[..., 2] + X * v[..., 3]
    )
    return np.where(owner >= 0, out, np.nan)
