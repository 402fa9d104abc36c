"""A smooth slope limiter, so that steady states converge (solver.limiter = "venkat").

The numpy code below is the readable reference; with the numba backend (the default) the
functions hand over to ``kernels.venkat_1d_kernel`` / ``venkat_2d_kernel``, which
``tests/test_kernels.py`` checks against it to 1e-13.

The minmod (TVB) limiter of ``limiters.py`` is a non-smooth map of the coefficients.  On some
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

import numpy as np

from .limiters import _differences, venkat_limiter_1d_fast, venkat_limiter_2d_fast
from .tables import Tables1D, Tables2D

Array = np.ndarray


def venkat_factor(s: Array, dp: Array, dm: Array, eps2: float) -> Array:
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


def venkat_limiter_1d(U: Array, t: Tables1D, h: float, K: float) -> int:
    """Smooth slope limiter on (nz, nb) coefficients, in place; returns elements changed."""
    if t.p == 0:
        return 0
    n = venkat_limiter_1d_fast(U, t, h, K)  # the numba kernel (kernels.venkat_1d_kernel)
    if n is not None:
        return n
    m = U @ t.mean
    s = U @ t.slope
    dp, dm = _differences(m, 0, None)
    f = venkat_factor(s, dp, dm, (K * h) ** 3)
    mean_part = m[:, None] * t.one
    U[...] = mean_part + f[:, None] * (U - mean_part)  # one direction: slope and higher modes
    return int(np.count_nonzero(f < 1.0))


def venkat_limiter_2d(
    U: Array, t: Tables2D, hx: float, hz: float, K: float, inflow_means: Array
) -> int:
    """Smooth slope limiter on (nz, nx, nb) coefficients, in place; returns elements changed."""
    if t.p == 0:
        return 0
    n = venkat_limiter_2d_fast(U, t, hx, hz, K, inflow_means)
    if n is not None:
        return n
    m = U @ t.mean
    sx = U @ t.slope_x
    sz = U @ t.slope_z
    dpx, dmx = _differences(m, 1, inflow_means[:, None])
    dpz, dmz = _differences(m, 0, None)
    fx = venkat_factor(sx, dpx, dmx, (K * hx) ** 3)
    fz = venkat_factor(sz, dpz, dmz, (K * hz) ** 3)
    theta = np.minimum(fx, fz)
    mean_part = m[..., None] * t.one
    lin_x = sx[..., None] * t.lin_x
    lin_z = sz[..., None] * t.lin_z
    high = U - mean_part - lin_x - lin_z
    U[...] = mean_part + fx[..., None] * lin_x + fz[..., None] * lin_z + theta[..., None] * high
    return int(np.count_nonzero(theta < 1.0))
