"""Numba kernels of the particle model: neighbour lists, contact forces, velocity-Verlet steps.

Layout (all float64, C order): ``x`` (N, 3) positions of all particles, flowing ones first
(indices ``0 .. nflow-1``) and fixed base particles after them; ``v``, ``w`` (N, 3) velocities and
angular velocities (zero for the base); ``f``, ``tq`` (nflow, 3) force and torque on the flowing
particles; ``rad`` (N,) radii; ``sp`` (N,) species index (0 = fixed base/wall, 1, 2).

The neighbour list is a half Verlet list in CSR form (``nb_start``, ``nb_j``): for flowing particle
``i`` all ``j > i`` (flowing or base) whose surfaces are closer than ``skin``; it is rebuilt from a
linked-cell grid when some particle has moved more than ``skin / 2`` since the last build. Each list
entry carries the tangential spring of that pair (``nb_hist``), carried over on rebuilds.

Work is split into ``nth`` chunks; every chunk accumulates forces in its own slab of
``fbuf``/``tbuf`` so there are no races and the result does not depend on timing (the reduction
order is fixed). The time loop ``steps`` is written once: ``advance`` runs it on one thread doing
every chunk in turn, ``advance_team`` on a team of one thread per chunk that stays inside one
parallel region for all the steps and meets at spin barriers (``sync.py``), because launching a
numba parallel region costs about as much as a whole step of a 2000-particle chute on two cores.
With ``sort`` the list rebuild renumbers the flowing particles in cell order, slab by slab along
x, so each chunk is a slab of the box and the threads share only the particles near two faces.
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

from .sync import barrier, team_start  # noqa: E402

OK = 0
NEED_CAPACITY = 1
OVERLAP = 2
NONFINITE = 3
ESCAPED = 4

# more cells than this means the particle extent in z is absurd for the number of particles
MIN_CELL_LIMIT = 1_000_000


@njit(inline="always")
def _separation(xi0, xi1, xi2, x, j, Lx, Ly):
    """``(xi - x[j])`` with the minimum image in the periodic x and y (the box is more than
    twice the interaction range long and wide, so one image is enough)."""
    dx = xi0 - x[j, 0]
    if dx > 0.5 * Lx:
        dx -= Lx
    elif dx < -0.5 * Lx:
        dx += Lx
    dy = xi1 - x[j, 1]
    if dy > 0.5 * Ly:
        dy -= Ly
    elif dy < -0.5 * Ly:
        dy += Ly
    return dx, dy, xi2 - x[j, 2]


@njit(cache=True)
def _cells(x, nflow, Lx, Ly, csize, sort):
    """Linked cells of all particles and the new numbering of the flowing ones.

    Returns ``(ok, ncx, ncy, ncz, zlo, pcell, cstart, clist, new_of, old_of)``: cell of each
    particle, CSR cell lists, and ``old_of[new]`` / ``new_of[old]`` (with ``sort`` a counting
    sort of the flowing particles by (cx, cz, cy); base particles keep their numbers; without,
    the identity). ``ok`` is False when the grid would be absurdly large (a particle escaped
    upwards). Deterministic, so every thread of a team computing it gets the same answer."""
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
    ok = ncz * ncx * ncy <= max(MIN_CELL_LIMIT, 64 * n_all)
    if not ok:
        ncz = 1
    wx = Lx / ncx
    wy = Ly / ncy
    ncell = ncx * ncy * ncz
    cstart = np.zeros(ncell + 1, dtype=np.int64)
    pcell = np.empty(n_all, dtype=np.int64)
    new_of = np.arange(n_all)
    old_of = np.arange(nflow)
    clist = np.empty(n_all, dtype=np.int64)
    if not ok:
        return ok, ncx, ncy, ncz, zlo, pcell, cstart, clist, new_of, old_of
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
    for p in range(n_all):
        c = pcell[p]
        clist[cursor[c]] = p
        cursor[c] += 1
    if sort:
        kstart = np.zeros(ncell + 1, dtype=np.int64)
        for p in range(nflow):
            c = pcell[p]
            key = ((c % ncx) * ncz + c // (ncx * ncy)) * ncy + (c // ncx) % ncy
            kstart[key + 1] += 1
        for k in range(ncell):
            kstart[k + 1] += kstart[k]
        for p in range(nflow):
            c = pcell[p]
            key = ((c % ncx) * ncz + c // (ncx * ncy)) * ncy + (c // ncx) % ncy
            old_of[kstart[key]] = p
            new_of[p] = kstart[key]
            kstart[key] += 1
    return ok, ncx, ncy, ncz, zlo, pcell, cstart, clist, new_of, old_of


@njit(cache=True)
def _rows(
    lo, hi, x, rad, Lx, Ly, skin, ncx, ncy, ncz, pcell, cstart, clist, new_of, old_of,
    nb_start, nb_j, nb_hist, out_start, out_j, out_hist,
):  # fmt: skip
    """List rows of the flowing particles ``lo .. hi-1`` (new numbers) into ``out_*`` from
    index 0 on (``out_start[i - lo]`` is the row start of ``i``); returns the number of pairs,
    which may exceed the room in ``out_j`` (then only the count is right). Springs are copied
    from the old list (``nb_*``, old numbers): a pair sits in the row of its lower old number,
    and the spring changes sign when the new numbering swaps the pair's order."""
    # distinct neighbour-cell offsets per periodic direction (fewer than 3 cells: no repeats)
    offx = np.array([-1, 0, 1]) if ncx >= 3 else (np.array([0, 1]) if ncx == 2 else np.array([0]))
    offy = np.array([-1, 0, 1]) if ncy >= 3 else (np.array([0, 1]) if ncy == 2 else np.array([0]))
    cap = out_j.shape[0]
    n = 0
    for i in range(lo, hi):  # new numbers; oi, oj old ones (the arrays are still in old order)
        out_start[i - lo] = n
        oi = old_of[i]
        c = pcell[oi]
        cx = c % ncx
        cy = (c // ncx) % ncy
        cz = c // (ncx * ncy)
        xi0 = x[oi, 0]
        xi1 = x[oi, 1]
        xi2 = x[oi, 2]
        ri = rad[oi] + skin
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
                        oj = clist[q]
                        j = new_of[oj]
                        if j <= i:
                            continue
                        dx, dy, dz = _separation(xi0, xi1, xi2, x, oj, Lx, Ly)
                        rc = ri + rad[oj]
                        if dx * dx + dy * dy + dz * dz < rc * rc:
                            if n < cap:
                                out_j[n] = j
                                out_hist[n, 0] = 0.0
                                out_hist[n, 1] = 0.0
                                out_hist[n, 2] = 0.0
                                row, other, sgn = (oi, oj, 1.0) if oi < oj else (oj, oi, -1.0)
                                for kk in range(nb_start[row], nb_start[row + 1]):
                                    if nb_j[kk] == other:
                                        out_hist[n, 0] = sgn * nb_hist[kk, 0]
                                        out_hist[n, 1] = sgn * nb_hist[kk, 1]
                                        out_hist[n, 2] = sgn * nb_hist[kk, 2]
                                        break
                            n += 1
    out_start[hi - lo] = n
    return n


@njit(cache=True)
def _gather_permuted(lo, hi, old_of, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident):
    """Copies of the per-particle arrays' rows ``old_of[lo:hi]`` (the new order of those rows):
    read everything before anybody writes, so a team can then write its parts in place."""
    m = hi - lo
    vec = np.empty((6, m, 3))
    sca = np.empty((4, m))
    ints = np.empty((2, m), dtype=np.int64)
    for k in range(m):
        o = old_of[lo + k]
        for d in range(3):
            vec[0, k, d] = x[o, d]
            vec[1, k, d] = v[o, d]
            vec[2, k, d] = w[o, d]
            vec[3, k, d] = f[o, d]
            vec[4, k, d] = tq[o, d]
            vec[5, k, d] = hw[o, d]
        sca[0, k] = rad[o]
        sca[1, k] = mass[o]
        sca[2, k] = invm[o]
        sca[3, k] = invI[o]
        ints[0, k] = sp[o]
        ints[1, k] = ident[o]
    return vec, sca, ints


@njit(cache=True)
def _scatter_permuted(lo, vec, sca, ints, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident):
    """Write back what ``_gather_permuted`` read, at rows ``lo ..``."""
    for k in range(sca.shape[1]):
        i = lo + k
        for d in range(3):
            x[i, d] = vec[0, k, d]
            v[i, d] = vec[1, k, d]
            w[i, d] = vec[2, k, d]
            f[i, d] = vec[3, k, d]
            tq[i, d] = vec[4, k, d]
            hw[i, d] = vec[5, k, d]
        rad[i] = sca[0, k]
        mass[i] = sca[1, k]
        invm[i] = sca[2, k]
        invI[i] = sca[3, k]
        sp[i] = ints[0, k]
        ident[i] = ints[1, k]


# Relative costs, fitted to cycle counters per phase and thread on the paper box with 2 threads
# (docs/dpm.md): a pair whose other particle belongs to the next chunk reads and writes the
# other thread's cache lines (with CROSS_EXTRA = 0 the first chunk's forces took 50.6 us against
# 46.1 us; with 0.75, 50.9 against 51.1); gathering a particle's force costs GATHER_BASE plus
# one per chunk slab that can hold forces on it (12.4 ns with one slab, 16.6 ns with two).
CROSS_EXTRA = 0.75
GATHER_BASE = 5.0


@njit(cache=True)
def _cuts(cum, out):
    """Cut ``n = cum.size - 1`` items into ``out.size - 1`` contiguous chunks of about equal
    total weight, ``cum`` the cumulative weights (``cum[0] = 0``)."""
    nth = out.shape[0] - 1
    n = cum.shape[0] - 1
    out[0] = 0
    out[nth] = n
    i = 0
    for c in range(1, nth):
        target = c * cum[n] / nth
        while i < n and cum[i] < target:
            i += 1
        out[c] = i


@njit(cache=True)
def _balance(nb_start, nb_j, nflow, chunk_f, pc):
    """Cut the flowing particles into chunks of about equal cost: ``chunk_f`` for the forces
    (a row costs one plus its pairs, plus ``CROSS_EXTRA`` per pair reaching into the next chunk,
    found with a first cut that ignores them), and ``pc`` for the force gathering, kicks and
    drift (``GATHER_BASE`` plus the number of slabs that can hold forces on the particle).
    ``chunk_f`` decides the summation order of the forces, so it is a function of the list
    only; ``pc`` does not change any number."""
    cum = np.empty(nflow + 1)
    cum[0] = 0.0
    for i in range(nflow):
        cum[i + 1] = cum[i] + 1.0 + (nb_start[i + 1] - nb_start[i])
    _cuts(cum, chunk_f)
    nth = chunk_f.shape[0] - 1
    if nth > 1:
        c = 0
        for i in range(nflow):
            while c < nth - 1 and i >= chunk_f[c + 1]:
                c += 1
            above = chunk_f[c + 1]
            cross = 0
            for kk in range(nb_start[i], nb_start[i + 1]):
                if above <= nb_j[kk] < nflow:
                    cross += 1
            cum[i + 1] = cum[i] + 1.0 + (nb_start[i + 1] - nb_start[i]) + CROSS_EXTRA * cross
        _cuts(cum, chunk_f)
    ns = 0
    for i in range(nflow):
        while ns < nth and chunk_f[ns] <= i:
            ns += 1
        cum[i + 1] = cum[i] + GATHER_BASE + ns
    _cuts(cum, pc)


@njit(cache=True)
def rebuild(
    x, v, w, f, tq, rad, sp, mass, invm, invI, hw, ident, nflow, Lx, Ly, csize, skin, sort,
    nb_start, nb_j, nb_hist, tmp_start, tmp_j, tmp_hist, xref, chunk_f, pc,
):  # fmt: skip
    """Rebuild the half Verlet list with linked cells and carry tangential springs over.

    With ``sort``, the flowing particles are first renumbered in cell order, slab by slab
    along x (then z, then y within a slab): neighbours then sit close in memory, and the
    contiguous chunks of the threads become slabs of the box that touch only at their two faces,
    so the threads hardly share cache lines (paper box, benchmarks/dpm_throughput.py: one
    thread 16.1 M particle-steps/s against 11.4 M never renumbered, two threads 1.65x against
    1.48x of one). Every per-particle array, ``ident`` (the particle's input
    number) included, is permuted; the springs follow their pairs, with the sign flipped where
    the renumbering swaps which particle of a pair comes first (the spring is the displacement
    of the first relative to the second). ``rebuild_part`` is the same for a team of threads.

    Returns the number of pairs (> capacity: nothing changed, not even the order; enlarge and
    call again) or -1 when the cell grid would be absurdly large (a particle escaped upwards).
    """
    ok, ncx, ncy, ncz, zlo, pcell, cstart, clist, new_of, old_of = _cells(
        x, nflow, Lx, Ly, csize, sort
    )
    if not ok:
        return -1
    n = _rows(
        0, nflow, x, rad, Lx, Ly, skin, ncx, ncy, ncz, pcell, cstart, clist, new_of, old_of,
        nb_start, nb_j, nb_hist, tmp_start, tmp_j, tmp_hist,
    )  # fmt: skip
    if n > tmp_j.shape[0]:
        return n
    if sort:
        vec, sca, ints = _gather_permuted(
            0, nflow, old_of, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident
        )
        _scatter_permuted(0, vec, sca, ints, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident)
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
    _balance(nb_start, nb_j, nflow, chunk_f, pc)
    return n


@njit(cache=True)
def rebuild_part(
    t, nth, sync, counts, x, v, w, f, tq, rad, sp, mass, invm, invI, hw, ident, nflow, Lx, Ly,
    csize, skin, sort, nb_start, nb_j, nb_hist, xref, chunk_f, pc,
):  # fmt: skip
    """``rebuild`` by thread ``t`` of a team of ``nth``: every thread computes the (cheap,
    deterministic) cell grid itself, builds the rows of its share of the particles into its own
    buffers, and after a barrier copies them to their place in the list (offsets from the
    shared ``counts``) and permutes its share of the particle arrays. Same list, same numbers,
    same return value as ``rebuild``, for every thread."""
    ok, ncx, ncy, ncz, zlo, pcell, cstart, clist, new_of, old_of = _cells(
        x, nflow, Lx, Ly, csize, sort
    )
    if not ok:
        return -1
    lo = t * nflow // nth
    hi = (t + 1) * nflow // nth
    room = nb_j.shape[0]
    o_start = np.empty(hi - lo + 1, dtype=np.int64)
    o_j = np.empty(room, dtype=np.int64)
    o_hist = np.empty((room, 3))
    counts[t] = _rows(
        lo, hi, x, rad, Lx, Ly, skin, ncx, ncy, ncz, pcell, cstart, clist, new_of, old_of,
        nb_start, nb_j, nb_hist, o_start, o_j, o_hist,
    )  # fmt: skip
    if sort:
        vec, sca, ints = _gather_permuted(
            lo, hi, old_of, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident
        )
    barrier(sync, nth)  # every row built and every old value read: now the writes
    n = 0
    off = 0
    for q in range(nth):
        if q < t:
            off += counts[q]
        n += counts[q]
    if n > room:
        return n
    if sort:
        _scatter_permuted(lo, vec, sca, ints, x, v, w, f, tq, hw, rad, mass, invm, invI, sp, ident)
    for k in range(hi - lo):
        nb_start[lo + k] = off + o_start[k]
    if t == nth - 1:
        nb_start[nflow] = n
    for k in range(counts[t]):
        nb_j[off + k] = o_j[k]
        nb_hist[off + k, 0] = o_hist[k, 0]
        nb_hist[off + k, 1] = o_hist[k, 1]
        nb_hist[off + k, 2] = o_hist[k, 2]
    for i in range(lo, hi):
        xref[i, 0] = x[i, 0]
        xref[i, 1] = x[i, 1]
        xref[i, 2] = x[i, 2]
    barrier(sync, nth)
    if t == 0:
        _balance(nb_start, nb_j, nflow, chunk_f, pc)
    barrier(sync, nth)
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
