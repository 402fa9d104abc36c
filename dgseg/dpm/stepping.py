"""Velocity-Verlet time loop of the particle model: kicks, drifts, the force reduction and the
steps on one thread or on a team of threads.

The time loop ``steps`` is written once: ``advance`` runs it on one thread doing every chunk in
turn, ``advance_team`` on a team of one thread per chunk that stays inside one parallel region
for all the steps and meets at spin barriers (``sync.py``), because launching a numba parallel
region costs about as much as a whole step of a 2000-particle chute on two cores. Forces come
from ``contacts.py``, list rebuilds from ``neighbours.py`` (which also describes the arrays).
"""

from __future__ import annotations

import os

# With OpenMP's default spin-waiting, an idle OpenMP thread keeps spinning after each parallel
# region and, on a core shared with other jobs, steals a time slice from the thread doing the
# work (measured here when a step still had two parallel regions: 2 threads 35-600x slower than 1
# under load 5 on 2 cores; passive waiting cut that to 4x). The team waits at its own barriers,
# which yield the core (sync.py). Set before the OpenMP runtime starts; a value chosen by the
# user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from .contacts import forces_chunk  # noqa: E402
from .neighbours import _separation, rebuild, rebuild_part  # noqa: E402
from .sync import barrier, team_start  # noqa: E402

OK = 0
NEED_CAPACITY = 1
OVERLAP = 2
NONFINITE = 3
ESCAPED = 4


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
    dx, dy, dz = _separation(x0, x1, x2, xref, i, Lx, Ly)
    return dx * dx + dy * dy + dz * dz


@njit(inline="always")
def _watch(d2, i, dm, bad):
    """Running largest squared displacement ``dm``, and ``bad``: a particle whose displacement
    is not finite (NaN compares false, so it cannot hide in the maximum)."""
    if not d2 < 1e200:
        return dm, i
    return (d2 if d2 > dm else dm), bad


@njit(inline="always")
def _gather(i, nslab, f, tq, fbuf, tbuf, m, g):
    """Gravity plus the first ``nslab`` chunk slabs into f[i], tq[i]; those are cleared."""
    fx = m * g[0]
    fy = m * g[1]
    fz = m * g[2]
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for cc in range(nslab):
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


@njit(cache=True)
def kick_drift_chunk(c, x, v, w, f, tq, invm, invI, xref, Lx, Ly, dt, pc, dmax, dwho):
    """First half kick and drift of chunk ``c`` (particles ``pc[c] .. pc[c+1]-1``); the largest
    squared displacement since the last list build into ``dmax[c]`` and a particle with a
    non-finite position into ``dwho[c]`` (-1 if none)."""
    hdt = 0.5 * dt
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
        dm, bad = _watch(_drift(i, x, v, xref, Lx, Ly, dt), i, dm, bad)
    dmax[c] = dm
    dwho[c] = bad


@njit(inline="always")
def _slabs(i, nslab, chunk_f):
    """How many chunk slabs can hold forces on particle ``i`` (``nslab``: the answer for
    ``i - 1``): a chunk's list rows only reach particles ``j > i`` of its own rows, so the slab
    of chunk ``cc`` is zero below ``chunk_f[cc]``, and gathering it there is wasted traffic."""
    while nslab < chunk_f.shape[0] - 1 and chunk_f[nslab] <= i:
        nslab += 1
    return nslab


@njit(cache=True)
def reduce_kick_chunk(c, f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, chunk_f, hdt):
    """Sum the chunk slabs (and gravity) into ``f``/``tq`` for the particles of chunk ``c`` of
    ``pc``, clear the slabs there, second half kick (``hdt = 0`` only gathers the forces)."""
    ns = 0
    for i in range(pc[c], pc[c + 1]):
        ns = _slabs(i, ns, chunk_f)
        fx, fy, fz, tx, ty, tz = _gather(i, ns, f, tq, fbuf, tbuf, mass[i], g)
        _kick(i, v, w, fx, fy, fz, tx, ty, tz, hdt * invm[i], hdt * invI[i])


@njit(cache=True)
def reduce_kick_drift_chunk(
    c, f, tq, fbuf, tbuf, x, v, w, mass, invm, invI, g, xref, Lx, Ly, dt, pc, chunk_f, dmax, dwho
):
    """``reduce_kick_chunk`` of one step fused with ``kick_drift_chunk`` of the next: both half
    kicks use the same force, so this is one kick of dt and a drift (leapfrog)."""
    dm = 0.0
    bad = -1
    ns = 0
    for i in range(pc[c], pc[c + 1]):
        ns = _slabs(i, ns, chunk_f)
        fx, fy, fz, tx, ty, tz = _gather(i, ns, f, tq, fbuf, tbuf, mass[i], g)
        _kick(i, v, w, fx, fy, fz, tx, ty, tz, dt * invm[i], dt * invI[i])
        dm, bad = _watch(_drift(i, x, v, xref, Lx, Ly, dt), i, dm, bad)
    dmax[c] = dm
    dwho[c] = bad


@njit(cache=True)
def forces_all(
    x, v, w, rad, sp, nflow, Lx, Ly, zwall, KN, GN, KT, GT, mu, dt, nb_start, nb_j, nb_hist, hw,
    fbuf, tbuf, chunk_f, cmax, cwho, f, tq, mass, invm, invI, g, pc, hdt,
):  # fmt: skip
    """Forces of every chunk, then their reduction and a half kick ``hdt`` (set-up and list
    enlargement; the time loop is ``steps``)."""
    for c in range(chunk_f.shape[0] - 1):
        forces_chunk(
            c, x, v, w, rad, sp, nflow, Lx, Ly, zwall, KN, GN, KT, GT, mu, dt, nb_start, nb_j,
            nb_hist, hw, fbuf, tbuf, chunk_f, cmax, cwho,
        )  # fmt: skip
    for c in range(pc.shape[0] - 1):
        reduce_kick_chunk(c, f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, chunk_f, hdt)


@njit(cache=True)
def steps(
    t, team, nsteps, dt, x, v, w, f, tq, fbuf, tbuf, rad, sp, mass, invm, invI, nflow, g, Lx,
    Ly, zwall, KN, GN, KT, GT, mu, skin, csize, nb_start, nb_j, nb_hist, tmp_start, tmp_j,
    tmp_hist, hw, ident, sort, xref, chunk_f, pc, cmax, cwho, ov_limit, sync, istate, fstate,
):  # fmt: skip
    """Up to ``nsteps`` velocity-Verlet steps: the time loop, run by thread ``t`` of a team
    (``team = True``: that thread does chunk ``t`` of every phase and meets the others at a
    barrier between phases) or by one thread doing every chunk (``team = False``).

    Per step: displacement check (and, by thread 0, a list rebuild), contact forces, then the
    force reduction fused with the two half kicks around the step boundary and the next drift.
    Both ways give the same numbers bit for bit for the same number of chunks. Every thread
    takes the same decisions from the same shared data after a barrier, so all leave the loop
    together. ``cmax``/``cwho`` row 0 is the displacement check, row 1 the overlap check (two
    rows, so no thread overwrites what another is still reading); ``cwho`` row 2 holds the
    team's pair counts during a list rebuild (``rebuild_part``). Thread 0 writes
    ``istate = (status, steps_done, particle, rebuilds)`` and ``fstate[0]`` the largest relative
    overlap; on ``NEED_CAPACITY`` step ``steps_done`` has been drifted but its forces are not
    computed yet (see ``Simulation.advance``).
    """
    nch = chunk_f.shape[0] - 1
    nth = nch if team else 1
    lo = t if team else 0
    hi = t + 1 if team else nch
    dmax = cmax[0]
    dwho = cwho[0]
    ovc = cmax[1]
    ovwho = cwho[1]
    skin2 = (0.5 * skin) ** 2
    rebuilds = 0
    ovmax = 0.0
    status = OK
    done = nsteps
    who = -1
    if nsteps > 0:
        for c in range(lo, hi):
            kick_drift_chunk(c, x, v, w, f, tq, invm, invI, xref, Lx, Ly, dt, pc, dmax, dwho)
        barrier(sync, nth)
    for step in range(nsteps):
        # here the positions of this step are drifted; dmax/dwho hold the displacement check
        dm = 0.0
        for c in range(nch):
            if dwho[c] >= 0 and who < 0:
                who = dwho[c]
            if dmax[c] > dm:
                dm = dmax[c]
        if who >= 0:
            status, done = NONFINITE, step
            break
        if dm > skin2:
            if team:
                n = rebuild_part(
                    t, nth, sync, cwho[2], x, v, w, f, tq, rad, sp, mass, invm, invI, hw, ident,
                    nflow, Lx, Ly, csize, skin, sort, nb_start, nb_j, nb_hist, xref, chunk_f, pc,
                )  # fmt: skip
            else:
                n = rebuild(
                    x, v, w, f, tq, rad, sp, mass, invm, invI, hw, ident, nflow, Lx, Ly, csize,
                    skin, sort, nb_start, nb_j, nb_hist, tmp_start, tmp_j, tmp_hist, xref,
                    chunk_f, pc,
                )  # fmt: skip
            if n < 0:
                status, done = ESCAPED, step
                break
            if n > nb_j.shape[0]:
                status, done, who = NEED_CAPACITY, step, n
                break
            rebuilds += 1
        for c in range(lo, hi):
            forces_chunk(
                c, x, v, w, rad, sp, nflow, Lx, Ly, zwall, KN, GN, KT, GT, mu, dt, nb_start,
                nb_j, nb_hist, hw, fbuf, tbuf, chunk_f, ovc, ovwho,
            )  # fmt: skip
        barrier(sync, nth)
        for c in range(nch):
            if ovc[c] > ovmax:
                ovmax = ovc[c]
                who = ovwho[c]
        if ovmax > ov_limit or step == nsteps - 1:
            for c in range(lo, hi):
                reduce_kick_chunk(
                    c, f, tq, fbuf, tbuf, v, w, mass, invm, invI, g, pc, chunk_f, 0.5 * dt
                )
            if ovmax > ov_limit:
                status, done = OVERLAP, step + 1
                break
            who = -1
        else:
            who = -1
            for c in range(lo, hi):
                reduce_kick_drift_chunk(
                    c, f, tq, fbuf, tbuf, x, v, w, mass, invm, invI, g, xref, Lx, Ly, dt, pc,
                    chunk_f, dmax, dwho,
                )  # fmt: skip
            barrier(sync, nth)
    if t == 0:
        istate[0] = status
        istate[1] = done
        istate[2] = who
        istate[3] = rebuilds
        fstate[0] = ovmax


@njit(cache=True)
def advance(
    nsteps, dt, x, v, w, f, tq, fbuf, tbuf, rad, sp, mass, invm, invI, nflow, g, Lx, Ly, zwall,
    KN, GN, KT, GT, mu, skin, csize, nb_start, nb_j, nb_hist, tmp_start, tmp_j, tmp_hist, hw,
    ident, sort, xref, chunk_f, pc, cmax, cwho, ov_limit, sync, istate, fstate,
):  # fmt: skip
    """``steps`` on this thread, every chunk in turn (one thread, or a team that could not
    start)."""
    steps(
        0, False, nsteps, dt, x, v, w, f, tq, fbuf, tbuf, rad, sp, mass, invm, invI, nflow, g, Lx,
        Ly, zwall, KN, GN, KT, GT, mu, skin, csize, nb_start, nb_j, nb_hist, tmp_start, tmp_j,
        tmp_hist, hw, ident, sort, xref, chunk_f, pc, cmax, cwho, ov_limit, sync, istate, fstate,
    )  # fmt: skip


@njit(parallel=True, cache=True)
def advance_team(
    nsteps, dt, x, v, w, f, tq, fbuf, tbuf, rad, sp, mass, invm, invI, nflow, g, Lx, Ly, zwall,
    KN, GN, KT, GT, mu, skin, csize, nb_start, nb_j, nb_hist, tmp_start, tmp_j, tmp_hist, hw,
    ident, sort, xref, chunk_f, pc, cmax, cwho, ov_limit, sync, istate, fstate,
):  # fmt: skip
    """``steps`` on a team of one thread per chunk inside a single parallel region, so that
    a step costs two barriers (about 0.2 microseconds each on an idle machine) instead of two
    parallel-region launches (tens of microseconds in numba, which is what a step of 2000
    particles takes on two cores). ``sync`` must be zero on entry; ``sync[PRESENT] >=
    ABORTED`` on return means the threads did not all start and nothing was done."""
    nth = chunk_f.shape[0] - 1
    for t in prange(nth):
        if team_start(sync, nth):
            steps(
                t, True, nsteps, dt, x, v, w, f, tq, fbuf, tbuf, rad, sp, mass, invm, invI,
                nflow, g, Lx, Ly, zwall, KN, GN, KT, GT, mu, skin, csize, nb_start, nb_j,
                nb_hist, tmp_start, tmp_j, tmp_hist, hw, ident, sort, xref, chunk_f, pc, cmax, cwho,
                ov_limit, sync, istate, fstate,
            )  # fmt: skip
