"""Fields of a DG solution: point values, L2 projections, mass, sampling grids, output mesh.

Plain functions over a semidiscretisation (``Column1D``: coefficients (nz, nb); ``Section2D``:
(nz, nx, nb)) and its coefficient array.  Element ``j`` of the column is ``[j h, (j + 1) h]``,
element ``(j, i)`` of the section ``[i hx, (i + 1) hx] x [j hz, (j + 1) hz]``; reference
coordinates ``X, Z`` in [0, 1].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .adaptive_column import AdaptiveColumn1D
from .adaptive_section import AdaptiveSection2D
from .limiters import bounds_limiter
from .semidiscretisation import Column1D, Section2D
from .tables import _line_element, _quad_element, eval_basis, gauss

Array = np.ndarray
Semi = Column1D | Section2D | AdaptiveColumn1D | AdaptiveSection2D


def eval_basis_1d(p: int, X: Array) -> Array:
    """Line basis values (npts, nb) at reference points X."""
    return eval_basis(_line_element, p, np.atleast_2d(X))[0]


def eval_basis_2d(p: int, X: Array, Z: Array) -> Array:
    """Square basis values (npts, nb) at reference points (X, Z)."""
    return eval_basis(_quad_element, p, np.vstack([X, Z]))[0]


def project_initial(semi: Semi, f_of_z: Callable[[Array], Array]) -> Array:
    """L2 projection of an x-independent profile ``f(z)``, with a fine Gauss rule per element.

    64 points per element resolve a step inside an element to 1/64 of its height; the bounds
    limiter then removes the projection's overshoot.
    """
    t = semi.tables
    Xf, wf = gauss(64)
    if isinstance(semi, AdaptiveColumn1D):
        return project_initial_adaptive(semi, f_of_z)
    if isinstance(semi, AdaptiveSection2D):
        return semi.project_initial(f_of_z)
    if isinstance(semi, Column1D):
        V = eval_basis_1d(t.p, Xf)
        vals = f_of_z(semi.z0[:, None] + semi.h * Xf[None, :])
        U = (vals * wf) @ V @ t.Minv
        bounds_limiter(U, t)
        return U
    # tensor rule: the profile depends on z only, so X can use the coarse rule exactly
    s, w = gauss(t.p + 1)
    X = np.repeat(s, Xf.size)
    Z = np.tile(Xf, s.size)
    W = np.repeat(w, Xf.size) * np.tile(wf, s.size)
    V = eval_basis_2d(t.p, X, Z)
    vals = f_of_z(semi.z0[:, None] + semi.hz * Z[None, :])  # (nz, npts)
    col = (vals * W) @ V @ t.Minv  # (nz, nb)
    U = np.repeat(col[:, None, :], semi.nx, axis=1)
    bounds_limiter(U, t)
    return U


def mass(semi: Semi, U: Array) -> float:
    """Species-1 volume ``int phi`` over the domain."""
    if isinstance(semi, AdaptiveColumn1D | AdaptiveSection2D):  # a measure per element
        return float(((U @ semi.tables.mean) * semi.cell_measure).sum())
    return float((U @ semi.tables.mean).sum() * semi.cell_measure)


def domain_measure(semi: Semi) -> float:
    """Area (length) of the domain."""
    return 1.0 if isinstance(semi, Column1D | AdaptiveColumn1D) else semi.length


def phi_range(semi: Semi, U: Array) -> tuple[float, float]:
    """Min and max of phi over the check points (quadrature and face points) of all elements."""
    vals = U @ semi.tables.Vc.T
    return float(vals.min()), float(vals.max())


def evaluate(semi: Semi, U: Array, x: Array | None, z: Array) -> Array:
    """Point values of a DG solution (points on element faces take the element above/right)."""
    z = np.asarray(z, dtype=float)
    if isinstance(semi, AdaptiveColumn1D):
        return evaluate_adaptive(semi, U, z)
    if isinstance(semi, AdaptiveSection2D):
        return semi.evaluate(U, x, z)
    if isinstance(semi, Column1D):
        j = np.clip((z / semi.h).astype(int), 0, semi.nz - 1)
        Z = z / semi.h - j
        out = np.empty(z.shape)
        for jj in np.unique(j):
            sel = j == jj
            out[sel] = eval_basis_1d(semi.tables.p, Z[sel]) @ U[jj]
        return out
    x = np.asarray(x, dtype=float)
    x, z = np.broadcast_arrays(x, z)
    i = np.clip((x / semi.hx).astype(int), 0, semi.nx - 1)
    j = np.clip((z / semi.hz).astype(int), 0, semi.nz - 1)
    X = (x / semi.hx - i).ravel()
    Z = (z / semi.hz - j).ravel()
    V = eval_basis_2d(semi.tables.p, X, Z)
    return np.einsum("pb,pb->p", V, U[j.ravel(), i.ravel()]).reshape(x.shape)


def midpoint_grid(semi: Semi, n: int) -> tuple[Array | None, Array]:
    """Midpoints of n sub-cells per element edge, as 1-D arrays x (None for scene z) and z."""
    s = (np.arange(n) + 0.5) / n
    if isinstance(semi, AdaptiveColumn1D):  # h per element
        return None, (semi.z0[:, None] + semi.h[:, None] * s).ravel()
    if isinstance(semi, Column1D):
        return None, (semi.z0[:, None] + semi.h * s).ravel()
    return (semi.x0[:, None] + semi.hx * s).ravel(), (semi.z0[:, None] + semi.hz * s).ravel()


def sample_points(semi: Semi, n: int = 6) -> tuple[Array | None, Array, float]:
    """n (x n) midpoints per element and the weight of each (for L1 norms of any field)."""
    if isinstance(semi, AdaptiveSection2D):
        return semi.sample_points(n)
    x, z = midpoint_grid(semi, n)
    if isinstance(semi, AdaptiveColumn1D):
        return None, z, np.repeat(semi.h / n, n)
    if isinstance(semi, Column1D):
        return None, z, semi.h / n
    X, Z = np.meshgrid(x, z)
    return X, Z, semi.hx * semi.hz / n**2


@dataclass
class OutputMesh:
    """Discontinuous output mesh: every element cut into nsub x nsub sub-cells, own points."""

    points: Array
    cells: Array
    V: Array  # (points per element, nb): basis at the sub-cell nodes
    level: Array | None = None  # refinement level of every cell (adapted meshes only)

    def values(self, U: Array) -> Array:
        """phi at the output points (element by element)."""
        nb = self.V.shape[1]
        return (U.reshape(-1, nb) @ self.V.T).ravel()


def output_mesh(semi: Semi, nsub: int) -> OutputMesh:
    """Sub-cell mesh for faithful pictures of high-order, discontinuous solutions."""
    Xs = np.linspace(0.0, 1.0, nsub + 1)
    n1 = nsub + 1
    if isinstance(semi, AdaptiveColumn1D):
        return output_mesh_adaptive(semi, nsub)
    if isinstance(semi, AdaptiveSection2D):
        pts, cells, V, level = semi.output_mesh_arrays(nsub)
        return OutputMesh(pts, cells, V, level=level)
    if isinstance(semi, Column1D):
        V = eval_basis_1d(semi.tables.p, Xs)
        z = (semi.z0[:, None] + semi.h * Xs[None, :]).ravel()
        pts = np.column_stack([z, np.zeros_like(z), np.zeros_like(z)])
        local = np.column_stack([np.arange(nsub), np.arange(1, n1)])
        cells = (np.arange(semi.nz)[:, None, None] * n1 + local[None]).reshape(-1, 2)
        return OutputMesh(pts, cells, V)
    X = np.repeat(Xs, n1)  # X slow
    Z = np.tile(Xs, n1)
    V = eval_basis_2d(semi.tables.p, X, Z)
    xe = semi.x0[None, :, None] + semi.hx * X[None, None, :]
    ze = semi.z0[:, None, None] + semi.hz * Z[None, None, :]
    xe, ze = np.broadcast_arrays(xe, ze)
    pts = np.column_stack([xe.ravel(), ze.ravel(), np.zeros(xe.size)])
    i, j = np.meshgrid(np.arange(nsub), np.arange(nsub), indexing="ij")
    a = (i * n1 + j).ravel()  # node (i, j) -> X index i, Z index j
    local = np.column_stack([a, a + n1, a + n1 + 1, a + 1])  # counter-clockwise in (x, z)
    ne = semi.nx * semi.nz
    cells = (np.arange(ne)[:, None, None] * n1 * n1 + local[None]).reshape(-1, 4)
    return OutputMesh(pts, cells, V)


# ---------------------------------------------------------------- adapted meshes (scene z)


def project_initial_adaptive(semi: AdaptiveColumn1D, f_of_z: Callable[[Array], Array]) -> Array:
    """:func:`project_initial` on the elements of an adapted column (64 Gauss points each)."""
    t = semi.tables
    Xf, wf = gauss(64)
    V = eval_basis_1d(t.p, Xf)
    vals = f_of_z(semi.z0[:, None] + semi.h[:, None] * Xf[None, :])
    U = np.ascontiguousarray((vals * wf) @ V @ t.Minv)
    bounds_limiter(U, t)
    return U


def element_of(semi: AdaptiveColumn1D, z: Array) -> Array:
    """The element holding each height z (a face belongs to the element above it)."""
    j = np.searchsorted(semi.z0, np.asarray(z, dtype=float), side="right") - 1
    return np.clip(j, 0, semi.n - 1)


def evaluate_adaptive(semi: AdaptiveColumn1D, U: Array, z: Array) -> Array:
    """Point values of a DG solution on an adapted column (:func:`evaluate`)."""
    z = np.asarray(z, dtype=float)
    j = element_of(semi, z)
    Z = (z - semi.z0[j]) / semi.h[j]
    V = eval_basis_1d(semi.tables.p, Z.ravel())
    return np.einsum("pb,pb->p", V, U[j.ravel()]).reshape(z.shape)


def output_mesh_adaptive(semi: AdaptiveColumn1D, nsub: int) -> OutputMesh:
    """:func:`output_mesh` of an adapted column, with the level of every cell."""
    Xs = np.linspace(0.0, 1.0, nsub + 1)
    n1 = nsub + 1
    V = eval_basis_1d(semi.tables.p, Xs)
    z = (semi.z0[:, None] + semi.h[:, None] * Xs[None, :]).ravel()
    pts = np.column_stack([z, np.zeros_like(z), np.zeros_like(z)])
    local = np.column_stack([np.arange(nsub), np.arange(1, n1)])
    cells = (np.arange(semi.n)[:, None, None] * n1 + local[None]).reshape(-1, 2)
    return OutputMesh(pts, cells, V, level=np.repeat(semi.tree.level, nsub).astype(float))


def initial_adapted(
    semi: AdaptiveColumn1D | AdaptiveSection2D,
    f_of_z: Callable[[Array], Array],
    marks: Callable[[AdaptiveColumn1D | AdaptiveSection2D, Array], Array],
) -> Array:
    """The initial data on a mesh refined for them: up to ``semi.levels`` rounds of projecting
    ``f`` and refining where ``marks`` asks (coarsening is left to the run), then the projection
    on the final mesh (not the restriction: the fine elements see the data themselves)."""
    U = project_initial(semi, f_of_z)
    for _ in range(semi.levels):
        m = np.maximum(marks(semi, U), 0)
        if not m.any():
            break
        semi.adapt(m, U)
        U = project_initial(semi, f_of_z)
    return U
