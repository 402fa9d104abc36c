"""Numerical fluxes (Riemann solvers) for the scalar segregation law.

The DG scheme of Tassi, Bokhove & Vionnet (2007) used by TBT14 is upwind in the sense of the
exact Riemann solution, i.e. the Godunov flux of the face-normal flux

    g(phi) = a phi + b F(phi),     a = u n_x,  b = -n_z S,                    (TBT14 (2.9))

    G(phi_L, phi_R) = min_{phi_L <= phi <= phi_R} g(phi)   if phi_L <= phi_R,
                      max_{phi_R <= phi <= phi_L} g(phi)   otherwise          (Osher 1984)

``F`` is unimodal on [0, 1] (concave for TBT14's flux), so ``g`` has at most one interior
extremum, where ``F'(phi) = -a / b``; the min/max over an interval is then attained at an end
or at that point.  This gives a closed form without iteration.  On the axis-aligned faces of
our meshes either ``b = 0`` (x-faces: linear transport, Godunov = upwind) or ``a = 0`` (z-faces:
the extremum is the maximum of F).  Both are special cases of :func:`godunov_flux`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..physics import FluxModel

Array = np.ndarray


def upwind_flux(phiL: Array, phiR: Array, a: ArrayLike) -> Array:
    """Godunov flux of the linear flux ``g = a phi``: the upwind state times ``a``."""
    return np.maximum(a, 0.0) * phiL + np.minimum(a, 0.0) * phiR


def godunov_flux(phiL: Array, phiR: Array, a: ArrayLike, b: ArrayLike, flux: FluxModel) -> Array:
    """Exact Godunov flux of ``g(phi) = a phi + b F(phi)`` (module docstring); broadcasts.

    ``a = 0`` takes the maximum of F (``flux.phi_max``) directly, which is the z-face case.
    """
    phiL = np.asarray(phiL, dtype=float)
    phiR = np.asarray(phiR, dtype=float)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if not np.any(b):
        return upwind_flux(phiL, phiR, a)
    gL = a * phiL + b * flux.F(phiL)
    gR = a * phiR + b * flux.F(phiR)
    if not np.any(a):
        phie = flux.phi_max
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            phie = flux.critical_point(np.where(b != 0.0, -a / b, np.inf))
    ge = a * phie + b * flux.F(phie)
    lo = np.minimum(phiL, phiR)
    hi = np.maximum(phiL, phiR)
    inside = (phie >= lo) & (phie <= hi) & (b != 0.0)
    rising = phiL <= phiR
    gmin = np.minimum(gL, gR)
    gmax = np.maximum(gL, gR)
    gmin = np.where(inside, np.minimum(gmin, ge), gmin)
    gmax = np.where(inside, np.maximum(gmax, ge), gmax)
    return np.where(rising, gmin, gmax)
