"""The x-z field of an adapted x-march (``[mesh] levels > 0``, ``time.mode = "steady"``) at the
resolution the march had, for the output file and ``Result.phi_at_points``.

The march (``dg/adaptive_march.py``) keeps, at every station ``x_k`` it lands on, the DG state in
psi on the leaves of that station's binary tree.  :class:`MarchField` turns these into a field of
(x, z) without any projection:

* **columns** in x: station k owns ``[e_k, e_{k+1}]``, the midpoints between neighbouring
  stations (0 and the length at the ends), so every x belongs to its nearest station;
* **elements**: in column k, one quadrilateral per leaf of station k's tree, the psi interval
  ``[psi_a, psi_b]`` mapped to ``[z(psi_a), z(psi_b)]`` by the depth map of the steady mode
  (TBT14 (3.10), ``docs/steady.md`` section 1).  Neighbouring columns hold different trees, so
  their vertical sides meet in hanging nodes: the mesh is unstructured, as an adapted quadtree's;
* **phi** in element j of column k at (x, z): the station's own polynomial at ``psi(z)``,
  constant in x across the column (the march holds nothing between stations, and a shock moves
  by less than a column between two of them; interpolating in x would smear it over two).

:meth:`MarchField.phi` is ``Result.phi_at_points`` of an adapted steady run, and
:meth:`MarchField.output_mesh` the per-step mesh written to the XDMF/HDF5 file: each element
with its own ``(nsub + 1)^2`` points (equally spaced in x and z inside the element, phi the point
value there), cut into ``nsub x nsub`` quads counter-clockwise in (x, z) as
``dg.fields.output_mesh``, and the refinement level of its leaf as a cell field.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .adapt import Tree
from .adaptive_march import evaluate_on_tree
from .fields import eval_basis_1d

Array = np.ndarray

__all__ = ["MarchField", "column_edges"]


def column_edges(x: Array, length: float) -> Array:
    """(nst + 1,) boundaries of the stations' columns: 0, the midpoints, ``length``."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([[0.0], 0.5 * (x[1:] + x[:-1]), [float(length)]])


@dataclass
class MarchField:
    """phi(x, z) of an adapted march (module docstring): the states (``(n_k, nb)`` each) on the
    trees of the stations ``x`` (ascending), degree ``p``, on [0, ``length``] x [0, 1]; ``psi``
    and ``z_of_psi`` are the depth map of the case's velocity profile."""

    x: Array
    trees: list[Tree]
    states: list[Array]
    p: int
    length: float
    psi: Callable[[Array], Array]
    z_of_psi: Callable[[Array], Array]

    @property
    def edges(self) -> Array:
        """Column boundaries, :func:`column_edges`."""
        return column_edges(self.x, self.length)

    @property
    def elements(self) -> int:
        """Elements of the whole field: the leaves of every station's tree."""
        return int(sum(t.n for t in self.trees))

    def column_of(self, x: Array) -> Array:
        """The station owning each x (its nearest; a boundary goes to the column on its right)."""
        k = np.searchsorted(self.edges, np.asarray(x, dtype=float), side="right") - 1
        return np.clip(k, 0, len(self.trees) - 1)

    def phi(self, x: Array | None, z: Array) -> Array:
        """phi at the points (x, z) (broadcast together; shape kept): the polynomial of the
        psi element holding ``psi(z)`` at the station owning x (a point on a face takes the
        element above it, as ``evaluate_on_tree``)."""
        if x is None:
            raise ValueError("phi_at_points: a steady section needs x")
        x, z = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(z, dtype=float))
        k = self.column_of(x).ravel()
        psi = self.psi(z.ravel())
        out = np.empty(psi.size)
        for c in np.unique(k):
            sel = k == c
            out[sel] = evaluate_on_tree(self.trees[c], self.states[c], self.p, psi[sel])
        return out.reshape(x.shape)

    def output_mesh(self, nsub: int = 1) -> tuple[Array, Array, Array, Array]:
        """(points (npoints, 3), cells (ncells, 4), phi (npoints,), level (ncells,)): the
        unstructured quad mesh of the module docstring, column by column, psi = 0 first."""
        n1 = nsub + 1
        S = np.linspace(0.0, 1.0, n1)
        Xs, Zs = np.repeat(S, n1), np.tile(S, n1)  # X slow, as dg.fields.output_mesh
        i, j = np.meshgrid(np.arange(nsub), np.arange(nsub), indexing="ij")
        a = (i * n1 + j).ravel()
        local = np.column_stack([a, a + n1, a + n1 + 1, a + 1])  # counter-clockwise in (x, z)
        edges = self.edges
        pts, cells, phi, level = [], [], [], []
        start = 0
        for k, (tree, U) in enumerate(zip(self.trees, self.states, strict=True)):
            lo, h = tree.corner()[:, 0], tree.size()[:, 0]
            zf = self.z_of_psi(np.append(lo, 1.0))
            zf[0], zf[-1] = 0.0, 1.0  # the walls exactly
            za, zb = zf[:-1], zf[1:]
            xe = edges[k] + (edges[k + 1] - edges[k]) * Xs  # (n1^2,)
            ze = za[:, None] + (zb - za)[:, None] * Zs[None, :]  # (n, n1^2)
            # each element's own polynomial at psi(z), its local coordinate clipped to [0, 1]
            # (psi(z(psi_a)) may differ from psi_a in the last bits)
            Xl = np.clip((self.psi(ze) - lo[:, None]) / h[:, None], 0.0, 1.0)
            V = eval_basis_1d(self.p, Xl.ravel()).reshape(tree.n, n1 * n1, -1)
            phi.append(np.einsum("epb,eb->ep", V, U).ravel())
            xe = np.broadcast_to(xe, ze.shape)
            pts.append(np.column_stack([xe.ravel(), ze.ravel(), np.zeros(ze.size)]))
            cells.append(
                (start + np.arange(tree.n)[:, None, None] * n1 * n1 + local).reshape(-1, 4)
            )
            level.append(np.repeat(tree.level, nsub * nsub).astype(float))
            start += tree.n * n1 * n1
        return (
            np.concatenate(pts),
            np.concatenate(cells),
            np.concatenate(phi),
            np.concatenate(level),
        )
