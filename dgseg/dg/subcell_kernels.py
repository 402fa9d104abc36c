"""Numba kernels of the sub-cell shock capturing (``subcell.py``).

* :func:`indicator_kernel`: the modal energy indicator of Hennemann et al. (2021) per element,
  before the neighbour smoothing (:func:`smooth_1d`, :func:`smooth_2d`);
* ``fv_blend_1d`` / ``fv_blend_2d``: the first-order Godunov finite-volume update on the
  Gauss-Lobatto sub-cells of each element with ``alpha > 0``, blended into the DG right-hand
  side in place, ``out <- (1 - alpha) out + alpha Q r_FV``.

The blending kernels are templates over the flux law, compiled once per law as the DG kernels
of ``kernels.py`` are (:func:`subcell_kernels`), with the same inlined Godunov flux
(``kernels._godunov_z_sel``), so that the finite-volume fluxes at the element faces are the ones
the DG face term uses.  Elements with ``alpha = 0`` (almost all of them in a segregated flow)
are skipped, so the cost is that of the indicator plus the few shocked elements.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import prange

from . import kernels
from .kernels import INFLOW, WALL, _Kernel  # noqa: F401  (the templates read them as globals)

Array = np.ndarray


def _F(phi, params):
    raise NotImplementedError("template: use subcell_kernels(flux)")


def _godunov_z_sel(phiL, phiR, b, params, ext, Fext):
    raise NotImplementedError("template: use subcell_kernels(flux)")


def indicator_kernel(
    U, modal, level, high, T, q, amin, amax, Vc, mean, one, vcmax, r0, room, alpha
):
    """Raw blending weight per element of ``U`` (elements, nb) into ``alpha`` (elements,).

    The modal energy indicator of Persson & Peraire (2006) with the threshold of Hennemann et
    al. (2021, ``tables.threshold_hg``): with the orthonormal Legendre coefficients m of the
    element, E is the share of the energy ``sum m**2`` held by the modes of level >= ``high``
    (``min(2, p)``: what is not linear, ``subcell.py`` says why), and
    ``alpha = 1 / (1 + (T / E)**q)``, a logistic in ln E, cut off continuously,
    ``(alpha - amin) / (1 - amin)`` clipped to [0, amax].  Why not Hennemann's logistic in E,
    the second share of Trixi.jl's ``IndicatorHennemannGassner`` and its jump to 0 below amin:
    ``docs/numerics.md``, "Sub-cell shock capturing".  The mean mode counts as
    ``max(m0, 1 - m0)``, so that the indicator is the same for phi and 1 - phi (either species)
    and a small smooth rise out of a pure region (phi ~ 0) is not a large share of a tiny energy.
    """
    ne, nb = U.shape
    nm = modal.shape[0]
    for e in prange(ne):
        tot = 0.0
        low = 0.0
        for k in range(nm):
            m = 0.0
            for b in range(nb):
                m += modal[k, b] * U[e, b]
            if k == 0:
                m = max(m, 1.0 - m)
            m2 = m * m
            tot += m2
            if level[k] < high:
                low += m2
        E = (tot - low) / tot
        a = 1.0 / (1.0 + (T / max(E, 1e-300)) ** q)
        a = (a - amin) / (1.0 - amin)
        if r0 < 1.0:
            a = max(a, _bounds_weight(U, e, Vc, mean, one, vcmax, r0, room))
        alpha[e] = min(max(a, 0.0), amax)


def _bounds_weight(U, e, Vc, mean, one, vcmax, r0, room):
    """The bounds part of the weight: a smooth ramp of how far element e reaches to 0 or 1.

    With the mean m and the values v at the check points ``Vc`` (the bounds limiter's),
    ``rho = max((m - min v) / (m - 0), (max v - m) / (1 - m))`` is the share of the room to the
    bound that the polynomial uses (rho = 1: it touches 0 or 1, where the bounds limiter would
    clip the next DG update).  The weight is ``s((rho - r0) / (1 - r0))`` with the smoothstep
    ``s(x) = x^2 (3 - 2x)`` on [0, 1]: 0 below ``r0``, 1 at the bound, C^1 in U.  A cheap bound
    (mean plus the sum of the non-constant coefficients times the largest basis values, as in
    ``kernels.bounds_kernel``) skips the elements that stay far from the bounds.
    """
    nb = U.shape[1]
    m = 0.0
    for b in range(nb):
        m += mean[b] * U[e, b]
    dev = 0.0
    for b in range(nb):
        dev += abs(U[e, b] - m * one[b]) * vcmax[b]
    room_lo = max(m, room)
    room_hi = max(1.0 - m, room)
    if dev <= r0 * room_lo and dev <= r0 * room_hi:
        return 0.0
    vmin = m
    vmax = m
    for c in range(Vc.shape[0]):
        v = 0.0
        for b in range(nb):
            v += Vc[c, b] * U[e, b]
        vmin = min(vmin, v)
        vmax = max(vmax, v)
    rho = max((m - vmin) / room_lo, (vmax - m) / room_hi)
    x = (min(rho, 1.0) - r0) / (1.0 - r0)
    if x <= 0.0:
        return 0.0
    return x * x * (3.0 - 2.0 * x)


def smooth_1d(raw, alpha):
    """``alpha_j = max(raw_j, raw_{j +- 1} / 2)``: the neighbour smoothing of Hennemann et al."""
    n = raw.shape[0]
    for j in range(n):
        a = raw[j]
        if j > 0:
            a = max(a, 0.5 * raw[j - 1])
        if j < n - 1:
            a = max(a, 0.5 * raw[j + 1])
        alpha[j] = a


def smooth_2d(raw, alpha):
    """As :func:`smooth_1d` over the four face neighbours of an (nz, nx) array."""
    nz, nx = raw.shape
    for j in range(nz):
        for i in range(nx):
            a = raw[j, i]
            if j > 0:
                a = max(a, 0.5 * raw[j - 1, i])
            if j < nz - 1:
                a = max(a, 0.5 * raw[j + 1, i])
            if i > 0:
                a = max(a, 0.5 * raw[j, i - 1])
            if i < nx - 1:
                a = max(a, 0.5 * raw[j, i + 1])
            alpha[j, i] = a


def fv_blend_1d(U, out, P, Q, invw, Ssub, Sf, alpha, params, ext, Fext):
    """Blend the sub-cell Godunov update into the DG right-hand side ``out`` (line mesh).

    ``P`` (ns, nb) gives the sub-cell values (nodal values at the Lobatto points, the first and
    last are the element's end traces), ``Q`` its inverse, ``invw[j, i] = 1 / (h_j w_i)``,
    ``Ssub[j, i]`` S at the interior sub-cell face i + 1 of element j, ``Sf`` S at the interior
    element faces; the walls at both ends carry no flux.  The flux at an element face is the
    Godunov flux of the end traces, the one of the DG face term.
    """
    n, nb = U.shape
    ns = P.shape[0]
    nblk = (n + 63) // 64
    for blk in prange(nblk):
        v = np.empty(ns)
        r = np.empty(ns)
        for j in range(blk * 64, min(n, blk * 64 + 64)):
            a = alpha[j]
            if a == 0.0:
                continue
            for i in range(ns):
                t = 0.0
                for b in range(nb):
                    t += P[i, b] * U[j, b]
                v[i] = t
            Flo = 0.0
            if j > 0:
                t = 0.0
                for b in range(nb):
                    t += P[ns - 1, b] * U[j - 1, b]
                Flo = _godunov_z_sel(t, v[0], -Sf[j - 1], params, ext, Fext)
            Fhi = 0.0
            if j < n - 1:
                t = 0.0
                for b in range(nb):
                    t += P[0, b] * U[j + 1, b]
                Fhi = _godunov_z_sel(v[ns - 1], t, -Sf[j], params, ext, Fext)
            Fl = Flo
            for i in range(ns):
                if i == ns - 1:
                    Fr = Fhi
                else:
                    Fr = _godunov_z_sel(v[i], v[i + 1], -Ssub[j, i], params, ext, Fext)
                r[i] = (Fl - Fr) * invw[j, i]
                Fl = Fr
            for b in range(nb):
                t = 0.0
                for i in range(ns):
                    t += Q[b, i] * r[i]
                out[j, b] = (1.0 - a) * out[j, b] + a * t


def fv_blend_2d(
    U,
    out,
    P,
    Q,
    n1,
    invwx,
    invwz,
    uc,
    Ssub,
    Sf,
    west,
    gW,
    east,
    gE,
    seg,
    alpha,
    params,
    ext,
    Fext,
):
    """Blend the sub-cell Godunov update into the DG right-hand side ``out`` (section).

    ``n1 = p + 1`` sub-cells per direction, node ``k = a n1 + c`` (a along x, c along z);
    ``invwx[a] = 1 / (hx w_a)``, ``invwz[c] = 1 / (hz w_c)``; ``uc[j, c]`` the velocity at the
    Lobatto heights of row j; ``Ssub[j, c]`` S at the interior sub-cell face c + 1 of row j and
    ``Sf`` at the interior element faces.  x-fluxes are upwind, z-fluxes Godunov; the sides x = 0
    and x = L take the kinds and exterior traces of the DG face term (``gW``, ``gE`` at the
    Lobatto points of the faces), walls at z = 0, 1 carry no flux.  With the face term of
    ``tables_2d_lobatto_faces`` these are the DG face fluxes, point by point.
    """
    nz, nx, nb = U.shape
    for j in prange(nz):
        v = np.empty((n1, n1))
        r = np.empty((n1, n1))
        Fx = np.empty(n1 + 1)
        Gz = np.empty(n1 + 1)
        for i in range(nx):
            al = alpha[j, i]
            if al == 0.0:
                continue
            for a in range(n1):
                for c in range(n1):
                    t = 0.0
                    k = a * n1 + c
                    for b in range(nb):
                        t += P[k, b] * U[j, i, b]
                    v[a, c] = t
            # x-fluxes, row by row of sub-cells
            for c in range(n1):
                u = uc[j, c]
                up = max(u, 0.0)
                um = min(u, 0.0)
                if i > 0:
                    t = 0.0
                    k = (n1 - 1) * n1 + c
                    for b in range(nb):
                        t += P[k, b] * U[j, i - 1, b]
                    Fx[0] = up * t + um * v[0, c]
                elif west == WALL:
                    Fx[0] = 0.0
                else:
                    outer = gW[j, c] if west == INFLOW else v[0, c]
                    Fx[0] = up * outer + um * v[0, c]
                for a in range(1, n1):
                    Fx[a] = up * v[a - 1, c] + um * v[a, c]
                if i < nx - 1:
                    t = 0.0
                    for b in range(nb):
                        t += P[c, b] * U[j, i + 1, b]
                    Fx[n1] = up * v[n1 - 1, c] + um * t
                elif east == WALL:
                    Fx[n1] = 0.0
                else:
                    outer = gE[j, c] if east == INFLOW else v[n1 - 1, c]
                    Fx[n1] = up * v[n1 - 1, c] + um * outer
                for a in range(n1):
                    r[a, c] = (Fx[a] - Fx[a + 1]) * invwx[a]
            if seg:
                for a in range(n1):
                    Gz[0] = 0.0
                    if j > 0:
                        t = 0.0
                        k = a * n1 + n1 - 1
                        for b in range(nb):
                            t += P[k, b] * U[j - 1, i, b]
                        Gz[0] = _godunov_z_sel(t, v[a, 0], -Sf[j - 1], params, ext, Fext)
                    for c in range(1, n1):
                        Gz[c] = _godunov_z_sel(
                            v[a, c - 1], v[a, c], -Ssub[j, c - 1], params, ext, Fext
                        )
                    Gz[n1] = 0.0
                    if j < nz - 1:
                        t = 0.0
                        k = a * n1
                        for b in range(nb):
                            t += P[k, b] * U[j + 1, i, b]
                        Gz[n1] = _godunov_z_sel(v[a, n1 - 1], t, -Sf[j], params, ext, Fext)
                    for c in range(n1):
                        r[a, c] += (Gz[c] - Gz[c + 1]) * invwz[c]
            for b in range(nb):
                t = 0.0
                for a in range(n1):
                    for c in range(n1):
                        t += Q[b, a * n1 + c] * r[a, c]
                out[j, i, b] = (1.0 - al) * out[j, i, b] + al * t


_bounds_weight = numba.njit(inline="always", fastmath=kernels._FM)(_bounds_weight)
indicator = _Kernel(indicator_kernel)
smooth_1d_kernel = numba.njit(cache=True)(smooth_1d)
smooth_2d_kernel = numba.njit(cache=True)(smooth_2d)


class SubcellKernels:
    """``fv_blend_1d`` and ``fv_blend_2d`` compiled for one flux law (as ``FluxKernels``)."""

    def __init__(self, formula, nparams: int, tag: str):
        g = dict(globals())
        inline = {"fastmath": kernels._FM, "inline": "always"}
        g["_formula"] = numba.njit(**inline)(formula)
        g["_F"] = numba.njit(**inline)(kernels._copy(kernels._ADAPTERS[nparams], g, ""))
        g["_godunov_z_sel"] = numba.njit(**inline)(kernels._copy(kernels._godunov_z_sel, g, ""))
        self.fv_blend_1d = _Kernel(fv_blend_1d, g, tag)
        self.fv_blend_2d = _Kernel(fv_blend_2d, g, tag)


_CACHE: dict[tuple, SubcellKernels] = {}


def subcell_kernels(flux) -> SubcellKernels:
    """The blending kernels for the flux law of ``flux``, memoised (one copy per formula)."""
    formula = type(flux).formula
    nparams = len(flux.params)
    key = (formula, nparams)
    if key not in _CACHE:
        tag = f"__{type(flux).__name__}_{kernels._digest(formula.__code__)[:12]}"
        _CACHE[key] = SubcellKernels(formula, nparams, tag)
    return _CACHE[key]
