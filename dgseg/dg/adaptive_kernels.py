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


#: elements per block of the element passes of :func:`rhs_section_tree` (transposed to
#: (nb, block), so that the innermost loops run over the elements of a block and vectorise)
BLOCK = 64

# the sizes of the degree (basis functions, volume points, face points): bound per p by
# :func:`section_tree_kernel` as compile-time constants, so that their loops unroll
NB, NQ, NF = 4, 9, 3


def rhs_section_tree(
    U, out, R, tr, G, Vq, DXM, DZM, wu, wS, use_z, T, TM, Tw, TMw, inv_measure,
    xl, xh, apw, amw, zl, zh, bz, wz,
    hl, hh, hcode_lo, hcode_hi, hslot_lo, hslot_hi, haxis, hap, ham, hb, hw,
    west, ap_w, am_w, g_w, kind_w, east, ap_e, am_e, g_e, kind_e,
    params, ext, Fext,
):  # fmt: skip
    """dU/dt into ``out`` (elements, nb); returns the inflow rate (x = 0 in minus x = L out).

    Five passes (module docstring).  1: per element (blocks of ``BLOCK``) the volume term into
    ``R`` (nb, n), the traces on the four whole sides into ``tr`` (4 nf, n) and ``G`` (the flux
    times weight each whole side lifts, (4 nf, n)) set to 0.  2: the conforming x-faces
    (upwind) and z-faces (Godunov) from ``tr`` into ``G``.  3: the hanging faces, the traces
    from ``U`` with the rows ``hcode_*`` of ``T`` (the half of the coarse side, the whole side
    of the fine one), the coarse side lifted into ``R`` directly with the rows of ``TM``, the
    fine side into ``G`` at row ``hslot_*`` (-1 for the coarse side).  4: the boundary faces
    x = 0 and x = L into ``G``.  5: per element ``R`` plus ``G`` lifted by ``TMw``, times the
    inverse area.  ``DXM``, ``DZM``, ``TM``, ``TMw`` carry the inverse mass matrix
    (``D Minv``, ``T Minv``); ``ap*``, ``am*`` are ``max(u, 0)`` and ``min(u, 0)`` times the
    face weight, ``bz``, ``hb`` are ``-S`` at the z-faces, ``wu``, ``wS`` are (nq, n).
    Every face's flux times weight enters both sides with opposite signs: mass is conserved.
    """
    n = U.shape[0]
    Ut = np.empty((NB, BLOCK))
    acc = np.empty((NB, BLOCK))
    ph = np.empty(BLOCK)
    gx = np.empty(BLOCK)
    gz = np.empty(BLOCK)
    for e0 in range(0, n, BLOCK):
        m = min(BLOCK, n - e0)
        for i in range(m):
            for b in range(NB):
                Ut[b, i] = U[e0 + i, b]
        for b in range(NB):
            for i in range(m):
                acc[b, i] = 0.0
        for q in range(NQ):
            for i in range(m):
                s = 0.0
                for b in range(NB):
                    s += Vq[q, b] * Ut[b, i]
                ph[i] = s
            if use_z:
                for i in range(m):
                    gx[i] = wu[q, e0 + i] * ph[i]
                    gz[i] = wS[q, e0 + i] * _F(ph[i], params)
                for b in range(NB):
                    dx = DXM[q, b]
                    dz = DZM[q, b]
                    for i in range(m):
                        acc[b, i] += gx[i] * dx + gz[i] * dz
            else:
                for i in range(m):
                    gx[i] = wu[q, e0 + i] * ph[i]
                for b in range(NB):
                    dx = DXM[q, b]
                    for i in range(m):
                        acc[b, i] += gx[i] * dx
        for b in range(NB):
            for i in range(m):
                R[b, e0 + i] = acc[b, i]
        for j in range(4 * NF):
            for i in range(m):
                s = 0.0
                for b in range(NB):
                    s += Tw[j, b] * Ut[b, i]
                tr[j, e0 + i] = s
                G[j, e0 + i] = 0.0
    W, E, S, N = 0, NF, 2 * NF, 3 * NF  # the rows of the whole sides in tr and G
    for f in range(xl.shape[0]):  # conforming x-faces
        a = xl[f]
        c = xh[f]
        for k in range(NF):
            F = apw[f, k] * tr[E + k, a] + amw[f, k] * tr[W + k, c]
            G[E + k, a] = -F
            G[W + k, c] = F
    if use_z:
        for f in range(zl.shape[0]):  # conforming z-faces
            a = zl[f]
            c = zh[f]
            bb = bz[f]
            for k in range(NF):
                F = _godunov_z_sel(tr[N + k, a], tr[S + k, c], bb, params, ext, Fext) * wz[f, k]
                G[N + k, a] = -F
                G[S + k, c] = F
    for f in range(hl.shape[0]):  # hanging faces
        a = hl[f]
        c = hh[f]
        ca = hcode_lo[f] * NF
        cc = hcode_hi[f] * NF
        sa = hslot_lo[f]
        sc = hslot_hi[f]
        for k in range(NF):
            pa = 0.0
            pc = 0.0
            for b in range(NB):
                pa += T[ca + k, b] * U[a, b]
                pc += T[cc + k, b] * U[c, b]
            if haxis[f] == 0:
                F = hap[f, k] * pa + ham[f, k] * pc
            elif use_z:
                F = _godunov_z_sel(pa, pc, hb[f], params, ext, Fext) * hw[f, k]
            else:
                F = 0.0
            if sa >= 0:
                G[sa + k, a] = -F
            else:
                for b in range(NB):
                    R[b, a] -= F * TM[ca + k, b]
            if sc >= 0:
                G[sc + k, c] = F
            else:
                for b in range(NB):
                    R[b, c] += F * TM[cc + k, b]
    inflow = 0.0
    if kind_w != WALL:
        for i in range(west.shape[0]):
            e = west[i]
            for k in range(NF):
                inner = tr[W + k, e]
                outer = g_w[i, k] if kind_w == INFLOW else inner
                F = ap_w[i, k] * outer + am_w[i, k] * inner
                G[W + k, e] = F
                inflow += F
    if kind_e != WALL:
        for i in range(east.shape[0]):
            e = east[i]
            for k in range(NF):
                inner = tr[E + k, e]
                outer = g_e[i, k] if kind_e == INFLOW else inner
                F = ap_e[i, k] * inner + am_e[i, k] * outer
                G[E + k, e] = -F
                inflow -= F
    for e0 in range(0, n, BLOCK):
        m = min(BLOCK, n - e0)
        for b in range(NB):
            for i in range(m):
                acc[b, i] = R[b, e0 + i]
        for j in range(4 * NF):
            for b in range(NB):
                t = TMw[j, b]
                for i in range(m):
                    acc[b, i] += G[j, e0 + i] * t
        for i in range(m):
            s = inv_measure[e0 + i]
            for b in range(NB):
                out[e0 + i, b] = acc[b, i] * s
    return inflow


def rhs_section_tree_p0(
    U, out, acc, T0, L0, inv_measure, xl, xh, ax, bx, zl, zh, bz, wz, hl, hh, haxis, hax, hbx,
    hb, hw, west, ap_w, am_w, g_w, kind_w, east, ap_e, am_e, g_e, kind_e, use_z,
    params, ext, Fext,
):  # fmt: skip
    """:func:`rhs_section_tree` at p = 0 (Godunov's finite-volume scheme on the leaves): dU/dt
    into ``out`` (elements, 1); returns the inflow rate.

    With one constant basis function (value ``T0`` on every face point, ``L0 = T0 Minv`` its
    lifting) the volume term vanishes and both traces are the same at every point of a face, so
    a face's flux times weight is one value: at an x-face ``sum_k (max(u_k, 0) w_k) U_lo +
    sum_k (min(u_k, 0) w_k) U_hi`` (``ax``, ``bx``, summed once per mesh), at a z-face (``-S``
    is constant along it) one Godunov flux times ``sum_k w_k`` (``wz``).  Each enters the two
    elements with opposite signs (mass conserved to round-off); the same sums as the general
    kernel's per-point loop, in another order.  The inflow/outflow faces keep their points (the
    inflow data vary along them)."""
    n = U.shape[0]
    for e in range(n):
        acc[e] = 0.0
    for f in range(xl.shape[0]):  # conforming x-faces: upwind
        a = xl[f]
        c = xh[f]
        F = (ax[f] * U[a, 0] + bx[f] * U[c, 0]) * T0
        acc[a] -= F
        acc[c] += F
    if use_z:
        for f in range(zl.shape[0]):  # conforming z-faces: Godunov
            a = zl[f]
            c = zh[f]
            F = _godunov_z_sel(T0 * U[a, 0], T0 * U[c, 0], bz[f], params, ext, Fext) * wz[f]
            acc[a] -= F
            acc[c] += F
    for f in range(hl.shape[0]):  # hanging faces (the half of a coarse side)
        a = hl[f]
        c = hh[f]
        if haxis[f] == 0:
            F = (hax[f] * U[a, 0] + hbx[f] * U[c, 0]) * T0
        elif use_z:
            F = _godunov_z_sel(T0 * U[a, 0], T0 * U[c, 0], hb[f], params, ext, Fext) * hw[f]
        else:
            F = 0.0
        acc[a] -= F
        acc[c] += F
    inflow = 0.0
    if kind_w != WALL:
        for i in range(west.shape[0]):
            e = west[i]
            inner = T0 * U[e, 0]
            for k in range(g_w.shape[1]):
                outer = g_w[i, k] if kind_w == INFLOW else inner
                F = ap_w[i, k] * outer + am_w[i, k] * inner
                acc[e] += F
                inflow += F
    if kind_e != WALL:
        for i in range(east.shape[0]):
            e = east[i]
            inner = T0 * U[e, 0]
            for k in range(g_e.shape[1]):
                outer = g_e[i, k] if kind_e == INFLOW else inner
                F = ap_e[i, k] * inner + am_e[i, k] * outer
                acc[e] -= F
                inflow -= F
    for e in range(n):
        out[e, 0] = acc[e] * L0 * inv_measure[e]
    return inflow


_COMPILED: dict[tuple, object] = {}


def section_tree_kernel(flux, nb: int, nq: int, nf: int):
    """:func:`rhs_section_tree` compiled for the flux law of ``flux`` and the sizes of one
    degree (``nb`` basis functions, ``nq`` volume points, ``nf`` face points; memoised);
    :func:`rhs_section_tree_p0` for ``nb = 1``."""
    formula = type(flux).formula
    nparams = len(flux.params)
    key = (formula, nparams, nb, nq, nf)
    if key not in _COMPILED:
        g = dict(K.__dict__)  # the law's F and Godunov flux, as kernels.FluxKernels binds them
        inline = {"fastmath": K._FM, "inline": "always"}
        g["_formula"] = numba.njit(**inline)(formula)
        g["_F"] = numba.njit(**inline)(K._copy(K._ADAPTERS[nparams], g, ""))
        g["_godunov_z_sel"] = numba.njit(**inline)(K._copy(K._godunov_z_sel, g, ""))
        mod = dict(globals())
        mod["_F"], mod["_godunov_z_sel"] = g["_F"], g["_godunov_z_sel"]
        mod["NB"], mod["NQ"], mod["NF"] = nb, nq, nf
        tag = f"__{type(flux).__name__}_{K._digest(formula.__code__)[:12]}_{nb}_{nq}_{nf}"
        template = rhs_section_tree_p0 if nb == 1 else rhs_section_tree
        _COMPILED[key] = numba.njit(cache=True, fastmath=K._FM)(K._copy(template, mod, tag))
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
