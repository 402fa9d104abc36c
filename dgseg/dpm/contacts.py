"""Contact forces of the particle model: the linear spring-dashpot with Coulomb friction for
every pair of a chunk's neighbour-list rows (``forces_chunk``).

Work is split into ``nth`` chunks; every chunk accumulates forces in its own slab of
``fbuf``/``tbuf`` so there are no races and the result does not depend on timing (the reduction
order is fixed, ``stepping.py``). Array layout: ``neighbours.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .neighbours import _separation


@njit(cache=True)
def forces_chunk(
    c,
    x,
    v,
    w,
    rad,
    sp,
    nflow,
    Lx,
    Ly,
    zwall,
    KN,
    GN,
    KT,
    GT,
    mu,
    dt,
    nb_start,
    nb_j,
    nb_hist,
    hw,
    fbuf,
    tbuf,
    chunk_f,
    cmax,
    cwho,
):
    """Contact forces and torques of the particles ``chunk_f[c] .. chunk_f[c+1]-1`` and their
    list rows into the slab ``fbuf[c]``/``tbuf[c]`` (added to it), and their tangential springs
    advanced by one step. ``cmax[c]``/``cwho[c]``: largest overlap relative to the smaller
    diameter of the pair, and the flowing particle concerned."""
    ovm = 0.0
    ovw = -1
    for i in range(chunk_f[c], chunk_f[c + 1]):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2]
        wi0 = w[i, 0]
        wi1 = w[i, 1]
        wi2 = w[i, 2]
        ri = rad[i]
        si = sp[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for kk in range(nb_start[i], nb_start[i + 1]):
            j = nb_j[kk]
            dx, dy, dz = _separation(xi0, xi1, xi2, x, j, Lx, Ly)
            rj = rad[j]
            rs = ri + rj
            d2 = dx * dx + dy * dy + dz * dz
            if d2 >= rs * rs:
                nb_hist[kk, 0] = 0.0
                nb_hist[kk, 1] = 0.0
                nb_hist[kk, 2] = 0.0
                continue
            d = np.sqrt(d2)
            inv = 1.0 / d
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            delta = rs - d
            ai = ri - 0.5 * delta
            aj = rj - 0.5 * delta
            # relative velocity of the contact point (i relative to j)
            sx = ai * wi0 + aj * w[j, 0]
            sy = ai * wi1 + aj * w[j, 1]
            sz = ai * wi2 + aj * w[j, 2]
            vrx = vi0 - v[j, 0] - (sy * nz - sz * ny)
            vry = vi1 - v[j, 1] - (sz * nx - sx * nz)
            vrz = vi2 - v[j, 2] - (sx * ny - sy * nx)
            vn = vrx * nx + vry * ny + vrz * nz
            vtx = vrx - vn * nx
            vty = vry - vn * ny
            vtz = vrz - vn * nz
            sj = sp[j]
            fn = KN[si, sj] * delta - GN[si, sj] * vn
            # tangential spring: keep it in the tangent plane, Coulomb limit, reset on slip
            hx = nb_hist[kk, 0]
            hy = nb_hist[kk, 1]
            hz = nb_hist[kk, 2]
            hn = hx * nx + hy * ny + hz * nz
            hx -= hn * nx
            hy -= hn * ny
            hz -= hn * nz
            kt = KT[si, sj]
            gt = GT[si, sj]
            ftx = -kt * hx - gt * vtx
            fty = -kt * hy - gt * vty
            ftz = -kt * hz - gt * vtz
            ft2 = ftx * ftx + fty * fty + ftz * ftz
            lim = mu * abs(fn)
            if ft2 > lim * lim:
                sc = lim / np.sqrt(ft2)
                ftx *= sc
                fty *= sc
                ftz *= sc
                hx = -(ftx + gt * vtx) / kt
                hy = -(fty + gt * vty) / kt
                hz = -(ftz + gt * vtz) / kt
            else:
                hx += vtx * dt
                hy += vty * dt
                hz += vtz * dt
            nb_hist[kk, 0] = hx
            nb_hist[kk, 1] = hy
            nb_hist[kk, 2] = hz
            Fx = fn * nx + ftx
            Fy = fn * ny + fty
            Fz = fn * nz + ftz
            # n x f_t; torque on i is -a_i n x f_t, on j it is -a_j n x f_t
            qx = ny * ftz - nz * fty
            qy = nz * ftx - nx * ftz
            qz = nx * fty - ny * ftx
            fx += Fx
            fy += Fy
            fz += Fz
            tx -= ai * qx
            ty -= ai * qy
            tz -= ai * qz
            if j < nflow:
                fbuf[c, j, 0] -= Fx
                fbuf[c, j, 1] -= Fy
                fbuf[c, j, 2] -= Fz
                tbuf[c, j, 0] -= aj * qx
                tbuf[c, j, 1] -= aj * qy
                tbuf[c, j, 2] -= aj * qz
            rel = delta / (2.0 * min(ri, rj))
            if rel > ovm:
                ovm = rel
                ovw = i
        # flat wall z = zwall with normal +z; contact point on the wall surface
        dzw = xi2 - zwall
        if dzw < ri:
            delta = ri - dzw
            a = dzw
            vrx = vi0 - a * wi1
            vry = vi1 + a * wi0
            vn = vi2
            fn = KN[si, 0] * delta - GN[si, 0] * vn
            kt = KT[si, 0]
            gt = GT[si, 0]
            hx = hw[i, 0]
            hy = hw[i, 1]
            ftx = -kt * hx - gt * vrx
            fty = -kt * hy - gt * vry
            ft2 = ftx * ftx + fty * fty
            lim = mu * abs(fn)
            if ft2 > lim * lim:
                sc = lim / np.sqrt(ft2)
                ftx *= sc
                fty *= sc
                hx = -(ftx + gt * vrx) / kt
                hy = -(fty + gt * vry) / kt
            else:
                hx += vrx * dt
                hy += vry * dt
            hw[i, 0] = hx
            hw[i, 1] = hy
            fx += ftx
            fy += fty
            fz += fn
            tx += a * fty
            ty -= a * ftx
            rel = delta / (2.0 * ri)
            if rel > ovm:
                ovm = rel
                ovw = i
        else:
            hw[i, 0] = 0.0
            hw[i, 1] = 0.0
        fbuf[c, i, 0] += fx
        fbuf[c, i, 1] += fy
        fbuf[c, i, 2] += fz
        tbuf[c, i, 0] += tx
        tbuf[c, i, 1] += ty
        tbuf[c, i, 2] += tz
    cmax[c] = ovm
    cwho[c] = ovw
