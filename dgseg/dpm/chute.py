"""The chute of the paper's section 4: rough base, bidisperse fill, inclined periodic box.

Units: mean diameter d_m = 1, mean particle mass 1 (density 6/pi), g = 1
(docs/equations.md section 4).
Coordinates: x downslope, y across, z normal to the chute; after the base is built its top (the
upper edge of the kept slice of particle centres) is at z = 0, which is where the centres of mass
are measured from.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .. import interrupt
from .mixture import RHO_M, Mixture
from .system import Contact, Simulation

BASE_RADIUS = 0.5
# [dpm] base = "monolayer": projected area fraction of the base spheres (random sequential
# addition in 2-D jams near 0.547, so this is a sparse layer with gaps of about a diameter) and
# the range of their centres' heights (unsettled: uniform in [-thickness, 0])
MONOLAYER_COVERAGE = 0.5
MONOLAYER_THICKNESS = 0.5
BASES = ("slice", "monolayer")


class FillError(ValueError):
    """The requested particles cannot be placed (raised before any simulation)."""


@njit(cache=True)
def _rsa(rad, Lx, Ly, zlo, zhi, seed, tries):
    """Random sequential addition of spheres (``rad`` in placement order) in the periodic slab
    ``zlo <= z - r, z + r <= zhi``. Returns positions and the number placed."""
    np.random.seed(seed)  # noqa: NPY002 (numba's own per-thread generator)
    n = rad.shape[0]
    x = np.zeros((n, 3))
    rmax = rad.max()
    cs = 2.0 * rmax
    ncx = max(1, int(Lx / cs))
    ncy = max(1, int(Ly / cs))
    ncz = max(1, int((zhi - zlo) / cs))
    wx = Lx / ncx
    wy = Ly / ncy
    wz = (zhi - zlo) / ncz
    vmin = rad.min() ** 3
    per = int(wx * wy * wz * 0.75 / (4.18879 * vmin)) + 4
    grid = np.full((ncx * ncy * ncz, per), -1, dtype=np.int64)
    cnt = np.zeros(ncx * ncy * ncz, dtype=np.int64)
    for p in range(n):
        r = rad[p]
        ok = False
        for _ in range(tries):
            px = np.random.random() * Lx  # noqa: NPY002
            py = np.random.random() * Ly  # noqa: NPY002
            pz = zlo + r + np.random.random() * (zhi - zlo - 2.0 * r)  # noqa: NPY002
            cx = min(int(px / wx), ncx - 1)
            cy = min(int(py / wy), ncy - 1)
            cz = min(int((pz - zlo) / wz), ncz - 1)
            hit = False
            for oz in range(-1, 2):
                ccz = cz + oz
                if ccz < 0 or ccz >= ncz:
                    continue
                for oy in range(-1, 2):
                    ccy = (cy + oy) % ncy
                    for ox in range(-1, 2):
                        ccx = (cx + ox) % ncx
                        c = (ccz * ncy + ccy) * ncx + ccx
                        for q in range(cnt[c]):
                            k = grid[c, q]
                            dx = px - x[k, 0]
                            dx -= Lx * np.rint(dx / Lx)
                            dy = py - x[k, 1]
                            dy -= Ly * np.rint(dy / Ly)
                            dz = pz - x[k, 2]
                            rs = r + rad[k]
                            if dx * dx + dy * dy + dz * dz < rs * rs:
                                hit = True
                                break
                        if hit:
                            break
                    if hit:
                        break
                if hit:
                    break
            if hit:
                continue
            c = (cz * ncy + cy) * ncx + cx
            if cnt[c] >= per:
                continue
            grid[c, cnt[c]] = p
            cnt[c] += 1
            x[p, 0] = px
            x[p, 1] = py
            x[p, 2] = pz
            ok = True
            break
        if not ok:
            return x, p
    return x, n


def random_packing(rad, Lx, Ly, zlo, packing, seed, tries=5000):
    """Place spheres without overlaps above ``zlo`` at about ``packing`` solid fraction, largest
    first, growing the slab if needed. Returns positions in the order of ``rad``."""
    rad = np.asarray(rad, dtype=float)
    order = np.argsort(-rad, kind="stable")
    solid = float(np.sum(4.0 / 3.0 * np.pi * rad**3))
    height = solid / (packing * Lx * Ly) + 2.0 * rad.max()
    for attempt in range(6):
        x, placed = _rsa(rad[order], Lx, Ly, zlo, zlo + height, seed + attempt, tries)
        if placed == rad.size:
            out = np.empty_like(x)
            out[order] = x
            return out
        height *= 1.25
    raise FillError(f"could not place {rad.size} particles without overlaps")


def make_base(
    Lx: float,
    Ly: float,
    seed: int,
    *,
    contact: Contact | None = None,
    thickness: float = 4.0,
    settle_tc: float = 0.02,
    threads: int = 1,
):
    """Rough base: settle a random layer of mean-diameter spheres on a flat frictional wall
    under normal gravity, keep the centres with z in [h - 3.4 r, h - r] (h: height below which
    90 % of the settled centres lie, r = 1/2) and shift them so the slice top is at z = 0.

    Returns ``(positions, zwall)``: the fixed base particles and the flat wall just below them.
    The settling uses ``settle_tc`` (softer than the flow's contacts: only the geometry is kept).
    """
    c = contact or Contact()
    n = int(0.6 * Lx * Ly * thickness / (math.pi / 6.0))
    rad = np.full(n, BASE_RADIUS)
    x = random_packing(rad, Lx, Ly, 0.0, 0.3, seed + 7919)
    sim = Simulation(
        x,
        rad,
        RHO_M,
        np.ones(n, dtype=int),
        (Lx, Ly),
        g=(0.0, 0.0, -1.0),
        zwall=0.0,
        contact=Contact(settle_tc, c.restitution, c.friction),
        threads=threads,
    )
    block = int(round(0.5 / sim.dt))
    for _ in range(80):  # at most 40 time units; settled when the mean KE is tiny
        sim.advance(block)
        interrupt.check()  # a stop swallowed during the settling is raised again here
        if sim.kinetic_energy() / n < 1e-7 and sim.time > 4.0:
            break
    z = sim.x[:, 2]
    h = float(np.percentile(z, 90.0))
    r = BASE_RADIUS
    keep = (z >= h - 3.4 * r) & (z <= h - r)
    base = sim.x[keep].copy()
    base[:, 2] -= h - r
    zwall = float(base[:, 2].min() - r)
    return base, zwall


def make_monolayer(
    Lx: float,
    Ly: float,
    seed: int,
    *,
    coverage: float = MONOLAYER_COVERAGE,
    thickness: float = MONOLAYER_THICKNESS,
):
    """Sparse rough base (``[dpm] base = "monolayer"``): ``round(coverage L W / (pi r^2))``
    mean-diameter spheres (r = 1/2) placed at random without overlaps (random sequential
    addition, seeded), centres at heights uniform in ``[-thickness, 0]``, not settled: a
    rougher, sparser base than ``make_base``'s settled slice (about 1.4 centres per unit area
    in a slice 1.2 diameters thick), with the same top ``z = 0`` of the centres.

    Returns ``(positions, zwall)`` as ``make_base`` does: the flat wall is at the lowest centre
    minus r, so a flowing particle that finds a gap lands on the wall.
    """
    r = BASE_RADIUS
    n = int(round(coverage * Lx * Ly / (math.pi * r * r)))
    rad = np.full(n, r)
    # _rsa keeps the spheres' surfaces in [zlo, zhi]: centres in [-thickness, 0]
    x, placed = _rsa(rad, float(Lx), float(Ly), -thickness - r, r, seed + 7919, 20000)
    if placed < n:
        raise FillError(f"could not place {n} base particles at coverage {coverage:g}")
    return x, float(x[:, 2].min() - r)


def base_for(kind: str, Lx: float, Ly: float, seed: int, *, contact: Contact | None = None):
    """The rough base ``kind`` (``[dpm] base``): ``"slice"`` (``make_base``, the paper's settled
    slice) or ``"monolayer"`` (``make_monolayer``). Returns ``(positions, zwall)``."""
    if kind == "slice":
        return make_base(Lx, Ly, seed, contact=contact)
    if kind == "monolayer":
        return make_monolayer(Lx, Ly, seed)
    raise ValueError(f"base must be one of {BASES}, not {kind!r}")


def build_chute(
    mix: Mixture,
    box,
    angle_deg: float,
    seed: int,
    *,
    contact: Contact,
    dt=None,
    skin: float = 0.2,
    threads: int = 1,
    overlap_limit: float = 0.25,
    fill_packing: float = 0.3,
    base=None,
    base_mass: float | None = None,
):
    """The inclined chute: base (built here unless ``base = (positions, zwall)`` is given) and
    the bidisperse fill placed at random without overlaps above it, at rest. ``base_mass``: the
    base particles' mass in the reduced mass of their contacts (``Simulation``; ``None``: the
    flowing particle's mass)."""
    Lx, Ly = float(box[0]), float(box[1])
    if base is None:
        base = make_base(Lx, Ly, seed, contact=contact, threads=threads)
    bx, zwall = base
    rad = np.concatenate([np.full(mix.n1, 0.5 * mix.d1), np.full(mix.n2, 0.5 * mix.d2)])
    species = np.concatenate([np.ones(mix.n1, dtype=int), np.full(mix.n2, 2, dtype=int)])
    xf = random_packing(rad, Lx, Ly, BASE_RADIUS, fill_packing, seed)
    th = math.radians(angle_deg)
    rad_all = np.concatenate([rad, np.full(len(bx), BASE_RADIUS)])
    dens = np.concatenate(
        [np.full(mix.n1, mix.rho1), np.full(mix.n2, mix.rho2), np.full(len(bx), RHO_M)]
    )
    return Simulation(
        np.vstack([xf, bx]),
        rad_all,
        dens,
        np.concatenate([species, np.zeros(len(bx), dtype=int)]),
        (Lx, Ly),
        g=(math.sin(th), 0.0, -math.cos(th)),
        zwall=zwall,
        contact=contact,
        dt=dt,
        skin=skin,
        threads=threads,
        overlap_limit=overlap_limit,
        sort_by_cell=True,  # locality, and thread chunks that are slabs of the box
        base_mass=base_mass,
    )
