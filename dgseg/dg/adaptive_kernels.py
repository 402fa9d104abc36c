"""The fused numba kernel of :meth:`dgseg.dg.adaptive_section.AdaptiveSection2D.rhs`.

The same computation as the numpy reference ``AdaptiveSection2D.rhs_numpy``, in three passes
without temporaries: per element the volume term; per face (the hanging halves listed once
each) the two traces at every face point (rows of ``adaptive_section.side_tables``), one
numerical flux there, lifted into both elements with opposite signs (so mass is conserved to
round-off); per element the inverse mass matrix over the element's area.

The flux law enters as in ``kernels.flux_kernels``: the template is copied per law with the
law's ``formula`` inlined (``kernels._F``, ``kernels._godunov_z_sel``), cached on disk by numba.
"""

from __future__ import annotations

import numba
import numpy as np

from . import kernels as K

Array = np.ndarray
INFLOW, WALL = K.INFLOW, K.WALL


def _F(phi, params):
    """The law's ``F``: bound per law by :func:`section_tree_kernel`."""
    raise NotImplementedError("template: use section_tree_kernel(flux)")


def _godunov_z_sel(phiL, phiR, b, params, ext, Fext):
    """``kernels._godunov_z_sel`` with the law's ``F``: bound by :func:`section_tree_kernel`."""
    raise NotImplementedError("template: use section_tree_kernel(flux)")


def rhs_section_tree(
    U, out, Vq, DXq, DZq, wu, wS, use_z, T, Minv, measure,
    lo, hi, code_lo, code_hi, axis, w, uface, Sface,
    west, w_w, u_w, g_w, kind_w, east, w_e, u_e, g_e, kind_e,
    params, ext, Fext,
):  # fmt: skip
    """dU/dt into ``out`` (elements, nb); returns the inflow rate (x = 0 in minus x = L out).

    ``T`` (12 nf, nb) holds the basis on the four sides at the three point sets; each face
    point's trace is evaluated from the element's coefficients there and its flux lifted back
    with the same row, on both sides.
    """
    n, nb = U.shape
    nq = Vq.shape[0]
    nf = w.shape[1] if w.shape[0] > 0 else w_w.shape[1]
    r = np.empty(nb)
    for e in range(n):
        for b in range(nb):
            r[b] = 0.0
        for q in range(nq):
            phi = 0.0
            for b in range(nb):
                phi += U[e, b] * Vq[q, b]
            cx = wu[e, q] * phi
            cz = wS[e, q] * _F(phi, params) if use_z else 0.0
            for b in range(nb):
                r[b] += cx * DXq[q, b] + cz * DZq[q, b]
        for b in range(nb):
            out[e, b] = r[b]
    for f in range(lo.shape[0]):
        a_e, b_e = lo[f], hi[f]
        ca, cb = code_lo[f] * nf, code_hi[f] * nf
        for k in range(nf):
            pa = 0.0
            pb = 0.0
            for b in range(nb):
                pa += T[ca + k, b] * U[a_e, b]
                pb += T[cb + k, b] * U[b_e, b]
            if axis[f] == 0:
                u = uface[f, k]
                F = max(u, 0.0) * pa + min(u, 0.0) * pb
            elif use_z:
                F = _godunov_z_sel(pa, pb, -Sface[f], params, ext, Fext)
            else:
                F = 0.0
            Fw = F * w[f, k]
            for b in range(nb):
                out[a_e, b] -= Fw * T[ca + k, b]
                out[b_e, b] += Fw * T[cb + k, b]
    inflow = 0.0
    if kind_w != WALL:
        for i in range(west.shape[0]):
            e = west[i]
            for k in range(nf):
                inner = 0.0  # side WEST, whole: rows 0 .. nf - 1
                for b in range(nb):
                    inner += T[k, b] * U[e, b]
                outer = g_w[i, k] if kind_w == INFLOW else inner
                u = u_w[i, k]
                Fw = (max(u, 0.0) * outer + min(u, 0.0) * inner) * w_w[i, k]
                for b in range(nb):
                    out[e, b] += Fw * T[k, b]
                inflow += Fw
    if kind_e != WALL:
        for i in range(east.shape[0]):
            e = east[i]
            for k in range(nf):
                inner = 0.0  # side EAST, whole: rows 3 nf .. 4 nf - 1
                for b in range(nb):
                    inner += T[3 * nf + k, b] * U[e, b]
                outer = g_e[i, k] if kind_e == INFLOW else inner
                u = u_e[i, k]
                Fw = (max(u, 0.0) * inner + min(u, 0.0) * outer) * w_e[i, k]
                for b in range(nb):
                    out[e, b] -= Fw * T[3 * nf + k, b]
                inflow -= Fw
    for e in range(n):
        for b in range(nb):
            s = 0.0
            for c in range(nb):
                s += out[e, c] * Minv[c, b]
            r[b] = s / measure[e]
        for b in range(nb):
            out[e, b] = r[b]
    return inflow


_COMPILED: dict[tuple, object] = {}


def section_tree_kernel(flux):
    """:func:`rhs_section_tree` compiled for the flux law of ``flux`` (memoised)."""
    formula = type(flux).formula
    nparams = len(flux.params)
    key = (formula, nparams)
    if key not in _COMPILED:
        g = dict(K.__dict__)  # the law's F and Godunov flux, as kernels.FluxKernels binds them
        inline = {"fastmath": K._FM, "inline": "always"}
        g["_formula"] = numba.njit(**inline)(formula)
        g["_F"] = numba.njit(**inline)(K._copy(K._ADAPTERS[nparams], g, ""))
        g["_godunov_z_sel"] = numba.njit(**inline)(K._copy(K._godunov_z_sel, g, ""))
        mod = dict(globals())
        mod["_F"], mod["_godunov_z_sel"] = g["_F"], g["_godunov_z_sel"]
        tag = f"__{type(flux).__name__}_{K._digest(formula.__code__)[:12]}"
        _COMPILED[key] = numba.njit(cache=True, fastmath=K._FM)(K._copy(rhs_section_tree, mod, tag))
    return _COMPILED[key]


@numba.njit(cache=True, fastmath=K._FM, inline="always")
def _bound(s, d, h, venkat, c):
    """The factor of a moment ``s`` against one neighbour difference ``d`` (the numpy
    reference ``AdaptiveSection2D._slope_limit``): Venkatakrishnan's psi with eps^2 = (c h)^3,
    or the minmod bound min(|s|, room) / |s| unlimited below c h^2 (TVB)."""
    a = abs(s)
    sgn = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    b = max(d * sgn, 0.0)
    if venkat:
        eps2 = (c * h) ** 3
        den = b * b + 2.0 * a * a + a * b + eps2
        return (b * b + eps2 + 2.0 * a * b) / den if den > 0.0 else 1.0
    if a <= c * h * h or a == 0.0:
        return 1.0
    return min(a, b) / a


@numba.njit(cache=True, fastmath=K._FM)
def _tree_factors(
    U, mean, slope_x, slope_z, lo, hi, axis, west, gm, has_gm, hx, hz, venkat, c, m, sx, sz,
    fx, fz,
):  # fmt: skip
    """The first passes of both tree slope limiters (:func:`slope_limit_tree`,
    :func:`venkat_bounds_tree`): every element's mean ``m`` and moments ``sx``, ``sz``, and the
    factors ``fx``, ``fz`` of the moments, the least :func:`_bound` over the element's faces
    (and, with ``has_gm``, the ghost means ``gm`` west of the elements ``west``)."""
    n, nb = U.shape
    for e in range(n):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for b in range(nb):
            a0 += U[e, b] * mean[b]
            a1 += U[e, b] * slope_x[b]
            a2 += U[e, b] * slope_z[b]
        m[e], sx[e], sz[e] = a0, a1, a2
        fx[e] = 1.0
        fz[e] = 1.0
    for f in range(lo.shape[0]):
        i, j = lo[f], hi[f]
        d = m[j] - m[i]
        if axis[f] == 0:
            fx[i] = min(fx[i], _bound(sx[i], d, hx[i], venkat, c))
            fx[j] = min(fx[j], _bound(sx[j], d, hx[j], venkat, c))
        else:
            fz[i] = min(fz[i], _bound(sz[i], d, hz[i], venkat, c))
            fz[j] = min(fz[j], _bound(sz[j], d, hz[j], venkat, c))
    if has_gm:
        for k in range(west.shape[0]):
            e = west[k]
            fx[e] = min(fx[e], _bound(sx[e], m[e] - gm[k], hx[e], venkat, c))


@numba.njit(cache=True, fastmath=K._FM)
def slope_limit_tree(
    U, mean, slope_x, slope_z, one, lin_x, lin_z, lo, hi, axis, west, gm, has_gm, hx, hz,
    venkat, c, m, sx, sz, fx, fz,
):  # fmt: skip
    """The TVB (``venkat`` False, ``c = M``) or smooth (``c = K``) slope limiter of
    ``AdaptiveSection2D`` in place; returns the number of elements changed."""
    n, nb = U.shape
    _tree_factors(
        U, mean, slope_x, slope_z, lo, hi, axis, west, gm, has_gm, hx, hz, venkat, c, m, sx, sz,
        fx, fz,
    )  # fmt: skip
    count = 0
    for e in range(n):
        ax = min(fx[e], 1.0)
        az = min(fz[e], 1.0)
        if ax >= 1.0 and az >= 1.0:
            continue
        theta = min(ax, az)
        if (not venkat) or theta < 1.0:
            count += 1
        for b in range(nb):
            mp = m[e] * one[b]
            lx = sx[e] * lin_x[b]
            lz = sz[e] * lin_z[b]
            U[e, b] = mp + ax * lx + az * lz + theta * (U[e, b] - mp - lx - lz)
    return count


@numba.njit(cache=True, fastmath=K._FM)
def venkat_bounds_tree(
    U, mean, slope_x, slope_z, one, lin_x, lin_z, lo, hi, axis, west, gm, has_gm, hx, hz,
    c, m, sx, sz, fx, fz,
):  # fmt: skip
    """The smooth slope limiter of :func:`slope_limit_tree` and the Zhang-Shu bounds into
    [0, 1] in one pass (``solver.limiter = "venkat_fused"`` on the tree), for a basis whose
    coefficients bound the element's values (p = 1: the vertex hats), in place; count of the
    elements changed by either, as ``venkat`` then ``bounds`` count them.

    Equal to the two limiters to round-off, not bit for bit, for the reasons of
    ``kernels.venkat_bounds_2d_kernel`` (the same fusion on the uniform section): an element
    whose factors are both 1 is not rewritten, the bounds step uses the mean of before the slope
    limiter (which keeps it), and the range of an element at the check points is that of its
    coefficients (every check point a convex combination of them, the vertices check points).
    """
    n, nb = U.shape
    _tree_factors(
        U, mean, slope_x, slope_z, lo, hi, axis, west, gm, has_gm, hx, hz, True, c, m, sx, sz,
        fx, fz,
    )  # fmt: skip
    count = 0
    w = np.empty(nb)
    for e in range(n):
        ax = min(fx[e], 1.0)
        az = min(fz[e], 1.0)
        theta = min(ax, az)
        changed = theta < 1.0
        me = m[e]
        for b in range(nb):
            w[b] = U[e, b]
        if changed:
            for b in range(nb):
                mp = me * one[b]
                lx = sx[e] * lin_x[b]
                lz = sz[e] * lin_z[b]
                w[b] = mp + ax * lx + az * lz + theta * (w[b] - mp - lx - lz)
            count += 1
        vmin = w[0]
        vmax = w[0]
        for b in range(1, nb):
            vmin = min(vmin, w[b])
            vmax = max(vmax, w[b])
        if vmin < 0.0 or vmax > 1.0:  # NaN compares False: it survives, as in the reference
            mc = min(max(me, 0.0), 1.0)
            th_hi = (1.0 - mc) / (vmax - mc) if vmax > 1.0 else 1.0
            th_lo = mc / (mc - vmin) if vmin < 0.0 else 1.0
            tb = min(max(min(th_hi, th_lo), 0.0), 1.0)
            if not np.isfinite(tb):
                tb = 0.0
            for b in range(nb):
                mp = me * one[b]  # keep the mean: mass is conserved exactly
                w[b] = mp + tb * (w[b] - mp)
            changed = True
            count += 1
        if changed:
            for b in range(nb):
                U[e, b] = w[b]
    return count
