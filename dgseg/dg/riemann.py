"""Numerical fluxes (Riemann solvers) for the scalar segregation law.

The DG scheme of Tassi, Bokhove & Vionnet (2007) used by TBT14 is upwind in the sense of the
exact Riemann solution, i.e. the Godunov flux of the face-normal flux

    g(phi) = a phi + b F(phi),     a = u n_x,  b = -n_z S,                    (TBT14 (2.9))

    G(phi_L, phi_R) = min_{phi_L <= phi <= phi_R} g(phi)   if phi_L <= phi_R,
                      max_{phi_R <= phi <= phi_L} g(phi)   otherwise          (Osher 1984)

The min/max over an interval is attained at an end or at an interior extremum of g, so the
flux is closed form whenever those extrema are known (:func:`godunov_flux` picks by what the
flux law declares, see ``dgseg.physics.FluxLaw``):

* ``a = 0`` (z-faces): the extrema of g are those of F, ``flux.extrema`` (the maximum of a
  unimodal F, e.g. TBT14's; a law without a closed form finds them once by bisection);
* ``a != 0``, ``flux.concave``: F' is monotone, g has one extremum, where ``F'(phi) = -a / b``
  (``flux.critical_point``);
* ``a != 0`` otherwise: sampling and bracketing (:func:`sampled_godunov_flux`).

On the axis-aligned faces of our meshes either ``b = 0`` (x-faces: linear transport, Godunov =
upwind) or ``a = 0`` (z-faces).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..physics import FluxModel

Array = np.ndarray

SAMPLES = 64  # cells of the sampling grid of the general fallback
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def upwind_flux(phiL: Array, phiR: Array, a: ArrayLike) -> Array:
    """Godunov flux of the linear flux ``g = a phi``: the upwind state times ``a``."""
    return np.maximum(a, 0.0) * phiL + np.minimum(a, 0.0) * phiR


def godunov_flux(phiL: Array, phiR: Array, a: ArrayLike, b: ArrayLike, flux: FluxModel) -> Array:
    """Exact Godunov flux of ``g(phi) = a phi + b F(phi)`` (module docstring); broadcasts."""
    phiL = np.asarray(phiL, dtype=float)
    phiR = np.asarray(phiR, dtype=float)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if not np.any(b):
        return upwind_flux(phiL, phiR, a)
    if not np.any(a):
        candidates = flux.extrema
    elif flux.concave:
        with np.errstate(divide="ignore", invalid="ignore"):
            candidates = (flux.critical_point(np.where(b != 0.0, -a / b, np.inf)),)
    else:
        return sampled_godunov_flux(phiL, phiR, a, b, flux)
    gL = a * phiL + b * flux.F(phiL)
    gR = a * phiR + b * flux.F(phiR)
    lo = np.minimum(phiL, phiR)
    hi = np.maximum(phiL, phiR)
    rising = phiL <= phiR
    gmin = np.minimum(gL, gR)
    gmax = np.maximum(gL, gR)
    for phie in candidates:
        ge = a * phie + b * flux.F(phie)
        inside = (phie >= lo) & (phie <= hi) & (b != 0.0)
        gmin = np.where(inside, np.minimum(gmin, ge), gmin)
        gmax = np.where(inside, np.maximum(gmax, ge), gmax)
    return np.where(rising, gmin, gmax)


def sampled_godunov_flux(
    phiL: ArrayLike, phiR: ArrayLike, a: ArrayLike, b: ArrayLike, flux: FluxModel
) -> Array:
    """Godunov flux of ``a phi + b F`` for any F: the general fallback of :func:`godunov_flux`.

    ``g`` (negated for a max) is sampled on ``SAMPLES + 1`` equally spaced points of
    ``[min, max](phiL, phiR)``; the best sample's two neighbouring cells bracket a minimum,
    refined by 80 golden-section steps (the bracket shrinks below rounding).  The ends count as
    candidates exactly.  The result is g at a point of the interval, never beyond the true
    optimum, and equal to it up to rounding unless g has another local optimum within one
    sample cell of the best one that is deeper by less than the sampling can see (for a smooth
    F: ``|g''| (interval / SAMPLES)**2``).
    """
    phiL, phiR, a, b = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (phiL, phiR, a, b))
    )
    sign = np.where(phiL <= phiR, 1.0, -1.0)[..., None]  # minimise sign * g
    aa, bb = a[..., None], b[..., None]

    def h(x: Array) -> Array:
        return sign * (aa * x + bb * flux.F(x))

    lo = np.minimum(phiL, phiR)[..., None]
    width = np.maximum(phiL, phiR)[..., None] - lo
    x = lo + width * np.linspace(0.0, 1.0, SAMPLES + 1)
    hx = h(x)
    m = np.argmin(hx, axis=-1)[..., None]
    xl = np.take_along_axis(x, np.maximum(m - 1, 0), axis=-1)
    xr = np.take_along_axis(x, np.minimum(m + 1, SAMPLES), axis=-1)
    for _ in range(80):
        c = xr - _GOLDEN * (xr - xl)
        d = xl + _GOLDEN * (xr - xl)
        left = h(c) < h(d)
        xr = np.where(left, d, xr)
        xl = np.where(left, xl, c)
    ends = np.concatenate([h(phiL[..., None]), h(phiR[..., None])], axis=-1)
    best = np.minimum(np.minimum(hx.min(axis=-1), h(0.5 * (xl + xr))[..., 0]), ends.min(axis=-1))
    return sign[..., 0] * best
