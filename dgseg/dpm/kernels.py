"""Numba kernels of the particle model: neighbour lists, contact forces, velocity-Verlet steps.

Layout (all float64, C order): ``x`` (N, 3) positions of all particles, flowing ones first
(indices ``0 .. nflow-1``) and fixed base particles after them; ``v``, ``w`` (N, 3) velocities and
angular velocities (zero for the base); ``f``, ``tq`` (nflow, 3) force and torque on the flowing
particles; ``rad`` (N,) radii; ``sp`` (N,) species index (0 = fixed base/wall, 1, 2).

The neighbour list is a half Verlet list in CSR form (``nb_start``, ``nb_j``): for flowing particle
``i`` all ``j > i`` (flowing or base) whose surfaces are closer than ``skin``; it is rebuilt from a
linked-cell grid when some particle has moved more than ``skin / 2`` since the last build. Each list
entry carries the tangential spring of that pair (``nb_hist``), carried over on rebuilds.

Work is split into ``nth`` chunks (``prange`` over chunks); every chunk accumulates forces in its
own slab of ``fbuf``/``tbuf`` so there are no races and the result does not depend on timing (the
reduction order is fixed), and the same code runs serially with one chunk.
"""

from __future__ import annotations

import os

# Every step crosses two parallel regions. With OpenMP's default spin-waiting, a second thread
# on a core shared with other jobs costs a scheduler time slice per region (measured here: 2
# threads 35-600x slower than 1 under load 5 on 2 cores); passive waiting cut that to 4x. Set
# before the OpenMP runtime starts; a value chosen by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

OK = 0
NEED_CAPACITY = 1
OVERLAP = 2
NONFINITE = 3
ESCAPED = 4

# more cells than this means the particle extent in z is absurd for the number of particles
MIN_CELL_LIMIT = 1_000_000


@njit(cache=True)
def rebuild(
    x,
    rad,
    nflow,
    Lx,
    Ly,
    csize,
    skin,
    nb_start,
    nb_j,
    nb_hist,
    tmp_start,
    tmp_j,
    tmp_hist,
    xref,
    chunk_f,
):
    """Rebuild the half Verlet list with linked cells and carry tangential springs over.

    Returns the number of pairs (> capacity: nothing changed, enlarge and call again) or -1 when
    the cell grid would be absurdly large (a particle escaped upwards).
    """
    n_all = x.shape[0]
    zlo = x[0, 2]
    zhi = x[0, 2]
    for p in range(n_all):
        z = x[p, 2]
        if z < zlo:
            zlo = z
        if z > zhi:
            zhi = z
    ncx = max(1, int(Lx / csize))
    ncy = max(1, int(Ly / csize))
    ncz = int((zhi - zlo) / csize) + 1
    if ncz * ncx * ncy > max(MIN_CELL_LIMIT, 64 * n_all):
        return -1
    wx = Lx / ncx
    wy = Ly / ncy
    ncell = ncx * ncy * ncz
    cstart = np.zeros(ncell + 1, dtype=np.int64)
    pcell = np.empty(n_all, dtype=np.int64)
    for p in range(n_all):
        cx = min(max(int(x[p, 0] / wx), 0), ncx - 1)
        cy = min(max(int(x[p, 1] / wy), 0), ncy - 1)
        cz = min(int((x[p, 2] - zlo) / csize), ncz - 1)
        c = (cz * ncy + cy) * ncx + cx
        pcell[p] = c
        cstart[c + 1] += 1
    for c in range(ncell):
        cstart[c + 1] += cstart[c]
    cursor = cstart[:-1].copy()
    clist = np.empty(n_all, dtype=np.int64)
    for p in range(n_all):
        c = pcell[p]
        clist[cursor[c]] = p
        cursor[c] += 1
    # distinct neighbour-cell offsets per periodic direction (fewer than 3 cells: no repeats)
    offx = np.array([-1, 0, 1]) if ncx >= 3 else (np.array([0, 1]) if ncx == 2 else np.array([0]))
    offy = np.array([-1, 0, 1]) if ncy >= 3 else (np.array([0, 1]) if ncy == 2 else np.array([0]))
    hLx = 0.5 * Lx
    hLy = 0.5 * Ly
    cap = tmp_j.shape[0]
    n = 0
    for i in range(nflow):
        tmp_start[i] = n
        c = pcell[i]
        cx = c % ncx
        cy = (c // ncx) % ncy
        cz = c // (ncx * ncy)
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = rad[i] + skin
        for oz in range(-1, 2):
            ccz = cz + oz
            if ccz < 0 or ccz >= ncz:
                continue
            for ay in range(offy.shape[0]):
                ccy = (cy + offy[ay]) % ncy
                for ax in range(offx.shape[0]):
                    ccx = (cx + offx[ax]) % ncx
                    cc = (ccz * ncy + ccy) * ncx + ccx
                    for q in range(cstart[cc], cstart[cc + 1]):
                        j = clist[q]
                        if j <= i:
                            continue
                        dx = xi0 - x[j, 0]
                        if dx > hLx:
                            dx -= Lx
                        elif dx < -hLx:
                            dx += Lx
                        dy = xi1 - x[j, 1]
                        if dy > hLy:
                            dy -= Ly
                        elif dy < -hLy:
                            dy += Ly
                        dz = xi2 - x[j, 2]
                        rc = ri + rad[j]
                        if dx * dx + dy * dy + dz * dz < rc * rc:
                            if n < cap:
                                tmp_j[n] = j
                                tmp_hist[n, 0] = 0.0
                                tmp_hist[n, 1] = 0.0
                                tmp_hist[n, 2] = 0.0
                                for kk in range(nb_start[i], nb_start[i + 1]):
                                    if nb_j[kk] == j:
                                        tmp_hist[n, 0] = nb_hist[kk, 0]
                                        tmp_hist[n, 1] = nb_hist[kk, 1]
                                        tmp_hist[n, 2] = nb_hist[kk, 2]
                                        break
                            n += 1
    tmp_start[nflow] = n
    if n > cap:
        return n
    for i in range(nflow + 1):
        nb_start[i] = tmp_start[i]
    for k in range(n):
        nb_j[k] = tmp_j[k]
        nb_hist[k, 0] = tmp_hist[k, 0]
        nb_hist[k, 1] = tmp_hist[k, 1]
        nb_hist[k, 2] = tmp_hist[k, 2]
    for i in range(nflow):
        xref[i, 0] = x[i, 0]
        xref[i, 1] = x[i, 1]
        xref[i, 2] = x[i, 2]
    # balance force chunks by pair count (plus one per particle for the wall and bookkeeping)
    nth = chunk_f.shape[0] - 1
    chunk_f[0] = 0
    chunk_f[nth] = nflow
    i = 0
    for c in range(1, nth):
        target = c * (n + nflow) / nth
        while i < nflow and nb_start[i] + i < target:
            i += 1
        chunk_f[c] = i
    return n


@njit(inline="always")
def _kick(i, v, w, fx, fy, fz, tx, ty, tz, a, b):
    """v += a f, w += b tau for particle i."""
    v[i, 0] += a * fx
    v[i, 1] += a * fy
    v[i, 2] += a * fz
    w[i, 0] += b * tx
    w[i, 1] += b * ty
    w[i, 2] += b * tz


@njit(inline="always")
def _drift(i, x, v, xref, Lx, Ly, dt):
    """x += dt v, wrapped into the periodic box; returns the squared (minimum-image)
    displacement since the last list build."""
    x0 = x[i, 0] + dt * v[i, 0]
    x1 = x[i, 1] + dt * v[i, 1]
    x2 = x[i, 2] + dt * v[i, 2]
    if x0 >= Lx or x0 < 0.0:
        x0 -= Lx * np.floor(x0 / Lx)
    if x1 >= Ly or x1 < 0.0:
        x1 -= Ly * np.floor(x1 / Ly)
    x[i, 0] = x0
    x[i, 1] = x1
    x[i, 2] = x2
    dx = x0 - xref[i, 0]
    if dx > 0.5 * Lx:
        dx -= Lx
    elif dx < -0.5 * Lx:
        dx += Lx
    dy = x1 - xref[i, 1]
    if dy > 0.5 * Ly:
        dy -= Ly
    elif dy < -0.5 * Ly:
        dy += Ly
    dz = x2 - xref[i, 2]
    return dx * dx + dy * dy + dz * dz


@njit(inline="always")
def _gather(i, f, tq, fbuf, tbuf, m, g):
    """Gravity plus the chunk slabs into f[i], tq[i]; the slabs are cleared."""
    fx = m * g[0]
    fy = m * g[1]
    fz = m * g[2]
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for cc in range(fbuf.shape[0]):
        fx += fbuf[cc, i, 0]
        fy += fbuf[cc, i, 1]
        fz += fbuf[cc, i, 2]
        tx += tbuf[cc, i, 0]
        ty += tbuf[cc, i, 1]
        tz += tbuf[cc, i, 2]
        fbuf[cc, i, 0] = 0.0
        fbuf[cc, i, 1] = 0.0
        fbuf[cc, i, 2] = 0.0
        tbuf[cc, i, 0] = 0.0
        tbuf[cc, i, 1] = 0.0
        tbuf[cc, i, 2] = 0.0
    f[i, 0] = fx
    f[i, 1] = fy
    f[i, 2] = fz
    tq[i, 0] = tx
    tq[i, 1] = ty
    tq[i, 2] = tz
    return fx, fy, fz, tx, ty, tz


@njit(parallel=True, cache=True)
def kick_drift(x, v, w, f, tq, invm, invI, xref, Lx, Ly, dt, pc, cmax, cwho):
    """First half kick and drift; per chunk the largest squared displacement since the last
    list build (``cmax``) and a particle with a non-finite position (``cwho``, -1 if none)."""
    hdt = 0.5 * dt
    for c in prange(pc.shape[0] - 1):
        dm = 0.0
        bad = -1
        for i in range(pc[c], pc[c + 1]):
            _kick(
                i,
                v,
                w,
                f[i, 0],
                f[i, 1],
                f[i, 2],
                tq[i, 0],
                tq[i, 1],
                tq[i, 2],
                hdt * invm[i],
                hdt * invI[i],
            )
            d2 = _drift(i, x, v, xref, Lx, Ly, dt)
            if not d2 < 1e200:
                bad = i
            elif d2 > dm:
                dm = d2
        cmax[c] = dm
        cwho[c] = bad


@njit(parallel=True, cache=True)
def forces(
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
    """Contact forces and torques into the per-chunk slabs ``fbuf``/``tbuf`` (added to them), and
    the tangential springs advanced by one step. ``cmax``/``cwho``: largest overlap relative to
    the smaller diameter of the pair, and the flowing particle concerned."""
    hLx = 0.5 * Lx
    hLy = 0.5 * Ly
    for c in prange(chunk_f.shape[0] - 1):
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
                dx = xi0 - x[j, 0]
                if dx > hLx:
                    dx -= Lx
                elif dx < -hLx:
                    dx += Lx
                dy = xi1 - x[j, 1]
                if dy > hLy:
                    dy -= Ly
                elif dy < -hLy:
                    dy += Ly
                dz = xi2 - x[j, 2]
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


@njit(parallel=True, cache=True)
def reduce_kick(f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, hdt):
    """Sum the chunk slabs (and gravity) into ``f``/``tq``, clear the slabs, second half kick
    (``hdt = 0`` only gathers the forces)."""
    for c in prange(pc.shape[0] - 1):
        for i in range(pc[c], pc[c + 1]):
            fx, fy, fz, tx, ty, tz = _gather(i, f, tq, fbuf, tbuf, mass[i], g)
            _kick(i, v, w, fx, fy, fz, tx, ty, tz, hdt * invm[i], hdt * invI[i])


@njit(parallel=True, cache=True)
def reduce_kick_drift(
    f, tq, fbuf, tbuf, x, v, w, mass, invm, invI, g, xref, Lx, Ly, dt, pc, cmax, cwho
):
    """``reduce_kick`` of one step fused with ``kick_drift`` of the next: both half kicks use
    the same force, so this is one kick of dt and a drift (leapfrog), in one parallel region."""
    for c in prange(pc.shape[0] - 1):
        dm = 0.0
        bad = -1
        for i in range(pc[c], pc[c + 1]):
            fx, fy, fz, tx, ty, tz = _gather(i, f, tq, fbuf, tbuf, mass[i], g)
            _kick(i, v, w, fx, fy, fz, tx, ty, tz, dt * invm[i], dt * invI[i])
            d2 = _drift(i, x, v, xref, Lx, Ly, dt)
            if not d2 < 1e200:
                bad = i
            elif d2 > dm:
                dm = d2
        cmax[c] = dm
        cwho[c] = bad


@njit(cache=True)
def advance(
    nsteps,
    dt,
    x,
    v,
    w,
    f,
    tq,
    fbuf,
    tbuf,
    rad,
    sp,
    mass,
    invm,
    invI,
    nflow,
    g,
    Lx,
    Ly,
    zwall,
    KN,
    GN,
    KT,
    GT,
    mu,
    skin,
    csize,
    nb_start,
    nb_j,
    nb_hist,
    tmp_start,
    tmp_j,
    tmp_hist,
    hw,
    xref,
    chunk_f,
    pc,
    cmax,
    cwho,
    ov_limit,
):
    """Up to ``nsteps`` velocity-Verlet steps, two parallel regions per step (forces; force
    reduction with the kick and drift of the next step). Returns ``(status, steps_done, particle,
    max_rel_overlap, rebuilds)``; on ``NEED_CAPACITY`` the step ``steps_done`` has been drifted
    but its forces are not computed yet (see ``Simulation.advance``)."""
    skin2 = (0.5 * skin) ** 2
    rebuilds = 0
    ovmax = 0.0
    nb = cmax.shape[0]
    if nsteps <= 0:
        return OK, 0, -1, ovmax, rebuilds
    kick_drift(x, v, w, f, tq, invm, invI, xref, Lx, Ly, dt, pc, cmax, cwho)
    for step in range(nsteps):
        # here the positions of this step are drifted; cmax/cwho hold the displacement check
        dm = 0.0
        for c in range(nb):
            if cwho[c] >= 0:
                return NONFINITE, step, cwho[c], ovmax, rebuilds
            if cmax[c] > dm:
                dm = cmax[c]
        if dm > skin2:
            n = rebuild(
                x,
                rad,
                nflow,
                Lx,
                Ly,
                csize,
                skin,
                nb_start,
                nb_j,
                nb_hist,
                tmp_start,
                tmp_j,
                tmp_hist,
                xref,
                chunk_f,
            )
            if n < 0:
                return ESCAPED, step, -1, ovmax, rebuilds
            if n > nb_j.shape[0]:
                return NEED_CAPACITY, step, n, ovmax, rebuilds
            rebuilds += 1
        forces(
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
        )
        worst = -1
        for c in range(nb):
            if cmax[c] > ovmax:
                ovmax = cmax[c]
                worst = cwho[c]
        if ovmax > ov_limit:
            reduce_kick(f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, 0.5 * dt)
            return OVERLAP, step + 1, worst, ovmax, rebuilds
        if step == nsteps - 1:
            reduce_kick(f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, 0.5 * dt)
        else:
            reduce_kick_drift(
                f, tq, fbuf, tbuf, x, v, w, mass, invm, invI, g, xref, Lx, Ly, dt, pc, cmax, cwho
            )
    return OK, nsteps, -1, ovmax, rebuilds
