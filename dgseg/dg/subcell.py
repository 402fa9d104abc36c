"""Sub-cell shock capturing: DG blended per element with finite volumes on its sub-cells.

``solver.limiter = "subcell"``.  After Hennemann, Rueda-Ramirez, Hindenlang & Gassner (2021, J.
Comput. Phys. 426, 109935), as Trixi.jl's ``VolumeIntegralShockCapturingHG``: on every element K

    dU/dt = (1 - alpha_K) R_DG(U) + alpha_K R_FV(U),

``R_DG`` the DG right-hand side of ``semidiscretisation.py`` / ``marching.py`` and ``R_FV`` the
first-order Godunov finite-volume update on the p + 1 Gauss-Lobatto sub-cells of K per
direction (widths: the Lobatto weights; values: the nodal values of the polynomial at the
Lobatto points, ``tables.SubcellTables``).  A shock inside K is then carried by sub-cells of
width ``w_0 h`` (h / 6 at p = 2, h / 12 at p = 3) instead of being smeared over K by a slope
limiter.  After each stage the bounds limiter keeps [0, 1] (the stage limiter of
``limiters.stage_limiter`` for this kind).

The weight (``subcell_kernels.indicator_kernel``): E, the share of the element's energy in its
orthonormal Legendre modes of degree >= min(2, p), gives ``alpha = 1 / (1 + (T / E)**2)`` with
Hennemann's threshold ``T = 0.5 * 10**(-1.8 (p + 1)**0.25)``, continuously cut to 0 below 1e-3
and capped at ``alpha_max`` (``solver.subcell_alpha_max``, default 1), then
``alpha_K = max(alpha_K, alpha_neighbour / 2)``.  Choices against the published indicator, each
measured (``docs/numerics.md``, "Sub-cell shock capturing"):

* a logistic in ln E instead of Hennemann's logistic in E (steep: alpha from 0.001 to 0.999
  over a change of E of 0.003), and no jump to 0 below ``alpha_min``: with those the figure-2
  section at p = 3 does not reach its steady state (the residual stalls at 1e-4 .. 1e-3; with
  alpha frozen it converges), so alpha must be a gentle, continuous function of U;
* the modes of degree >= 2 rather than Trixi's maximum of the highest-mode share and the share
  of the next one within the lower modes: at p = 2 the latter is the slope's share, which flags
  every steep smooth element (a fan), and p = 2 then lost to p = 1 on the graded column; the
  highest mode alone flags too few elements at p = 3, and the section stalls there (8e-4);
* the mean mode counts as ``max(m0, 1 - m0)``, the same for either species, so that a smooth
  rise out of a pure region (phi ~ 0) is not a large share of a tiny energy;
* ``alpha_max = 1`` (Trixi's default is 0.5): with any DG share left in a shocked p = 3 element
  the steady section stalls (alpha frozen at 0.5 too), at 1 it converges;
* for p >= 2 a bounds part, ``alpha >= s((rho - r0) / (1 - r0))`` with rho the share of its
  room to 0 or 1 that the element's polynomial uses (``subcell_kernels._bounds_weight``,
  ``r0 = BOUNDS_R0``): an element that touches a bound is pure FV, whose update stays in
  bounds, so the bounds limiter need not clip it.  Without it the 80 x 40 section at p = 2 did
  not reach its steady state (a limit cycle of the DG update and the clipping in an almost pure
  element the modal indicator does not flag); with it the run is a smooth map there and stops
  at steady_tol (L1 1.22e-2, t = 2.0; p = 3: 9.0e-3, t = 2.0; before the near-bound part).
  Not at p = 1, where it makes the section oscillate (residual 1e-3).  It is off in 1-D
  (:data:`BOUNDS`) and on for the time-stepped section (:data:`BOUNDS_SECTION`): with the
  near-bound part below it is what lets the simple-shear section (80 x 40, p = 2, 3) and the
  basal-slip one (40 x 20, p = 3) reach their steady states (docs/numerics.md, "Steady states of
  the time-stepped section"). Off in 1-D because it also blends the exponential tails of the
  smooth column next to its pure layers (means 1e-7 .. 1e-2, weights up to 0.23): at p = 3 on 10
  .. 80 elements the L1 error was 5.4e-3 .. 2.4e-5 against 3.5e-4 .. 5.2e-8 without it (observed
  order 3.5 instead of 4.9).  Counting the room to the bound as at least 0.1 restores the smooth
  column on the fine meshes (5.2e-8 on 80) but the section stalls again (1.2e-5): the element
  that stalls it is that near a bound.
  Rejected: raising alpha to the smallest weight that keeps the forward-Euler update in bounds
  (the IDP blending of Rueda-Ramirez, Pazner & Gassner 2022, per element): that weight jumps to
  1 wherever the FV value sits at a bound (a pure region) and its slope in U is O(1 / dt).
  Evaluated at the check points of the bounds limiter, the section stalled already on 20 x 10
  at p = 2, 3; at the Lobatto nodes (where the FV values are in bounds) p = 1 stalled on every
  mesh from 28 x 20 (8.5e-6 .. 7.5e-6 on 80 x 40) and p = 2 on 40 x 20 and 80 x 40 (2e-8, 8e-8).
* a near-bound part, on by default: ``alpha >= s(2 - 2 d / m0)``, d = min(m, 1 - m) the distance
  of the element's mean m from the nearer bound, ``m0 = NEAR_BOUND_C h**(p + 1)`` (h the
  element's width in z, or in psi in the march) and s the C^1 smoothstep: 1 for d <= m0 / 2, 0
  from d = m0 on.  An element whose mean lies within the DG error scale of a bound is where the
  polynomial undershoots and the bounds limiter clips; there the sub-cell FV update stays in
  bounds by itself, so nothing is clipped, and the weight is a smooth function of the mean alone,
  which moves only by conservative fluxes (the rho of the bounds part above is a function of the
  polynomial's minimum, and its slope in U is 1 / room).  With it the 80 x 40 section reaches
  steady_tol at p = 1 (t = 1.96) and p = 2 (t = 1.98), which it did not.  Its cost on smooth
  data is at most of order h m0 = h**(p + 2) (an exponential tail below m0 holds mass of order
  m0 and FV's error there is of order h per unit of it): on the smooth column the L1 errors on
  the finest meshes grow from 1.30e-5 to 2.54e-5 (p = 1), 1.31e-6 to 2.17e-6 (p = 2) and
  5.17e-8 to 5.41e-8 (p = 3), the observed orders stay above p + 0.5 (2.22, 3.19, 4.83).
  ``NEAR_BOUND_C = 4`` is gentler there but leaves the p = 2 section on 80 x 40 stalled (2e-7)
  and makes p = 3 on 20 x 10 oscillate (2.5e-3); 16 converges on every mesh p = 1, 2 were run
  on (20 x 10, 40 x 20, 80 x 40) and keeps p = 3 as it was (steady on 20 x 10 and 80 x 40; on
  40 x 20 p = 3 stalls at 1e-4 with and without it).  On the simple-shear section of
  ``benchmarks/work_precision.py`` (no basal slip, 80 x 40) 16 leaves p = 2 oscillating
  (residual 3.9e-4 at t = 20, 6.3e-4 without the part) and 64 lets it converge (t = 3.9), at
  about 4x the smooth column's finest-mesh error at p = 2 (5.5e-6) and 5x at p = 1 (6.3e-5);
  p = 3 there oscillates (residual 3e-3) with either: not the same cause.

Conservation for any alpha: the FV fluxes at an element face are the Godunov fluxes of the
element traces, the values the DG face term integrates.  In 1-D a face is a point and the
two coincide.  In 2-D the DG face term is evaluated at the p + 1 Lobatto points of each face
(``tables.tables_2d_lobatto_faces``, DGSEM's face rule) whenever this limiter is on, so that the
FV segment fluxes (Godunov at the same points, times the segment lengths ``w h``) integrate to
the DG face-flux integral; with the default p + 2 Gauss points they would not, and an element
with another alpha than its neighbour would create or destroy mass.  The cell mean of
``Q r_FV`` is ``sum_i w_i r_i`` (Lobatto is exact for the interpolant), so the mean update of
each element is the same for DG and FV: the Zhang-Shu argument for the means holds unchanged,
and any rule for alpha conserves mass.

Step size: the DG step ``tables.cfl_coefficient(p) h / a`` (1/3, 1/6, 1/7 for p = 1, 2, 3) is
within the FV limit ``w_0 h / a`` of the smallest sub-cell (1/2, 1/6, 1/12) for p <= 2; at p = 3
:func:`attach` scales the step by :func:`step_factor` (7/12 with ``alpha_max = 1``).
"""

from __future__ import annotations

import numpy as np

from . import subcell_kernels as sk
from .kernels import flux_kernels
from .marching import PsiMarch1D
from .semidiscretisation import Column1D, Section2D
from .tables import (
    SubcellTables,
    cfl_coefficient,
    gauss_lobatto,
    subcell_tables,
    threshold_hg,
)

Array = np.ndarray

#: Below this raw weight the element is pure DG (Trixi's ``alpha_min``); made continuous here.
ALPHA_MIN = 1e-3
#: Exponent of the logistic in ln E, ``alpha = 1 / (1 + (T / E)**HILL)`` (module docstring).
HILL = 2.0
#: The bounds part of the weight is off in 1-D (the column, the x-march): it blends the smooth
#: column's tails next to its pure layers (module docstring).
BOUNDS = False
#: ... and on for the time-stepped section (``Section2D``) at p >= 2, where without it the
#: steady states of the simple-shear section (p = 2, 3) and of the basal-slip one on 40 x 20
#: (p = 3) are not reached (module docstring).
BOUNDS_SECTION = True
#: Where the section's bounds part starts: 0.7 against 0.5 leaves more of the shocked elements'
#: DG and is more accurate on every section measured (simple shear 80 x 40, p = 2: 9.98e-3
#: against 1.045e-2), all steady; 0.85 is not (p = 2 oscillates, 3.3e-5).
BOUNDS_R0_SECTION = 0.7
#: The bounds part of the weight starts where an element uses this share of its room to 0 or 1
#: (``subcell_kernels._bounds_weight``; p >= 2 only, docs/numerics.md says why).
BOUNDS_R0 = 0.5
#: Smallest room counted (round-off values in a pure region must not look like a large share).
BOUNDS_ROOM = 1e-6
#: Default largest blending weight (``solver.subcell_alpha_max``): pure FV in a shocked element.
ALPHA_MAX = 1.0
#: The near-bound part of the weight: FV where the element's mean is within
#: ``NEAR_BOUND_C h**(p + 1)`` of 0 or 1 (module docstring; 0 switches it off).
NEAR_BOUND_C = 16.0

Semi = Column1D | Section2D | PsiMarch1D


def _S_at(S: float | None, S_fn, x: Array) -> Array:
    """S at positions x: the constant broadcast, or the profile."""
    if S_fn is None:
        return np.full(np.shape(x), float(S))
    return np.asarray(S_fn(np.asarray(x, dtype=float)), dtype=float) * np.ones(np.shape(x))


class SubcellBlend:
    """The blended right-hand side of a semidiscretisation (module docstring).

    ``rhs(U)`` has the signature of the semidiscretisation's own ``rhs`` (``dU/dt``, inflow
    rate); ``alpha(U)`` the blending weights, (elements,) or (nz, nx).  The semidiscretisation
    calls :meth:`rhs` from its ``rhs`` once ``semi.subcell`` is set (``attach``).
    """

    def __init__(self, semi: Semi, alpha_max: float = ALPHA_MAX):
        if not 0.0 <= alpha_max <= 1.0:
            raise ValueError(f"alpha_max must be in [0, 1], not {alpha_max}")
        self.semi = semi
        self.alpha_max = float(alpha_max)
        t = semi.tables
        self.p = t.p
        self.dim = 2 if isinstance(semi, Section2D) else 1
        self.active = t.p >= 1  # p = 0 is Godunov's scheme: nothing to blend
        if not self.active:
            return
        st: SubcellTables = subcell_tables(t.p, self.dim)
        self.st = st
        c = np.ascontiguousarray
        self.P, self.Q, self.modal = c(st.P), c(st.Q), c(st.modal)
        self.level = c(st.level)
        self.T = threshold_hg(t.p)
        self.q = HILL
        self._k = sk.subcell_kernels(semi.flux)
        self._params, self._ext, self._Fext = flux_kernels(semi.flux).args(semi.flux)
        inner = st.interfaces[1:-1]
        if isinstance(semi, Section2D):
            self._prepare_2d(semi, st, inner)
        else:
            self._prepare_1d(semi, st, inner)
        self.last_alpha: Array | None = None
        self.near_c = NEAR_BOUND_C
        # the bounds part of the weight (``subcell_kernels._bounds_weight``), from p = 2 on:
        # on the section always, elsewhere with BOUNDS
        section = BOUNDS_SECTION and self.dim == 2
        r0 = BOUNDS_R0_SECTION if section else BOUNDS_R0
        self.r0 = r0 if ((BOUNDS or section) and t.p >= 2) else 1.0
        self.room = BOUNDS_ROOM
        self.Vc = c(t.Vc)
        self.cmean, self.cone = c(t.mean), c(t.one)
        self.vcmax = c(np.abs(t.Vc).max(axis=0))

    def _prepare_1d(self, semi, st: SubcellTables, inner: Array) -> None:
        if isinstance(semi, PsiMarch1D):
            x0, h = semi.psi0, semi.h
            S, S_fn = semi.S, semi.S_of_psi
        else:
            x0, h = semi.z0, np.full(semi.nz, semi.h)
            S, S_fn = semi.S, semi.S_of_z
        n = x0.size
        self.n = n
        self.invw = np.ascontiguousarray(1.0 / (h[:, None] * st.weights[None, :]))
        self.Ssub = np.ascontiguousarray(_S_at(S, S_fn, x0[:, None] + h[:, None] * inner))
        faces = x0[1:]
        self.Sf = np.zeros(max(n - 1, 1))
        self.Sf[: n - 1] = _S_at(S, S_fn, faces)
        self._raw = np.empty(n)
        self._hp = np.asarray(h, dtype=float) ** (semi.tables.p + 1)

    def _prepare_2d(self, semi: Section2D, st: SubcellTables, inner: Array) -> None:
        t = semi.tables
        if t.sf.size != st.nodes.size or not np.allclose(t.sf, st.nodes):
            raise ValueError(
                "the sub-cell blending of a section needs the face term at the Lobatto points: "
                "build it with tables.tables_2d_lobatto_faces(p)"
            )
        nz = semi.nz
        hz = semi.hz
        self.invwx = 1.0 / (semi.hx * st.weights)
        self.invwz = 1.0 / (hz * st.weights)
        zc = semi.z0[:, None] + hz * st.nodes[None, :]
        self.uc = np.ascontiguousarray(semi.velocity.u(zc) * np.ones_like(zc))
        self.Ssub = np.ascontiguousarray(_S_at(semi.S, semi.S_of_z, semi.z0[:, None] + hz * inner))
        self.Sf = np.zeros(max(nz - 1, 1))
        self.Sf[: nz - 1] = _S_at(semi.S, semi.S_of_z, np.arange(1, nz) * hz)
        kf = semi._kface  # (west code, west ghost, east code, east ghost, ...): the DG's own
        self.west, self.gW, self.east, self.gE = kf[0], kf[1], kf[2], kf[3]
        self.seg = bool(semi.az > 0.0)
        self._raw = np.empty((nz, semi.nx))
        self._hp = np.full((nz, 1), hz ** (t.p + 1))

    # ------------------------------------------------------------------ indicator

    def alpha(self, U: Array) -> Array:
        """Blending weights of ``U``: raw indicator per element, then neighbour smoothing."""
        U = np.ascontiguousarray(U, dtype=float)
        raw = self._raw
        nb = U.shape[-1]
        sk.indicator(
            U.reshape(-1, nb),
            self.modal,
            self.level,
            min(2, self.p),
            self.T,
            self.q,
            ALPHA_MIN,
            self.alpha_max,
            self.Vc,
            self.cmean,
            self.cone,
            self.vcmax,
            self.r0,
            self.room,
            raw.reshape(-1),
        )
        out = np.empty_like(raw)
        if self.dim == 1:
            sk.smooth_1d_kernel(raw, out)
        else:
            sk.smooth_2d_kernel(raw, out)
        if self.near_c > 0.0:
            out = np.maximum(out, self.near_bound(U))
        return out

    def near_bound(self, U: Array) -> Array:
        """The near-bound part of the weight (module docstring): ``s(2 - 2 d / m0)``, capped at
        ``alpha_max``, per element."""
        m = U @ self.cmean
        d = np.minimum(m, 1.0 - m)
        x = np.clip(2.0 - 2.0 * d / (self.near_c * self._hp), 0.0, 1.0)
        return np.minimum(x * x * (3.0 - 2.0 * x), self.alpha_max)

    # ------------------------------------------------------------------ right-hand side

    def dg_rhs(self, U: Array) -> tuple[Array, float]:
        """The unblended DG right-hand side of the semidiscretisation."""
        s = self.semi
        if isinstance(s, PsiMarch1D):
            return s.rhs_dg(U)
        if s.backend == "numba":
            out = np.empty(s.shape)
            s.rhs_volume(U, out)
            return out, s.rhs_faces(out)
        return s.rhs_numpy(U)

    def rhs(self, U: Array) -> tuple[Array, float]:
        """``(1 - alpha) R_DG + alpha R_FV`` per element and the inflow rate (module docstring).

        The inflow rate is the DG face term's: the FV fluxes through the sides are the same
        point values.
        """
        U = np.ascontiguousarray(U, dtype=float)
        out, rate = self.dg_rhs(U)
        if not self.active or self.alpha_max == 0.0:
            return out, rate
        out = np.ascontiguousarray(out)
        a = self.alpha(U)
        self.last_alpha = a
        args = (self._params, self._ext, self._Fext)
        if self.dim == 1:
            self._k.fv_blend_1d(U, out, self.P, self.Q, self.invw, self.Ssub, self.Sf, a, *args)
        else:
            self._k.fv_blend_2d(
                U,
                out,
                self.P,
                self.Q,
                self.p + 1,
                self.invwx,
                self.invwz,
                self.uc,
                self.Ssub,
                self.Sf,
                self.west,
                self.gW,
                self.east,
                self.gE,
                self.seg,
                a,
                *args,
            )
        return out, rate


def step_factor(p: int, alpha_max: float) -> float:
    """Factor on the DG step that keeps the sub-cell FV share inside its CFL limit.

    The DG step is ``cfl_coefficient(p) h / a``; the FV update on the smallest sub-cell
    (width ``w_0 h``) is stable and monotone for ``dt a / (w_0 h) <= 1``, and it enters the
    blend with weight at most ``alpha_max``: ``min(1, w_0 / (alpha_max cfl_coefficient(p)))``,
    which is 1 for p <= 2 (w_0 = 1/2, 1/6 against 1/3, 1/6) and 7/12 at p = 3 with
    ``alpha_max = 1`` (w_0 = 1/12 against 1/7); ``alpha_max <= 7/12`` keeps the full DG step.
    """
    if p < 1 or alpha_max == 0.0:
        return 1.0
    w0 = float(gauss_lobatto(p + 1)[1][0])
    return min(1.0, w0 / (alpha_max * cfl_coefficient(p)))


def attach(semi: Semi, alpha_max: float = ALPHA_MAX) -> Semi:
    """Switch ``semi`` to the blended right-hand side (sets ``semi.subcell``); returns semi.

    The step bound of ``semi`` (``stable_dt``, ``stable_dx`` of the march) is scaled by
    :func:`step_factor` on this instance, so every caller of it (the time loop, the march, the
    steady stop) sees the sub-cell limit without knowing of the blending.
    """
    blend = SubcellBlend(semi, alpha_max)
    semi.subcell = blend
    f = step_factor(semi.tables.p, alpha_max)
    if f < 1.0:
        name = "stable_dx" if isinstance(semi, PsiMarch1D) else "stable_dt"
        base = getattr(semi, name)
        setattr(semi, name, lambda: f * base())
    return semi
