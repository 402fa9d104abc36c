"""Scene ``xz`` on an adapted mesh (``[mesh] levels = L > 0``): the section of ``Section2D`` on
the leaves of a 2:1 balanced quadtree (``dg.adapt``), with hanging faces.

The semidiscretisation is that of :class:`dgseg.dg.semidiscretisation.Section2D` (TBT14 (2.9)
with v = w = 0: upwinding of ``u phi`` on the x-faces, the exact Godunov flux of ``-S F(phi)``
on the z-faces, the same :class:`Boundaries` as data: inflow data as the exterior trace at
x = 0, free outflow at x = L, walls at z = 0 and 1), with elements of their own sizes
``hx_e x hz_e``.  The affine map of an element scales its volume term by ``hz_e`` (x part) and
``hx_e`` (z part) and its mass matrix by ``hx_e hz_e``, so every element uses the reference
tables of ``tables.py``.

Hanging faces.  On a 2:1 balanced quadtree a face is either shared by two leaves of one level
or is the whole face of a fine leaf and one half of a face of a coarse one
(``adapt.face_neighbours`` lists each such half once).  On every face the numerical flux is
evaluated once, at the Gauss points of the *fine* face; the coarse side's trace there is its
polynomial evaluated at those points (exact: the trace is a polynomial, no projection), and
both sides lift the same flux values with the same weights, the coarse side once per half.
So the flux leaving one element enters the other exactly, and the mass is conserved to
round-off (what a mortar with an L2 projection of the traces (Kopriva 1996, Trixi.jl's
mortars) also gives; with the traces evaluated at the fine points the projection is not needed,
because the coarse trace is exactly representable there).  The coarse side integrates the flux
times its test functions over each half with the ``p + 2`` point Gauss rule of that half, which
is as accurate as the rule of a full face.

Implementation: ``backend = "numba"`` (the default) runs the fused kernel of
``adaptive_kernels.py`` (volume term, one loop over the faces, inverse mass matrix; the fused
kernels of ``Section2D`` assume the structured mesh); ``rhs_numpy`` is the readable reference:
the traces of every element on its four sides at three point sets (the whole side and its lower
and upper halves) are one matrix product, ``U @ T.T`` with ``T`` of shape (12 nf, nb); each face
picks its two rows; the lifting is one sparse matrix (faces to element sides) and one matrix
product back.  The slope limiters have a kernel too; the bounds limiter is ``limiters.py``'s.

Limiters (per element, thresholds from each element's own sizes): ``bounds`` (Zhang & Shu),
``tvb`` and ``venkat`` on the x and z Legendre moments against the mean differences to every
face neighbour (a coarse element with two fine neighbours on a side takes the stricter bound
of the two, which is the minmod/Venkatakrishnan bound against each neighbouring mean), the
inflow data as the neighbour of the elements at x = 0, as in ``limiters.py``; then ``bounds``.

Time step: set by the smallest element the tree may hold, ``hx_min = L / (nx 2^levels)``,
``hz_min = 1 / (nz 2^levels)``, for the whole run (as the adaptive column; fixed steps also
make the adaptation schedule the same in a run and its restart).  ``levels`` is the level the
tree may hold now: mesh sequencing (``dg/sequencing.py``) starts it lower and raises it, and
the step with it.

Indicators: ``jump`` (the largest jump of the element mean to a face neighbour's; a shock keeps
its full height at every level, so it is refined to the deepest one) and ``modal`` (the largest
amplitude of the highest Legendre mode in x or z; ``jump`` at p = 0).
:func:`marks_from_indicator_2d` refines above ``refine`` and the face neighbours of those
elements, and coarsens below ``coarsen`` away from them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.polynomial import legendre

from ..physics import FluxModel, VelocityProfile
from . import kernels
from .adapt import (
    Tree,
    adapt_solution,
    coarsen_groups,
    face_neighbours,
    locate,
    may_change,
    uniform_tree,
)
from .adaptive_kernels import section_tree_kernel, slope_limit_tree, venkat_bounds_tree
from .limiters import LIMITERS, _convex_check_points, _kernel_tables, bounds_limiter
from .riemann import godunov_flux, upwind_flux
from .semidiscretisation import Boundaries, _at_points, _S_sup
from .tables import Tables2D, _quad_element, cfl_coefficient, eval_basis, gauss

Array = np.ndarray

# sides of an element and the three point sets on a side (whole, lower half, upper half)
WEST, EAST, SOUTH, NORTH = 0, 1, 2, 3
WHOLE, LOWER, UPPER = 0, 1, 2


def _basis_2d(p: int, X: Array, Z: Array) -> Array:
    return eval_basis(_quad_element, p, np.vstack([X, Z]))[0]


def side_tables(t: Tables2D) -> Array:
    """(12, nf, nb): the basis on side ``s`` at the face points of point set ``k`` (row
    ``3 s + k``): the whole side (``t.TW`` etc.), its lower and its upper half."""
    s = t.sf
    sets = (s, 0.5 * s, 0.5 + 0.5 * s)
    zeros, ones = np.zeros_like(s), np.ones_like(s)
    rows = []
    for side in (WEST, EAST, SOUTH, NORTH):
        for a in sets:
            if side == WEST:
                rows.append(_basis_2d(t.p, zeros, a))
            elif side == EAST:
                rows.append(_basis_2d(t.p, ones, a))
            elif side == SOUTH:
                rows.append(_basis_2d(t.p, a, zeros))
            else:
                rows.append(_basis_2d(t.p, a, ones))
    return np.array(rows)


@dataclass
class AdaptiveSection2D:
    """Scene ``xz`` on the leaves of a quadtree over ``nx x nz`` coarse elements, up to
    ``levels`` halvings (module docstring).  Coefficients: shape (elements, nb), leaves sorted
    by lower corner, z slow (on the uniform tree of level 0 this is ``Section2D``'s order)."""

    tables: Tables2D
    nx: int
    nz: int
    length: float
    levels: int
    flux: FluxModel
    velocity: VelocityProfile
    phi_in: object = None
    S: float | None = None
    S_of_z: object = None
    boundaries: Boundaries | None = None
    tree: Tree | None = None
    backend: str | None = None  # "numba" (adaptive_kernels) or "numpy"; None: kernels default
    D: float = field(default=0.0, init=False)  # no diffusion on adapted meshes (case.py)
    elements_max: int = field(default=0, init=False)
    band: int = field(default=1, init=False)  # marks_from_indicator_2d: refined neighbours
    coarsen: bool = field(default=True, init=False)  # False: no -1 marks (sequencing.py)

    def __post_init__(self) -> None:
        self.boundaries = Boundaries.of_section(self.phi_in, self.boundaries)
        t = self.tables
        self.backend = kernels.resolve(self.backend)
        nq = 0 if t.p == 0 else t.Vq.shape[0]
        self._kernel = (
            section_tree_kernel(self.flux, t.nb, nq, t.wf.size) if self.backend == "numba" else None
        )
        self.ax = self.velocity.u_max
        self.az = _S_sup(self.S, self.S_of_z) * self.flux.max_abs_dF
        self._scratch = None  # the fused limiter's per-element scratch (5, n)
        self._blocked = (None, None)  # (tree, sibling groups found unmergeable on it)
        self._T = side_tables(t)
        self._Tflat = np.ascontiguousarray(self._T.reshape(-1, t.nb))  # (12 nf, nb)
        self.set_tree(self.tree if self.tree is not None else uniform_tree((self.nx, self.nz)))

    @property
    def n0(self) -> tuple[int, int]:
        """The coarse grid of the tree, (nx, nz)."""
        return (self.nx, self.nz)

    # -- the mesh ------------------------------------------------------------------------------
    def set_tree(self, tree: Tree) -> None:
        """Use the leaves of ``tree`` as the elements (geometry, faces and lifting rebuilt)."""
        if tree.n0 != self.n0:
            raise ValueError(f"tree on {tree.n0} coarse elements, not {self.n0}")
        t = self.tables
        nf = t.wf.size
        ext = (self.length, 1.0)
        self.tree = tree
        self.n = n = tree.n
        corner, size = tree.corner(ext), tree.size(ext)
        self.x0, self.z0 = corner[:, 0].copy(), corner[:, 1].copy()
        self.hx, self.hz = size[:, 0].copy(), size[:, 1].copy()
        self.cell_measure = self.hx * self.hz
        self.ndofs = n * t.nb
        self.elements_max = max(self.elements_max, n)
        zq = self.z0[:, None] + self.hz[:, None] * t.Zq[None, :]
        self.uq = self.velocity.u(zq)
        self.Sq = _at_points(self.S, self.S_of_z, zq)
        self._wu = self.hz[:, None] * t.wq * self.uq  # volume weights of the x part
        self._wS = -self.hx[:, None] * t.wq * self.Sq  # and of the z part

        # interior faces: (lower, upper, axis) with the hanging halves listed once each
        lo, hi, axis = face_neighbours(tree)
        lv, ix = tree.level, tree.index
        along = 1 - axis  # the index along the face: z for x-faces, x for z-faces
        code_lo = np.where(axis == 0, 3 * EAST, 3 * NORTH) + WHOLE
        code_hi = np.where(axis == 0, 3 * WEST, 3 * SOUTH) + WHOLE
        hi_fine = lv[hi] > lv[lo]
        lo_fine = lv[lo] > lv[hi]
        half = ix[hi, along] - 2 * ix[lo, along]  # 0: lower half, 1: upper half
        code_lo = np.where(hi_fine, code_lo + LOWER + half, code_lo)
        half = ix[lo, along] - 2 * ix[hi, along]
        code_hi = np.where(lo_fine, code_hi + LOWER + half, code_hi)
        fine = np.where(hi_fine, hi, lo)  # the face is the whole side of this leaf
        self._lo, self._hi, self._axis = lo, hi, axis
        self._code_lo, self._code_hi = code_lo, code_hi
        xf = axis == 0
        self._xf, self._zf = np.nonzero(xf)[0], np.nonzero(~xf)[0]
        fx, fz = fine[xf], fine[~xf]
        zpts = self.z0[fx, None] + self.hz[fx, None] * t.sf[None, :]
        self._u_x = self.velocity.u(zpts) * np.ones_like(zpts)  # u at the x-face points
        self._w_x = self.hz[fx, None] * t.wf[None, :]
        zface = self.z0[hi[~xf]]  # a z-face lies at the lower end of its upper leaf
        self._S_z = (_at_points(self.S, self.S_of_z, zface) * np.ones(zface.size))[:, None]
        self._w_z = self.hx[fz, None] * t.wf[None, :]
        self._w = np.empty((lo.size, nf))
        self._w[self._xf] = self._w_x
        self._w[self._zf] = self._w_z

        # boundaries x = 0 and x = L: the whole west / east sides of the leaves there
        self._west = np.nonzero(ix[:, 0] == 0)[0]
        self._east = np.nonzero(ix[:, 0] == self.nx * 2**lv - 1)[0]
        bc = self.boundaries
        pts = {}
        for name, e in (("west", self._west), ("east", self._east)):
            z = self.z0[e, None] + self.hz[e, None] * t.sf[None, :]
            pts[name] = (
                self.velocity.u(z) * np.ones_like(z),
                self.hz[e, None] * t.wf[None, :],
                getattr(bc, name).data(z),
            )
        (self._u_w, self._w_w, self.ghost_west), (self._u_e, self._w_e, self.ghost_east) = (
            pts["west"],
            pts["east"],
        )

        self._lift = None  # the numpy reference's lifting matrix, built when first needed
        self._lim_args = None  # the slope limiters' mesh arguments, built when first needed
        if self._kernel is not None:
            self._kargs = self._kernel_args()

    def _lifting(self) -> sp.csr_matrix:
        """Rows (element, side code), columns the face-side contributions of ``rhs_numpy``."""
        if self._lift is None:
            lo, hi, n = self._lo, self._hi, self.n
            nface = lo.size
            rows = np.concatenate(
                [
                    12 * lo + self._code_lo,
                    12 * hi + self._code_hi,
                    12 * self._west + 3 * WEST,
                    12 * self._east + 3 * EAST,
                ]
            )
            m = 2 * nface + self._west.size + self._east.size
            self._lift = sp.csr_matrix((np.ones(m), (rows, np.arange(m))), shape=(12 * n, m))
        return self._lift

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of the coefficient array: (elements, basis functions)."""
        return (self.n, self.tables.nb)

    @property
    def h_min(self) -> tuple[float, float]:
        """The smallest element the tree may hold: ``(L / (nx 2^levels), 1 / (nz 2^levels))``."""
        f = 2.0**self.levels
        return self.length / (self.nx * f), 1.0 / (self.nz * f)

    def stable_dt(self) -> float:
        """``cfl_coefficient(p) / (max u / hx_min + max |S F'| / hz_min)`` (``Section2D``'s
        step with the smallest element the tree may hold)."""
        hx, hz = self.h_min
        rate = self.ax / hx + self.az / hz
        return np.inf if rate == 0.0 else cfl_coefficient(self.tables.p) / rate

    def band_for(self, scale: float, every: int) -> int:
        """The band of refined neighbours (``marks_from_indicator_2d``) for adaptations every
        ``every`` steps of ``scale`` times :meth:`stable_dt`: the number of the smallest
        elements a wave can cross between two adaptations, ``every dt max(u / hx_min,
        |S F'| / hz_min)``, rounded up, at least 1.  So a shock marked at an adaptation is still
        inside the band at the next (the band's elements are refined one level per adaptation,
        and a shock that stays reaches the finest level there); with ``every = 2`` and ssprk3 at
        p >= 1 it is 1, the band the section always had."""
        hx, hz = self.h_min
        rx, rz = self.ax / hx, self.az / hz
        if rx + rz == 0.0:
            return 1
        cross = every * scale * cfl_coefficient(self.tables.p) * max(rx, rz) / (rx + rz)
        return max(1, math.ceil(cross * (1.0 - 1e-12)))

    def adapt(self, marks: Array, U: Array) -> Array:
        """Refine/coarsen by ``marks`` (one per element), switch to the new mesh and return the
        coefficients on it (``adapt.adapt_solution``: mass kept, bounds kept).

        Skipped (``U`` returned as it is) when ``adapt.may_change`` says the marks cannot change
        the tree: nothing to refine below ``levels`` and no complete sibling group marked -1
        other than those an earlier call found unmergeable on this same tree."""
        marks = np.asarray(marks)
        blocked = self._blocked[1] if self._blocked[0] is self.tree else None
        if not may_change(self.tree, marks, self.levels, blocked):
            return U  # nothing to refine and only groups already found unmergeable
        tree, V = adapt_solution(self.tree, marks, U, self.tables, self.levels, balanced=True)
        if tree is not self.tree:
            self.set_tree(tree)
        elif not np.any((marks > 0) & (tree.level < self.levels)):
            # nothing refined and nothing merged: these groups cannot merge on this tree
            groups = coarsen_groups(tree, marks)
            self._blocked = (tree, groups if blocked is None else np.union1d(blocked, groups))
        return V

    # -- the semidiscretisation ----------------------------------------------------------------
    def traces(self, U: Array) -> Array:
        """(n, 12, nf): every element's trace on its four sides at the three point sets."""
        t = self.tables
        return (U @ self._Tflat.T).reshape(self.n, 12, t.wf.size)

    def face_fluxes(self, U: Array) -> tuple[Array, Array, Array]:
        """Numerical fluxes (per unit length, in the direction +x or +z) at the points of every
        interior face, of the faces x = 0 and of the faces x = L: (interior, west, east)."""
        A = self.traces(U)
        a = A[self._lo, self._code_lo]
        b = A[self._hi, self._code_hi]
        F = np.empty_like(a)
        xf, zf = self._xf, self._zf
        F[xf] = upwind_flux(a[xf], b[xf], self._u_x)
        if zf.size:
            if self.az > 0.0:
                F[zf] = godunov_flux(a[zf], b[zf], 0.0, -self._S_z, self.flux)
            else:
                F[zf] = 0.0
        bc = self.boundaries
        inner_w = A[self._west, 3 * WEST + WHOLE]
        inner_e = A[self._east, 3 * EAST + WHOLE]
        Fw = upwind_flux(bc.west.exterior(inner_w, self.ghost_west), inner_w, self._u_w)
        Fe = upwind_flux(inner_e, bc.east.exterior(inner_e, self.ghost_east), self._u_e)
        if bc.west.kind == "wall":
            Fw = np.zeros_like(Fw)
        if bc.east.kind == "wall":
            Fe = np.zeros_like(Fe)
        return F, Fw, Fe

    def rhs(self, U: Array) -> tuple[Array, float]:
        """``dU/dt`` and the species-1 inflow rate through x = 0 minus the outflow at x = L."""
        if self._kernel is None:
            return self.rhs_numpy(U)
        U = np.ascontiguousarray(U, dtype=float)
        out = np.empty(self.shape)
        inflow = self._kernel(U, out, *self._kargs)
        return out, float(inflow)

    def _kernel_args(self) -> tuple:
        """The arguments of ``adaptive_kernels.rhs_section_tree`` after (U, out), per mesh:
        its scratch arrays, the tables with the inverse mass matrix in them, and the faces in
        three contiguous groups (conforming x-faces, conforming z-faces, hanging faces) with
        their weights, velocities and ``-S`` gathered once per mesh."""
        t = self.tables
        c = np.ascontiguousarray
        n = self.n
        nq = 0 if t.p == 0 else t.Vq.shape[0]  # the volume term vanishes for p = 0
        nf = t.wf.size
        nface = self._lo.size
        lo, hi, axis, lv = self._lo, self._hi, self._axis, self.tree.level
        uface = np.zeros((nface, nf))
        uface[self._xf] = self._u_x
        Sface = np.zeros(nface)
        Sface[self._zf] = self._S_z[:, 0]
        w = self._w if nface else np.zeros((0, nf))
        ap, am = np.maximum(uface, 0.0) * w, np.minimum(uface, 0.0) * w
        conf = lv[lo] == lv[hi]
        cx, cz, hang = conf & (axis == 0), conf & (axis == 1), np.nonzero(~conf)[0]

        def slot(code: Array) -> Array:  # the whole side's rows in tr / G, -1 for a half
            return np.where(code % 3 == WHOLE, (code // 3) * nf, -1).astype(np.int64)

        bc = self.boundaries
        nw, ne = self._west.size, self._east.size
        gw = np.zeros((nw, nf)) if self.ghost_west is None else self.ghost_west
        ge = np.zeros((ne, nf)) if self.ghost_east is None else self.ghost_east
        wS = np.broadcast_to(self._wS, self._wu.shape)
        whole = np.concatenate([np.arange(3 * s * nf, (3 * s + 1) * nf) for s in range(4)])
        Tw = self._Tflat[whole]
        params, ext, Fext = kernels.FluxKernels.args(self.flux)
        sides = (  # the west and east boundary faces: elements, upwind weights, ghosts, kind
            c(self._west),
            c(np.maximum(self._u_w, 0.0) * self._w_w),
            c(np.minimum(self._u_w, 0.0) * self._w_w),
            c(gw),
            bc.west.code,
            c(self._east),
            c(np.maximum(self._u_e, 0.0) * self._w_e),
            c(np.minimum(self._u_e, 0.0) * self._w_e),
            c(ge),
            bc.east.code,
        )
        if t.nb == 1:  # adaptive_kernels.rhs_section_tree_p0: one value per face
            T0, L0 = float(self._Tflat[0, 0]), float((self._Tflat @ t.Minv)[0, 0])
            assert np.all(self._Tflat == T0), "p = 0: one constant basis function"
            return (
                np.empty(n),  # acc: the sum of the face fluxes of every element
                T0,
                L0,
                c(1.0 / self.cell_measure),
                c(lo[cx]),
                c(hi[cx]),
                c(ap[cx].sum(axis=1)),
                c(am[cx].sum(axis=1)),
                c(lo[cz]),
                c(hi[cz]),
                c(-Sface[cz]),
                c(w[cz].sum(axis=1)),
                c(lo[hang]),
                c(hi[hang]),
                c(axis[hang]),
                c(ap[hang].sum(axis=1)),
                c(am[hang].sum(axis=1)),
                c(-Sface[hang]),
                c(w[hang].sum(axis=1)),
                *sides,
                bool(self.az > 0.0),
                params,
                ext,
                Fext,
            )
        return (
            np.empty((t.nb, n)),  # R: the volume term and the hanging faces' coarse sides
            np.empty((4 * nf, n)),  # tr: traces on the whole sides
            np.empty((4 * nf, n)),  # G: flux times weight on the whole sides
            c(t.Vq[:nq]),
            c(t.DXq[:nq] @ t.Minv),
            c(t.DZq[:nq] @ t.Minv),
            c(self._wu[:, :nq].T),
            c(wS[:, :nq].T),
            bool(self.az > 0.0),
            self._Tflat,
            c(self._Tflat @ t.Minv),
            c(Tw),
            c(Tw @ t.Minv),
            c(1.0 / self.cell_measure),
            c(lo[cx]),
            c(hi[cx]),
            c(ap[cx]),
            c(am[cx]),
            c(lo[cz]),
            c(hi[cz]),
            c(-Sface[cz]),
            c(w[cz]),
            c(lo[hang]),
            c(hi[hang]),
            c(self._code_lo[hang]),
            c(self._code_hi[hang]),
            slot(self._code_lo[hang]),
            slot(self._code_hi[hang]),
            c(axis[hang]),
            c(ap[hang]),
            c(am[hang]),
            c(-Sface[hang]),
            c(w[hang]),
            *sides,
            params,
            ext,
            Fext,
        )

    def rhs_numpy(self, U: Array) -> tuple[Array, float]:
        """The readable reference of :meth:`rhs` (batched matrix products, a sparse lifting)."""
        t = self.tables
        U = np.asarray(U, dtype=float)
        r = np.zeros((self.n, t.nb))
        if t.p > 0:  # the volume term vanishes for piecewise constants
            phiq = U @ t.Vq.T
            r += (self._wu * phiq) @ t.DXq
            if self.az > 0.0:
                r += (self._wS * self.flux.F(phiq)) @ t.DZq
        F, Fw, Fe = self.face_fluxes(U)
        Fw_ = F * self._w  # flux times weight (times face length)
        west = Fw * self._w_w
        east = Fe * self._w_e
        contrib = np.concatenate([-Fw_, Fw_, west, -east])  # out of lo, into hi, in, out
        Q = self._lifting() @ contrib  # (12 n, nf)
        r += Q.reshape(self.n, -1) @ self._Tflat
        inflow = float(west.sum() - east.sum())
        return (r @ t.Minv) / self.cell_measure[:, None], inflow

    # -- limiters ------------------------------------------------------------------------------
    def inflow_means(self) -> Array:
        """Mean of the inflow data over each element at x = 0 (its x-neighbour for the slope
        limiters), or None if x = 0 is not an inflow."""
        if self.ghost_west is None:
            return None
        return (self.ghost_west * self.tables.wf).sum(axis=-1)

    def limiter(
        self, kind: str, *, tvb_M: float = 0.0, venkat_K: float = 5.0
    ) -> Callable[[Array], int]:
        """The stage limiter on the current mesh (module docstring): ``kind`` then bounds."""
        if kind not in LIMITERS or kind == "subcell":
            allowed = "none, bounds, tvb, venkat, venkat_fused"
            raise ValueError(f"limiter must be one of {allowed}, not {kind!r}")
        t = self.tables
        if kind == "venkat_fused":
            if t.p == 0:
                return lambda U: 0  # (bounds_limiter leaves p = 0 alone too)
            if "convex" not in (k := _kernel_tables(t)):
                k["convex"] = _convex_check_points(t)
            if k["convex"] and self._kernel is not None:
                return lambda U: self._venkat_bounds(U, venkat_K)
            kind = "venkat"  # p >= 2 or numpy: the two passes (limiters.venkat_bounds_limiter_2d)

        def limit(U: Array) -> int:
            n = 0
            if kind in ("tvb", "venkat") and t.p > 0:
                n += self._slope_limit(U, kind, tvb_M, venkat_K)
            if kind != "none":
                n += bounds_limiter(U, t)
            return n

        return limit

    def _venkat_bounds(self, U: Array, K: float) -> int:
        """``venkat`` then ``bounds`` in one pass (``adaptive_kernels.venkat_bounds_tree``,
        p = 1 on the numba backend; equal to the two passes to round-off)."""
        if not (U.flags.c_contiguous and U.dtype == np.float64):
            n = self._slope_limit(U, "venkat", 0.0, K)
            return n + bounds_limiter(U, self.tables)
        t = self.tables
        scratch = self._scratch
        if scratch is None or scratch.shape[1] != self.n:
            scratch = self._scratch = np.empty((5, self.n))
        return int(
            venkat_bounds_tree(
                U, t.mean, t.slope_x, t.slope_z, t.one, t.lin_x, t.lin_z, *self._limiter_args(),
                K, *scratch,
            )
        )  # fmt: skip

    def _limiter_args(self) -> tuple:
        """The mesh arguments of the slope limiters' kernels (faces, the elements at x = 0 and
        their inflow means, the sizes), gathered once per mesh."""
        if self._lim_args is None:
            gm = self.inflow_means()
            self._lim_args = (
                self._lo, self._hi, self._axis, self._west,
                np.zeros(1) if gm is None else np.ascontiguousarray(gm), gm is not None,
                self.hx, self.hz,
            )  # fmt: skip
        return self._lim_args

    def _slope_limit(self, U: Array, kind: str, M: float, K: float) -> int:
        """TVB minmod or Venkatakrishnan's bound per direction against every face neighbour."""
        t = self.tables
        if self._kernel is not None and U.flags.c_contiguous and U.dtype == np.float64:
            n = self.n
            return int(
                slope_limit_tree(
                    U, t.mean, t.slope_x, t.slope_z, t.one, t.lin_x, t.lin_z,
                    *self._limiter_args(), kind == "venkat", K if kind == "venkat" else M,
                    *(np.empty(n) for _ in range(5)),
                )
            )  # fmt: skip
        m = U @ t.mean
        s = (U @ t.slope_x, U @ t.slope_z)
        lo, hi, axis = self._lo, self._hi, self._axis
        d = m[hi] - m[lo]
        gm = self.inflow_means()
        factors = []
        for ax, h in ((0, self.hx), (1, self.hz)):
            sel = axis == ax
            el = np.concatenate([lo[sel], hi[sel]])
            dd = np.concatenate([d[sel], d[sel]])
            if ax == 0 and gm is not None:
                el = np.concatenate([el, self._west])
                dd = np.concatenate([dd, m[self._west] - gm])
            sa = s[ax]
            a = np.abs(sa[el])
            b = np.maximum(dd * np.sign(sa[el]), 0.0)  # room to the neighbour's mean
            if kind == "venkat":
                eps2 = (K * h[el]) ** 3
                num = b * b + eps2 + 2.0 * a * b
                den = b * b + 2.0 * a * a + a * b + eps2
                with np.errstate(invalid="ignore", divide="ignore"):
                    psi = np.where(den > 0.0, num / den, 1.0)
            else:  # minmod as a bound: |s_new| = min(|s|, rooms); unlimited below M h^2
                with np.errstate(invalid="ignore", divide="ignore"):
                    psi = np.where(a > 0.0, np.minimum(a, b) / a, 1.0)
                psi = np.where(a <= M * h[el] ** 2, 1.0, psi)
            f = np.ones(self.n)
            np.minimum.at(f, el, psi)
            factors.append(np.minimum(f, 1.0))
        fx, fz = factors
        theta = np.minimum(fx, fz)
        mean_part = m[:, None] * t.one
        lin_x = s[0][:, None] * t.lin_x
        lin_z = s[1][:, None] * t.lin_z
        high = U - mean_part - lin_x - lin_z
        changed = theta < 1.0
        if kind == "tvb":
            changed = (fx < 1.0) | (fz < 1.0)
        U[...] = mean_part + fx[:, None] * lin_x + fz[:, None] * lin_z + theta[:, None] * high
        return int(np.count_nonzero(changed))

    # -- fields on the adapted mesh ------------------------------------------------------------
    def element_of(self, x: Array, z: Array) -> Array:
        """The leaf holding each point (points on faces take the leaf above / to the right)."""
        f = 2**self.levels
        ix = np.clip(
            (np.asarray(x, float) / self.length * self.nx * f).astype(np.int64), 0, self.nx * f - 1
        )
        iz = np.clip((np.asarray(z, float) * self.nz * f).astype(np.int64), 0, self.nz * f - 1)
        return locate(self.tree, self.levels, np.column_stack([ix.ravel(), iz.ravel()]))

    def evaluate(self, U: Array, x: Array, z: Array) -> Array:
        """Point values of the DG solution at (x, z) (broadcast)."""
        x, z = np.broadcast_arrays(np.asarray(x, float), np.asarray(z, float))
        e = self.element_of(x, z)
        X = (x.ravel() - self.x0[e]) / self.hx[e]
        Z = (z.ravel() - self.z0[e]) / self.hz[e]
        V = _basis_2d(self.tables.p, X, Z)
        return np.einsum("pb,pb->p", V, U[e]).reshape(x.shape)

    def project_initial(self, f_of_z: Callable[[Array], Array]) -> Array:
        """L2 projection of an x-independent profile ``f(z)`` (64 Gauss points in z per
        element, as ``fields.project_initial``), then the bounds limiter."""
        t = self.tables
        Xf, wf = gauss(64)
        s, w = gauss(t.p + 1)
        X = np.repeat(s, Xf.size)
        Z = np.tile(Xf, s.size)
        W = np.repeat(w, Xf.size) * np.tile(wf, s.size)
        V = _basis_2d(t.p, X, Z)
        vals = f_of_z(self.z0[:, None] + self.hz[:, None] * Z[None, :])
        U = np.ascontiguousarray((vals * W) @ V @ t.Minv)
        bounds_limiter(U, t)
        return U

    def sample_points(self, n: int = 6) -> tuple[Array, Array, Array]:
        """n x n midpoints per element and the weight of each (for L1 norms)."""
        s = (np.arange(n) + 0.5) / n
        X = np.repeat(s, n)
        Z = np.tile(s, n)
        x = (self.x0[:, None] + self.hx[:, None] * X[None, :]).ravel()
        z = (self.z0[:, None] + self.hz[:, None] * Z[None, :]).ravel()
        return x, z, np.repeat(self.cell_measure / n**2, n * n)

    def output_mesh_arrays(self, nsub: int) -> tuple[Array, Array, Array, Array]:
        """(points, quad cells, basis at the sub-cell nodes, level per cell): every element cut
        into nsub x nsub sub-cells with its own points (``fields.output_mesh``'s layout)."""
        Xs = np.linspace(0.0, 1.0, nsub + 1)
        n1 = nsub + 1
        X = np.repeat(Xs, n1)
        Z = np.tile(Xs, n1)
        V = _basis_2d(self.tables.p, X, Z)
        xe = self.x0[:, None] + self.hx[:, None] * X[None, :]
        ze = self.z0[:, None] + self.hz[:, None] * Z[None, :]
        pts = np.column_stack([xe.ravel(), ze.ravel(), np.zeros(xe.size)])
        i, j = np.meshgrid(np.arange(nsub), np.arange(nsub), indexing="ij")
        a = (i * n1 + j).ravel()
        local = np.column_stack([a, a + n1, a + n1 + 1, a + 1])  # counter-clockwise in (x, z)
        cells = (np.arange(self.n)[:, None, None] * n1 * n1 + local[None]).reshape(-1, 4)
        level = np.repeat(self.tree.level, nsub * nsub).astype(float)
        return pts, cells, V, level


# ---------------------------------------------------------------------------- indicators


def jump_indicator_2d(semi: AdaptiveSection2D, U: Array) -> Array:
    """``max |m_e - m_nb|`` over the face neighbours of every element."""
    m = U @ semi.tables.mean
    d = np.abs(m[semi._hi] - m[semi._lo])
    out = np.zeros(semi.n)
    np.maximum.at(out, semi._lo, d)
    np.maximum.at(out, semi._hi, d)
    return out


def _highest_mode_rows(t: Tables2D) -> Array:
    """(2, nb): coefficients -> amplitudes of ``P_p(2X - 1)`` and ``P_p(2Z - 1)`` (the element
    average over the other direction)."""
    c = np.zeros(t.p + 1)
    c[-1] = 1.0
    rows = []
    for Y in (t.Xq, t.Zq):
        Pp = legendre.legval(2.0 * Y - 1.0, c)
        rows.append((2 * t.p + 1) * (t.wq * Pp) @ t.Vq)
    return np.array(rows)


def modal_indicator_2d(semi: AdaptiveSection2D, U: Array) -> Array:
    """The larger amplitude of the highest Legendre mode in x and in z (``jump`` at p = 0)."""
    t = semi.tables
    if t.p == 0:
        return jump_indicator_2d(semi, U)
    return np.abs(U @ _highest_mode_rows(t).T).max(axis=1)


INDICATORS_2D: dict[str, Callable[[AdaptiveSection2D, Array], Array]] = {
    "jump": jump_indicator_2d,
    "modal": modal_indicator_2d,
}


def marks_from_indicator_2d(
    semi: AdaptiveSection2D, values: Array, refine: float, coarsen: float
) -> Array:
    """+1 above ``refine`` and in a band of ``semi.band`` face neighbours around such elements
    (1: the face neighbours; :meth:`AdaptiveSection2D.band_for` widens it to what a wave can
    cross between adaptations), -1 below ``coarsen`` away from them (none while
    ``semi.coarsen`` is False: the end of a sequenced run, ``dg/sequencing.py``)."""
    up = values > refine
    near = up
    lo, hi = semi._lo, semi._hi
    for _ in range(max(int(semi.band), 1)):
        grow = near.copy()
        grow[lo[near[hi]]] = True
        grow[hi[near[lo]]] = True
        near = grow
    marks = np.zeros(values.size, dtype=np.int64)
    marks[near] = 1
    if semi.coarsen:
        marks[(values < coarsen) & ~near] = -1
    return marks
