"""Limiters applied after every Runge-Kutta stage (all preserve cell means, hence mass).

* ``bounds``: the scaling limiter of Zhang & Shu (2010, J. Comput. Phys. 229, 3091): in every
  element whose values at the check points of ``tables.py`` leave [0, 1],
  ``phi <- mean + theta (phi - mean)`` with the largest ``theta`` in [0, 1] that brings them back.
  It keeps high order where the solution is smooth, and with the CFL limit of
  ``tables.cfl_coefficient`` the means themselves stay in [0, 1].
* ``tvb``: the TVB minmod slope limiter of Cockburn & Shu (1989, 1998) on the first Legendre
  moments in each direction, followed by ``bounds``.  A moment ``s`` (face value of the linear
  part minus the mean) is replaced by ``minmod(s, d+, d-)`` of the differences of neighbouring
  means unless ``|s| <= M h**2``.  Where a moment changes, the higher modes are scaled by the
  fraction ``theta = s_new / s`` of the moment kept (the smaller over x and z).  Cockburn & Shu
  drop them altogether; that makes the limiter a discontinuous map of the coefficients, and on
  figure 2(a) (40 x 15, p = 1) the steady residual then stalls at 1e-3 in a limit cycle, while
  the scaled version converges to round-off (1e-15).  At a boundary without neighbour the other
  difference is used twice; at the inflow the inflow data act as the neighbour.  ``M = 0`` is the
  TVD minmod limiter.
  The limited coefficients have the old mean only up to round-off, and next to 1 that error
  has a sign bias (doubles are twice as far apart above 1 as below): applied at every stage to
  cells at 1 fed by the top wall, the means of the graded column at nz = 3200, p = 1 crept above
  1 by 1e-10 by t = 0.24 and the run stopped as diverged.  So where a limited element's mean
  comes out beyond [0, 1], its defect is added back along the constant: the mean is the one it
  had (to an ulp of the defect), inside [0, 1].  Every other element keeps the bits it had
  before this fix (a mean inside [0, 1] may still move by an ulp, without a bias that matters).
* ``venkat`` (what ``solver.limiter = "auto"`` gives the time-stepped section,
  ``case._resolve_limiter``): the smooth slope limiter of Venkatakrishnan (1995), followed by
  ``bounds``; see "The smooth limiter" below for why it is the default there.

* ``venkat_fused``: ``venkat`` with the smooth limiter and ``bounds`` fused into one pass over
  the section (``venkat_bounds_limiter_2d``), which skips the work the flat parts of a
  segregated section do not need; at p = 1 equal to ``venkat`` to round-off, not bit for bit,
  hence a value of its own; at p >= 2 and on a line (column, psi mesh of the steady mode) it
  is ``venkat``.

* ``subcell``: the sub-cell shock capturing of ``subcell.py`` (Hennemann et al. 2021): the
  shock is handled in the right-hand side, which blends DG with finite volumes on the
  Gauss-Lobatto sub-cells of each element; the stage limiter is then ``bounds`` alone.

All five are chosen in one place, :func:`stage_limiter`, for the column, the section and the
psi mesh of the x-marching steady mode.

The fast path (``backend = "numba"``, the default of ``kernels.default_backend()``) runs the
kernels of ``kernels.py`` on C-contiguous float arrays and is the same computation; the bounds
kernel first skips the elements that a cheap bound (mean plus the sum of the absolute
non-constant coefficients times the largest basis values) proves to be inside [lo, hi], which
in a segregated flow is almost all of them.  Other arrays (views) take the numpy path.

The smooth limiter
------------------
A smooth slope limiter, so that steady states converge (solver.limiter = "venkat").

The minmod (TVB) limiter above is a non-smooth map of the coefficients.  On some
steady problems the limited iteration then settles into a limit cycle instead of the steady
state: figure 2(c) parameters (graded inflow), 50 x 30, p = 1 and alpha = 0.5 stall at a mean
|d phi/dt| of 6e-5; with alpha = 0 the cell means along the final interface oscillate by 0.05.

Venkatakrishnan (1995, J. Comput. Phys. 118, 120) gave a smooth replacement for the
Barth-Jespersen bound ``min(1, y)``, which in 1-D is the minmod bound:

    psi(a, b) = (b^2 + eps^2 + 2 a b) / (b^2 + 2 a^2 + a b + eps^2),   eps^2 = (K h)^3,

with ``a = |s|`` the first Legendre moment (face value of the linear part minus the mean) and
``b`` the room to the neighbouring mean in the slope's direction (``max(0, d sign(s))`` for the
forward and the backward difference d).  ``psi <= 1``, ``psi a <= b`` for eps = 0 (the moment
never overshoots a neighbouring mean, as with minmod), ``psi -> 1`` for differences small
against ``eps`` (smooth regions keep their slopes, like TVB's ``M h^2``), and ``psi`` is smooth,
so the limited scheme is a smooth map.  Each direction's moment is scaled by its own psi (the
smaller of the two faces), the higher modes by the smaller over the directions; then the
bounds limiter keeps [0, 1].  The default K = 5 (``solver.venkat_K``): with K = 1 the two cases
above converge to 1e-10 (``tests/test_dg_section.py``'s set-up) and so does figure 2(a) on
80 x 30, but figure 2(a) on 160 x 60 stalls at 1.8e-3; with K = 3 and K = 10 it converges to
1e-8 by t = 4.3 (eps = (K h)^1.5 must stay above the round-off-level slopes the fine mesh has).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import kernels
from .tables import Tables1D, Tables2D

Array = np.ndarray


def _fast(U: Array, backend: str | None) -> bool:
    return (
        kernels.resolve(backend) == "numba"
        and U.dtype == np.float64
        and U.flags.c_contiguous
        and U.flags.writeable
    )


_TABLE_CACHE: dict[int, tuple[object, dict[str, Array]]] = {}


def _kernel_tables(t: Tables1D | Tables2D) -> dict[str, Array]:
    """Contiguous copies of the tables the limiter kernels read, cached per table object."""
    hit = _TABLE_CACHE.get(id(t))
    if hit is not None and hit[0] is t:
        return hit[1]
    if len(_TABLE_CACHE) >= 64:
        _TABLE_CACHE.pop(next(iter(_TABLE_CACHE)))
    c = np.ascontiguousarray
    d = {"Vc": c(t.Vc), "mean": c(t.mean), "one": c(t.one), "vcmax": np.abs(t.Vc).max(axis=0)}
    if isinstance(t, Tables1D):
        d.update(slope=c(t.slope), lin=c(t.lin))
    else:
        d.update(slope_x=c(t.slope_x), slope_z=c(t.slope_z), lin_x=c(t.lin_x), lin_z=c(t.lin_z))
    _TABLE_CACHE[id(t)] = (t, d)
    return d


def bounds_limiter(
    U: Array,
    t: Tables1D | Tables2D,
    lo: float = 0.0,
    hi: float = 1.0,
    backend: str | None = None,
) -> int:
    """Zhang-Shu scaling into [lo, hi] at the check points, in place; returns cells limited."""
    if t.p == 0:
        # a p = 0 value is its mean: below the stable CFL it leaves [0, 1] only by round-off,
        # and clipping it would change the mass; the divergence check sees larger excursions
        return 0
    if _fast(U, backend):
        k = _kernel_tables(t)
        U2 = U.reshape(-1, t.nb)
        return int(kernels.bounds_kernel(U2, k["Vc"], k["mean"], k["one"], k["vcmax"], lo, hi))
    vals = U @ t.Vc.T
    vmin = vals.min(axis=-1)
    vmax = vals.max(axis=-1)
    bad = (vmin < lo) | (vmax > hi)
    if not bad.any():
        return 0
    m = U[bad] @ t.mean
    mc = np.clip(m, lo, hi)  # theta from the clipped mean; the mean itself is kept (mass)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        th_hi = np.where(vmax[bad] > hi, (hi - mc) / (vmax[bad] - mc), 1.0)
        th_lo = np.where(vmin[bad] < lo, (mc - lo) / (mc - vmin[bad]), 1.0)
    theta = np.clip(np.minimum(th_hi, th_lo), 0.0, 1.0)
    theta = np.where(np.isfinite(theta), theta, 0.0)[:, None]
    mean_part = m[:, None] * t.one[None, :]
    U[bad] = mean_part + theta * (U[bad] - mean_part)
    return int(bad.sum())


def _moment_kernel_2d(kernel, U: Array, t: Tables2D, cx: float, cz: float, inflow_means) -> int:
    """Run a 2-D slope-limiter kernel (TVB or venkat) with its thresholds ``cx``, ``cz``."""
    k = _kernel_tables(t)
    m = np.empty(U.shape[:2])
    gm = np.ascontiguousarray(np.broadcast_to(inflow_means, (U.shape[0],)), dtype=float)
    args = (k["mean"], k["slope_x"], k["slope_z"], k["one"], k["lin_x"], k["lin_z"])
    return int(kernel(U, *args, cx, cz, gm, m))


def minmod_tvb(s: Array, dp: Array, dm: Array, Mh2: float | Array) -> Array:
    """``s`` if ``|s| <= M h^2``, else ``minmod(s, dp, dm)`` (Cockburn & Shu 1989)."""
    same = (np.sign(s) == np.sign(dp)) & (np.sign(s) == np.sign(dm))
    mm = np.where(same, np.sign(s) * np.minimum(np.abs(s), np.minimum(np.abs(dp), np.abs(dm))), 0)
    return np.where(np.abs(s) <= Mh2, s, mm)


def _differences(m: Array, axis: int, ghost_lo: Array | None) -> tuple[Array, Array]:
    """Forward and backward differences of means along ``axis``, one-sided at the ends.

    ``ghost_lo`` is the neighbour mean before the first element (the inflow data), if any.
    """
    mm = np.moveaxis(m, axis, 0)
    dp = np.zeros_like(mm)
    dm = np.zeros_like(mm)
    d = np.diff(mm, axis=0)
    dp[:-1] = d
    dm[1:] = d
    if ghost_lo is not None:
        dm[0] = mm[0] - np.moveaxis(ghost_lo, axis, 0)[0]
    elif mm.shape[0] > 1:
        dm[0] = dp[0]  # no neighbour below the first element: reuse the other difference
    dp[-1] = dm[-1]  # no neighbour beyond the last element
    return np.moveaxis(dp, 0, axis), np.moveaxis(dm, 0, axis)


def _moments_1d(U: Array, t: Tables1D) -> tuple[Array, Array, Array, Array]:
    """The means ``m``, the slopes (first Legendre moments) ``s`` and the forward and backward
    differences of the means of (nz, nb) coefficients: what the numpy references
    :func:`tvb_limiter_1d` and :func:`venkat_limiter_1d` limit."""
    m = U @ t.mean
    s = U @ t.slope
    dp, dm = _differences(m, 0, None)
    return m, s, dp, dm


def _moments_2d(
    U: Array, t: Tables2D, inflow_means: Array
) -> tuple[Array, Array, Array, Array, Array, Array, Array]:
    """``(m, sx, sz, dpx, dmx, dpz, dmz)`` of (nz, nx, nb) coefficients: the means, the x and z
    moments and the differences of the means in x (the inflow means before column 0) and z,
    for the numpy references :func:`tvb_limiter_2d` and :func:`venkat_limiter_2d`."""
    m = U @ t.mean
    sx = U @ t.slope_x
    sz = U @ t.slope_z
    dpx, dmx = _differences(m, 1, inflow_means[:, None])
    dpz, dmz = _differences(m, 0, None)
    return m, sx, sz, dpx, dmx, dpz, dmz


def tvb_limiter_1d(
    U: Array, t: Tables1D, h: float | Array, M: float, backend: str | None = None
) -> int:
    """TVB minmod on the first Legendre moment (module docstring), in place.

    ``h`` is the element size, one number or one per element (a graded column: the threshold
    ``M h_j^2`` follows each element's own size).
    """
    if t.p == 0:
        return 0
    if _fast(U, backend) and U.ndim == 2:
        k = _kernel_tables(t)
        m = np.empty(U.shape[0])
        Mh2 = M * h * h
        return int(kernels.tvb_1d_kernel(U, k["mean"], k["slope"], k["one"], k["lin"], Mh2, m))
    m, s, dp, dm = _moments_1d(U, t)
    s_new = minmod_tvb(s, dp, dm, M * h * h)
    bad = s_new != s
    if bad.any():
        theta = _ratio(s_new[bad], s[bad])[:, None]
        mean_part = m[bad, None] * t.one
        lin = s[bad, None] * t.lin
        U[bad] = mean_part + s_new[bad, None] * t.lin + theta * (U[bad] - mean_part - lin)
        U[bad] = _restore_means(U[bad], m[bad], t)
    return int(bad.sum())


def tvb_limiter_2d(
    U: Array,
    t: Tables2D,
    hx: float,
    hz: float,
    M: float,
    inflow_means: Array,
    backend: str | None = None,
) -> int:
    """TVB minmod on the x and z Legendre moments of (nz, nx, nb) coefficients, in place."""
    if t.p == 0:
        return 0
    if _fast(U, backend) and U.ndim == 3:
        return _moment_kernel_2d(
            kernels.tvb_2d_kernel, U, t, M * hx * hx, M * hz * hz, inflow_means
        )
    m, sx, sz, dpx, dmx, dpz, dmz = _moments_2d(U, t, inflow_means)
    sx_new = minmod_tvb(sx, dpx, dmx, M * hx * hx)
    sz_new = minmod_tvb(sz, dpz, dmz, M * hz * hz)
    bad = (sx_new != sx) | (sz_new != sz)
    if bad.any():
        Ub = U[bad]
        lin = sx[bad, None] * t.lin_x + sz[bad, None] * t.lin_z
        lin_new = sx_new[bad, None] * t.lin_x + sz_new[bad, None] * t.lin_z
        theta = np.minimum(_ratio(sx_new[bad], sx[bad]), _ratio(sz_new[bad], sz[bad]))[:, None]
        mean_part = m[bad, None] * t.one
        U[bad] = _restore_means(mean_part + lin_new + theta * (Ub - mean_part - lin), m[bad], t)
    return int(bad.sum())


def _restore_means(Ub: Array, m: Array, t: Tables1D | Tables2D) -> Array:
    """``Ub`` (limited elements, (n, nb)) with the means that came out beyond [0, 1] put back
    to ``m`` (the kernels' ``_restore_mean``; module docstring, ``tvb``)."""
    for _ in range(3):
        mn = Ub @ t.mean
        off = ((mn < 0.0) | (mn > 1.0)) & (mn != m)
        if not off.any():
            break
        Ub[off] += (m[off] - mn[off])[:, None] * t.one
    return Ub


def _ratio(new: Array, old: Array) -> Array:
    """``new / old`` in [0, 1] (1 where old = 0): how much of a moment the limiter kept."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(old != 0.0, new / old, 1.0)
    return np.clip(r, 0.0, 1.0)


def venkat_factor(s: Array, dp: Array, dm: Array, eps2: float | Array) -> Array:
    """The smooth bound ``min(psi(+ face), psi(- face))`` in [0, 1] (module docstring)."""
    a = np.abs(s)
    out = np.ones_like(s)
    sign = np.sign(s)
    for d in (dp, dm):
        b = np.maximum(d * sign, 0.0)
        num = b * b + eps2 + 2.0 * a * b
        den = b * b + 2.0 * a * a + a * b + eps2
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(den > 0.0, num / den, 1.0)
        np.minimum(out, f, out=out)
    return np.minimum(out, 1.0)


def venkat_limiter_1d(
    U: Array, t: Tables1D, h: float | Array, K: float, backend: str | None = None
) -> int:
    """Smooth slope limiter on (nz, nb) coefficients, in place; returns elements changed.

    ``h`` is the element size, one number or one per element (``eps^2 = (K h_j)^3``).
    """
    if t.p == 0:
        return 0
    if _fast(U, backend) and U.ndim == 2:
        k = _kernel_tables(t)
        m = np.empty(U.shape[0])
        eps2 = (K * h) ** 3
        return int(kernels.venkat_1d_kernel(U, k["mean"], k["slope"], k["one"], eps2, m))
    m, s, dp, dm = _moments_1d(U, t)
    f = venkat_factor(s, dp, dm, (K * h) ** 3)
    mean_part = m[:, None] * t.one
    U[...] = mean_part + f[:, None] * (U - mean_part)  # one direction: slope and higher modes
    return int(np.count_nonzero(f < 1.0))


def venkat_limiter_2d(
    U: Array,
    t: Tables2D,
    hx: float,
    hz: float,
    K: float,
    inflow_means: Array,
    backend: str | None = None,
) -> int:
    """Smooth slope limiter on (nz, nx, nb) coefficients, in place; returns elements changed."""
    if t.p == 0:
        return 0
    if _fast(U, backend) and U.ndim == 3:
        eps2x, eps2z = (K * hx) ** 3, (K * hz) ** 3
        return _moment_kernel_2d(kernels.venkat_2d_kernel, U, t, eps2x, eps2z, inflow_means)
    m, sx, sz, dpx, dmx, dpz, dmz = _moments_2d(U, t, inflow_means)
    fx = venkat_factor(sx, dpx, dmx, (K * hx) ** 3)
    fz = venkat_factor(sz, dpz, dmz, (K * hz) ** 3)
    theta = np.minimum(fx, fz)
    mean_part = m[..., None] * t.one
    lin_x = sx[..., None] * t.lin_x
    lin_z = sz[..., None] * t.lin_z
    high = U - mean_part - lin_x - lin_z
    U[...] = mean_part + fx[..., None] * lin_x + fz[..., None] * lin_z + theta[..., None] * high
    return int(np.count_nonzero(theta < 1.0))


def _convex_check_points(t: Tables1D | Tables2D) -> bool:
    """Whether every check point's value is a convex combination of the coefficients and
    every coefficient is the value at a check point (p = 1: the vertex hats), so that the
    smallest and largest coefficient are the element's range at the check points."""
    Vc = t.Vc
    rows_convex = bool(np.all(Vc >= 0.0) and np.allclose(Vc.sum(axis=1), 1.0, atol=1e-14))
    unit = np.isclose(Vc, 1.0, atol=1e-15) & (np.abs(Vc).sum(axis=1, keepdims=True) <= 1 + 1e-15)
    return rows_convex and bool(np.all(unit.any(axis=0)))


def venkat_bounds_limiter_2d(
    U: Array,
    t: Tables2D,
    hx: float,
    hz: float,
    K: float,
    inflow_means: Array,
    lo: float = 0.0,
    hi: float = 1.0,
    backend: str | None = None,
) -> int:
    """``venkat_limiter_2d`` then ``bounds_limiter`` (``solver.limiter = "venkat_fused"``), in
    place; returns the elements changed by either.

    Where the coefficients bound the element's values (p = 1), the numba backend runs both in
    one pass (``kernels.venkat_bounds_2d_kernel``), equal to the two limiters to round-off, not
    bit for bit: it leaves alone the elements both limiters would keep instead of rewriting
    them, and reads the range of an element from its coefficients (the vertex values).  For
    p >= 2 a fused pass, which has to evaluate the check points element by element, measured
    no faster than the two blocked kernels (``docs/performance.md``, "Section speed"), so
    those run, and the result is ``venkat``'s bit for bit; so is the numpy backend's.
    """
    if t.p == 0:
        return 0
    k = _kernel_tables(t)
    if "convex" not in k:
        k["convex"] = _convex_check_points(t)
    if _fast(U, backend) and U.ndim == 3 and k["convex"]:
        m = np.empty(U.shape[:2])
        gm = np.ascontiguousarray(np.broadcast_to(inflow_means, (U.shape[0],)), dtype=float)
        args = (k["mean"], k["slope_x"], k["slope_z"], k["one"], k["lin_x"], k["lin_z"])
        eps2x, eps2z = (K * hx) ** 3, (K * hz) ** 3
        return int(kernels.venkat_bounds_2d_kernel(U, *args, eps2x, eps2z, gm, m, lo, hi))
    n = venkat_limiter_2d(U, t, hx, hz, K, inflow_means, backend=backend)
    return n + bounds_limiter(U, t, lo, hi, backend=backend)


def _venkat_fused_2d(
    t: Tables2D, hx: float, hz: float, K: float, inflow_means: Array
) -> Callable[[Array], int]:
    """:func:`venkat_bounds_limiter_2d` as a stage limiter: the kernel's arguments (tables,
    thresholds, the inflow means, scratch for the means) made once, not at every stage (they
    cost a third of the kernel's time on 80 x 40 elements)."""
    if t.p == 0:
        return lambda U: 0
    k = _kernel_tables(t)
    if "convex" not in k:
        k["convex"] = _convex_check_points(t)
    gm = np.ascontiguousarray(inflow_means, dtype=float)
    eps2x, eps2z = (K * hx) ** 3, (K * hz) ** 3
    tabs = (k["mean"], k["slope_x"], k["slope_z"], k["one"], k["lin_x"], k["lin_z"])
    scratch: dict[tuple[int, ...], Array] = {}
    kernel = kernels.venkat_bounds_2d_kernel

    def limit(U: Array) -> int:
        if not (k["convex"] and _fast(U, None) and U.ndim == 3 and gm.shape == U.shape[:1]):
            return venkat_bounds_limiter_2d(U, t, hx, hz, K, inflow_means)
        m = scratch.get(U.shape)
        if m is None:
            m = scratch[U.shape] = np.empty(U.shape[:2])
        return int(kernel(U, *tabs, eps2x, eps2z, gm, m, 0.0, 1.0))

    return limit


LIMITERS = ("none", "bounds", "tvb", "venkat", "subcell", "venkat_fused")


def stage_limiter(
    kind: str,
    t: Tables1D | Tables2D,
    h: float | tuple[float, float],
    *,
    tvb_M: float = 0.0,
    venkat_K: float = 5.0,
    inflow_means: Array | None = None,
) -> Callable[[Array], int]:
    """The limiter applied after every Runge-Kutta stage: ``kind`` (one of :data:`LIMITERS`),
    then the bounds limiter (module docstring); returns a function ``U -> elements changed``.

    ``h`` is the element size of a line mesh (the column, the psi mesh of the steady mode) or
    ``(hx, hz)`` of the section, whose inflow data ``inflow_means`` (one per row) act as the
    x-neighbour of the first column of elements.
    """
    if kind not in LIMITERS:
        raise ValueError(f"limiter must be one of {LIMITERS}, not {kind!r}")
    if kind == "none":
        return lambda U: 0
    if kind in ("bounds", "subcell"):  # subcell: the blending lives in the rhs (subcell.py)
        return lambda U: bounds_limiter(U, t)
    if isinstance(h, tuple):
        hx, hz = h
        if kind == "tvb":
            return lambda U: (
                tvb_limiter_2d(U, t, hx, hz, tvb_M, inflow_means) + bounds_limiter(U, t)
            )
        if kind == "venkat_fused":
            return _venkat_fused_2d(t, hx, hz, venkat_K, inflow_means)
        return lambda U: (
            venkat_limiter_2d(U, t, hx, hz, venkat_K, inflow_means) + bounds_limiter(U, t)
        )
    if kind == "tvb":
        return lambda U: tvb_limiter_1d(U, t, h, tvb_M) + bounds_limiter(U, t)
    # venkat and venkat_fused: on a line the two limiters are already cheap (docs/performance.md)
    return lambda U: venkat_limiter_1d(U, t, h, venkat_K) + bounds_limiter(U, t)
