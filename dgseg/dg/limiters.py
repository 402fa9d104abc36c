"""Limiters applied after every Runge-Kutta stage (both preserve cell means, hence mass).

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

The fast path (``backend = "numba"``, the default of ``kernels.default_backend()``) runs the
kernels of ``kernels.py`` on C-contiguous float arrays and is the same computation; the bounds
kernel first skips the elements that a cheap bound (mean plus the sum of the absolute
non-constant coefficients times the largest basis values) proves to be inside [lo, hi], which
in a segregated flow is almost all of them.  Other arrays (views) take the numpy path.
"""

from __future__ import annotations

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


def minmod_tvb(s: Array, dp: Array, dm: Array, Mh2: float) -> Array:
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


def tvb_limiter_1d(U: Array, t: Tables1D, h: float, M: float, backend: str | None = None) -> int:
    """TVB minmod on the first Legendre moment (module docstring), in place."""
    if t.p == 0:
        return 0
    if _fast(U, backend) and U.ndim == 2:
        k = _kernel_tables(t)
        m = np.empty(U.shape[0])
        Mh2 = M * h * h
        return int(kernels.tvb_1d_kernel(U, k["mean"], k["slope"], k["one"], k["lin"], Mh2, m))
    m = U @ t.mean
    s = U @ t.slope
    dp, dm = _differences(m, 0, None)
    s_new = minmod_tvb(s, dp, dm, M * h * h)
    bad = s_new != s
    if bad.any():
        theta = _ratio(s_new[bad], s[bad])[:, None]
        mean_part = m[bad, None] * t.one
        lin = s[bad, None] * t.lin
        U[bad] = mean_part + s_new[bad, None] * t.lin + theta * (U[bad] - mean_part - lin)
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
        k = _kernel_tables(t)
        m = np.empty(U.shape[:2])
        gm = np.ascontiguousarray(np.broadcast_to(inflow_means, (U.shape[0],)), dtype=float)
        return int(
            kernels.tvb_2d_kernel(
                U,
                k["mean"],
                k["slope_x"],
                k["slope_z"],
                k["one"],
                k["lin_x"],
                k["lin_z"],
                M * hx * hx,
                M * hz * hz,
                gm,
                m,
            )
        )
    m = U @ t.mean
    sx = U @ t.slope_x
    sz = U @ t.slope_z
    dpx, dmx = _differences(m, 1, inflow_means[:, None])
    dpz, dmz = _differences(m, 0, None)
    sx_new = minmod_tvb(sx, dpx, dmx, M * hx * hx)
    sz_new = minmod_tvb(sz, dpz, dmz, M * hz * hz)
    bad = (sx_new != sx) | (sz_new != sz)
    if bad.any():
        Ub = U[bad]
        lin = sx[bad, None] * t.lin_x + sz[bad, None] * t.lin_z
        lin_new = sx_new[bad, None] * t.lin_x + sz_new[bad, None] * t.lin_z
        theta = np.minimum(_ratio(sx_new[bad], sx[bad]), _ratio(sz_new[bad], sz[bad]))[:, None]
        mean_part = m[bad, None] * t.one
        U[bad] = mean_part + lin_new + theta * (Ub - mean_part - lin)
    return int(bad.sum())


def _ratio(new: Array, old: Array) -> Array:
    """``new / old`` in [0, 1] (1 where old = 0): how much of a moment the limiter kept."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(old != 0.0, new / old, 1.0)
    return np.clip(r, 0.0, 1.0)


def venkat_limiter_1d_fast(U: Array, t: Tables1D, h: float, K: float) -> int | None:
    """Numba version of ``smooth_limiter.venkat_limiter_1d``; None where it does not apply.

    ``smooth_limiter.py`` (the numpy reference, not in this module) can call this first and
    fall back on its own code when it returns None (numpy backend, views, p = 0).
    """
    if t.p == 0 or not (_fast(U, None) and U.ndim == 2):
        return None
    k = _kernel_tables(t)
    m = np.empty(U.shape[0])
    return int(kernels.venkat_1d_kernel(U, k["mean"], k["slope"], k["one"], (K * h) ** 3, m))


def venkat_limiter_2d_fast(
    U: Array, t: Tables2D, hx: float, hz: float, K: float, inflow_means: Array
) -> int | None:
    """Numba version of ``smooth_limiter.venkat_limiter_2d``; None where it does not apply."""
    if t.p == 0 or not (_fast(U, None) and U.ndim == 3):
        return None
    k = _kernel_tables(t)
    m = np.empty(U.shape[:2])
    gm = np.ascontiguousarray(np.broadcast_to(inflow_means, (U.shape[0],)), dtype=float)
    return int(
        kernels.venkat_2d_kernel(
            U,
            k["mean"],
            k["slope_x"],
            k["slope_z"],
            k["one"],
            k["lin_x"],
            k["lin_z"],
            (K * hx) ** 3,
            (K * hz) ** 3,
            gm,
            m,
        )
    )
