"""Neighbour lists of the particle model: the linked-cell grid, the half Verlet list in CSR form
and its rebuild (with the renumbering in cell order and the chunk balance).

Layout (all float64, C order): ``x`` (N, 3) positions of all particles, flowing ones first
(indices ``0 .. nflow-1``) and fixed base particles after them; ``v``, ``w`` (N, 3) velocities and
angular velocities (zero for the base); ``f``, ``tq`` (nflow, 3) force and torque on the flowing
particles; ``rad`` (N,) radii; ``sp`` (N,) species index (0 = fixed base/wall, 1, 2).

The neighbour list is a half Verlet list in CSR form (``nb_start``, ``nb_j``): for flowing particle
``i`` all ``j > i`` (flowing or base) whose surfaces are closer than ``skin``; it is rebuilt from a
linked-cell grid when some particle has moved more than ``skin / 2`` since the last build. Each list
entry carries the tangential spring of that pair (``nb_hist``), carried over on rebuilds.
With ``sort`` the list rebuild renumbers the flowing particles in cell order, slab by slab along
x, so each chunk is a slab of the box and the threads share only the particles near two faces.
The contact forces are in ``contacts.py``, the time loop in ``stepping.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .sync import barrier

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
