"""Particle system and time stepping around the numba kernels (``neighbours.py``, ``contacts.py``,
``stepping.py``).

``pair_tables`` gives the linear spring-dashpot constants of every species pair from the contact
duration and restitution with the pair's reduced mass (docs/equations.md section 4); ``Simulation``
owns the arrays and advances them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import RunStopped
from . import neighbours, stepping, sync


class BlowUp(RunStopped):
    """The integration went wrong (non-finite state, excessive overlap, escaped particle)."""

    def __init__(self, message: str, time: float, particle: int) -> None:
        super().__init__(message)
        self.time = time
        self.particle = particle


def pair_tables(species_mass, tc: float, restitution: float):
    """Spring and dashpot constants ``(KN, GN, KT, GT)`` as (S, S) arrays for species masses
    ``species_mass`` (index 0 is the fixed base and the flat wall: give it ``inf``).

    Per pair, with the reduced mass m (the flowing particle's mass against the base/wall when
    index 0 is ``inf``; ``m_i m_0/(m_i + m_0)`` when a finite base mass ``m_0`` is given, as
    MercuryDPM's driver for TBT14 does with ``m_0 = 1``; ``[dpm] base_mass``):
    ``gamma_n = -2 m ln(e) / tc``, ``k_n = m ((pi/tc)^2 + (gamma_n / (2 m))^2)``,
    ``k_t = 2/7 k_n``, ``gamma_t = gamma_n``. Every pair then has contact duration tc and normal
    restitution e.
    """
    m = np.asarray(species_mass, dtype=float)
    ns = m.size
    KN = np.zeros((ns, ns))
    GN = np.zeros((ns, ns))
    for a in range(ns):
        for b in range(ns):
            ma, mb = m[a], m[b]
            if math.isinf(ma) and math.isinf(mb):
                continue
            mr = mb if math.isinf(ma) else ma if math.isinf(mb) else ma * mb / (ma + mb)
            gn = -2.0 * mr * math.log(restitution) / tc
            GN[a, b] = gn
            KN[a, b] = mr * ((math.pi / tc) ** 2 + (gn / (2.0 * mr)) ** 2)
    return KN, GN, 2.0 / 7.0 * KN, GN.copy()


class TeamChoice:
    """Whether a multi-threaded ``Simulation`` runs its next slice of steps as a team of threads
    (``stepping.advance_team``) or on one thread doing every chunk (``stepping.advance``); both
    give the same numbers bit for bit, so the choice is only about speed.

    On an idle machine the team is faster (1.5-1.8x on two cores); when another job shares a
    core, the team is as slow as its descheduled thread and falls behind one thread (measured
    here with one busy process: team 0.56x of one thread). So the rate of each way is measured
    on slices of ``slice_steps`` steps, the faster one is used, and every ``probe_every``-th
    slice re-measures the other, so a change of load is noticed within a few seconds. The first
    slice of each way is not measured: it includes the one-off compilation of its kernel.
    ``forced = True`` / ``False`` fixes the choice (tests, benchmarks).
    """

    def __init__(self, slice_steps: int = 2000, probe_every: int = 20, min_steps: int = 200):
        self.slice_steps = slice_steps
        self.probe_every = probe_every
        self.min_steps = min_steps
        self.rate: dict[bool, float | None] = {True: None, False: None}
        self.warm = {True: False, False: False}  # first slice of that way done
        self.slices = 0
        self.forced: bool | None = None

    def pick(self) -> bool:
        """True: run the next slice as a team."""
        if self.forced is not None:
            return self.forced
        if self.rate[True] is None:
            return True
        if self.rate[False] is None:
            return False
        preferred = self.rate[True] >= self.rate[False]
        self.slices += 1
        return (not preferred) if self.slices % self.probe_every == 0 else preferred

    def record(self, team: bool, steps: int, wall: float) -> None:
        if not self.warm[team]:
            self.warm[team] = True
        elif steps >= self.min_steps and wall > 0.0:
            self.rate[team] = steps / wall


@dataclass
class Contact:
    tc: float = 0.005
    restitution: float = 0.88
    friction: float = 0.5


class Simulation:
    """Spheres in a box periodic in x and y, above a flat wall at ``zwall``, under gravity ``g``.

    ``x, rad, density, species`` describe all particles; those with ``species == 0`` are fixed
    (the rough base) and are moved to the end of the arrays. Species 1, 2, ... must each have one
    particle mass (the pair constants are per species pair). ``base_mass``: the mass of the
    fixed particles (and the flat wall) in the reduced mass of their contacts; ``None``:
    infinitely heavy, so the flowing particle's own mass (``pair_tables``).
    """

    def __init__(
        self,
        x,
        rad,
        density,
        species,
        box,
        *,
        g=(0.0, 0.0, -1.0),
        zwall=None,
        contact: Contact | None = None,
        dt=None,
        skin=0.2,
        v=None,
        w=None,
        threads: int = 1,
        overlap_limit: float = 0.25,
        sort_by_cell: bool = False,
        base_mass: float | None = None,
    ):
        contact = contact or Contact()
        x = np.array(x, dtype=float).reshape(-1, 3)
        rad = np.array(rad, dtype=float).ravel()
        density = np.broadcast_to(np.asarray(density, dtype=float), rad.shape).copy()
        species = np.array(species, dtype=np.int64).ravel()
        order = np.argsort(species == 0, kind="stable")  # flowing particles first
        x, rad, density, species = x[order], rad[order], density[order], species[order]
        n = rad.size
        self.n = n
        self.nflow = int(np.count_nonzero(species != 0))
        self.order = order
        self.Lx, self.Ly = float(box[0]), float(box[1])
        x[:, 0] %= self.Lx
        x[:, 1] %= self.Ly
        self.x = np.ascontiguousarray(x)
        self.rad = rad
        self.sp = species
        mass_all = density * 4.0 / 3.0 * np.pi * rad**3
        nsp = int(species.max()) + 1 if n else 1
        smass = np.full(max(nsp, 2), np.inf)
        for s in range(1, nsp):
            ms = mass_all[species == s]
            if ms.size:
                if not np.allclose(ms, ms[0], rtol=1e-12):
                    raise ValueError(f"species {s} has particles of different mass")
                smass[s] = ms[0]
        if base_mass is not None:
            # the base stays fixed; this mass enters only the reduced mass of its contacts (and
            # of the flat wall's, which share index 0 of the tables): [dpm] base_mass = "unit"
            smass[0] = float(base_mass)
        self.species_mass = smass
        self.contact = contact
        self.KN, self.GN, self.KT, self.GT = pair_tables(smass, contact.tc, contact.restitution)
        self.mu = float(contact.friction)
        self.dt = float(dt) if dt is not None else contact.tc / 50.0
        self.g = np.asarray(g, dtype=float)
        nf = self.nflow
        self.mass = np.ascontiguousarray(mass_all[:nf])
        self.invm = 1.0 / self.mass
        self.invI = 1.0 / (0.4 * self.mass * rad[:nf] ** 2)
        self.v = np.zeros((n, 3))
        self.w = np.zeros((n, 3))
        if v is not None:
            self.v[:nf] = np.asarray(v, dtype=float).reshape(-1, 3)[order][:nf]
        if w is not None:
            self.w[:nf] = np.asarray(w, dtype=float).reshape(-1, 3)[order][:nf]
        self.zwall = float(zwall) if zwall is not None else -1e30
        self.skin = float(skin)
        self.csize = 2.0 * float(rad.max()) + self.skin
        self.overlap_limit = float(overlap_limit)
        self.sort_by_cell = bool(sort_by_cell)
        # ident[k]: the number (in ``order``) of the flowing particle now stored at k; list
        # rebuilds renumber the flowing particles when ``sort_by_cell`` (neighbours.rebuild)
        self.ident = np.arange(self.nflow, dtype=np.int64)
        self.time = 0.0
        self.steps = 0
        self.rebuilds = 0
        self.max_overlap_seen = 0.0
        self.set_threads(threads)
        self._initialise()

    # -- setup -------------------------------------------------------------------------------
    def set_threads(self, threads: int) -> None:
        threads = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
        self.threads = threads
        self.team = True  # False once a team could not start its threads (then never again)
        self.team_aborts = 0
        self.team_steps = 0  # steps run by the team so far (the rest: one thread)
        self.choice = TeamChoice()
        nf = self.nflow
        self.pc = np.linspace(0, nf, threads + 1).astype(np.int64)
        self.chunk_f = self.pc.copy()
        self.cmax = np.zeros((2, threads))
        self.cwho = np.full((3, threads), -1, dtype=np.int64)
        self.sync = sync.new_sync()
        self.istate = np.zeros(4, dtype=np.int64)
        self.fstate = np.zeros(1)
        self.fbuf = np.zeros((threads, nf, 3))
        self.tbuf = np.zeros((threads, nf, 3))

    def _alloc_lists(self, cap: int) -> None:
        nf = self.nflow
        self.nb_start = np.zeros(nf + 1, dtype=np.int64)
        self.nb_j = np.zeros(cap, dtype=np.int64)
        self.nb_hist = np.zeros((cap, 3))
        self.tmp_start = np.zeros(nf + 1, dtype=np.int64)
        self.tmp_j = np.zeros(cap, dtype=np.int64)
        self.tmp_hist = np.zeros((cap, 3))

    def _grow_lists(self, need: int) -> None:
        cap = int(need * 1.3) + 64
        old = (self.nb_start, self.nb_j, self.nb_hist)
        self._alloc_lists(cap)
        self.nb_start[:] = old[0]
        self.nb_j[: old[1].size] = old[1]
        self.nb_hist[: old[2].shape[0]] = old[2]

    def _rebuild(self) -> None:
        while True:
            n = neighbours.rebuild(
                self.x,
                self.v,
                self.w,
                self.f,
                self.tq,
                self.rad,
                self.sp,
                self.mass,
                self.invm,
                self.invI,
                self.hw,
                self.ident,
                self.nflow,
                self.Lx,
                self.Ly,
                self.csize,
                self.skin,
                self.sort_by_cell,
                self.nb_start,
                self.nb_j,
                self.nb_hist,
                self.tmp_start,
                self.tmp_j,
                self.tmp_hist,
                self.xref,
                self.chunk_f,
                self.pc,
            )
            if n < 0:
                raise BlowUp(f"a particle escaped the box at t = {self.time:.6g}", self.time, -1)
            if n <= self.nb_j.size:
                self.rebuilds += 1
                return
            self._grow_lists(n)

    def _forces(self, hdt: float) -> None:
        stepping.forces_all(
            self.x,
            self.v,
            self.w,
            self.rad,
            self.sp,
            self.nflow,
            self.Lx,
            self.Ly,
            self.zwall,
            self.KN,
            self.GN,
            self.KT,
            self.GT,
            self.mu,
            self.dt,
            self.nb_start,
            self.nb_j,
            self.nb_hist,
            self.hw,
            self.fbuf,
            self.tbuf,
            self.chunk_f,
            self.cmax[1],
            self.cwho[1],
            self.f,
            self.tq,
            self.mass,
            self.invm,
            self.invI,
            self.g,
            self.pc,
            hdt,
        )

    def _initialise(self) -> None:
        nf = self.nflow
        self.f = np.zeros((nf, 3))
        self.tq = np.zeros((nf, 3))
        self.hw = np.zeros((nf, 3))
        self.xref = self.x[:nf].copy()
        self._alloc_lists(max(1024, 10 * self.n))
        self._rebuild()
        self._forces(0.0)

    # -- stepping ------------------------------------------------------------------------------
    def _kernel_args(self, nsteps: int) -> tuple:
        """The arguments of ``stepping.advance`` / ``advance_team`` for ``nsteps`` steps."""
        return (
            nsteps,
            self.dt,
            self.x,
            self.v,
            self.w,
            self.f,
            self.tq,
            self.fbuf,
            self.tbuf,
            self.rad,
            self.sp,
            self.mass,
            self.invm,
            self.invI,
            self.nflow,
            self.g,
            self.Lx,
            self.Ly,
            self.zwall,
            self.KN,
            self.GN,
            self.KT,
            self.GT,
            self.mu,
            self.skin,
            self.csize,
            self.nb_start,
            self.nb_j,
            self.nb_hist,
            self.tmp_start,
            self.tmp_j,
            self.tmp_hist,
            self.hw,
            self.ident,
            self.sort_by_cell,
            self.xref,
            self.chunk_f,
            self.pc,
            self.cmax,
            self.cwho,
            self.overlap_limit,
            self.sync,
            self.istate,
            self.fstate,
        )

    def compile(self) -> None:
        """Compile (or load from the cache) the stepping kernels this run will use, without
        taking a step, so that a timed run does not count the one-off compilation (about 15 s
        for one thread and 14 s more for the team on a fresh install)."""
        args = self._kernel_args(0)
        stepping.advance(*args)
        if self.threads > 1 and self.team:
            self._run_team(args)

    def _run_team(self, args: tuple) -> bool:
        """``stepping.advance_team(*args)``; False (and the team given up for good) when its
        threads did not all start (OMP_DYNAMIC, a thread limit): then nothing was done."""
        numba.set_num_threads(self.threads)
        self.sync[:] = 0
        stepping.advance_team(*args)
        if self.sync[sync.PRESENT] < sync.ABORTED:
            return True
        self.team = False
        self.team_aborts += 1
        self.sync[:] = 0
        return False

    def advance(self, nsteps: int) -> None:
        """Advance ``nsteps`` steps of dt; raise ``BlowUp`` (state kept as reached) on failure."""
        left = int(nsteps)
        while left > 0:
            team = self.threads > 1 and self.team and self.choice.pick()
            n = min(left, self.choice.slice_steps) if self.threads > 1 else left
            args = self._kernel_args(n)
            t0 = time.perf_counter()
            # a team that could not start did nothing: the same chunks on this thread give the
            # same numbers
            team = team and self._run_team(args)
            if not team:
                stepping.advance(*args)
            status, done, who, nreb = (int(q) for q in self.istate[:4])
            if self.threads > 1:
                self.choice.record(team, done, time.perf_counter() - t0)
                self.team_steps += done if team else 0
            ov = float(self.fstate[0])
            self.rebuilds += nreb
            self.max_overlap_seen = max(self.max_overlap_seen, ov)
            left -= done
            self.steps += done
            self.time += done * self.dt
            if status == stepping.OK:
                continue
            if status == stepping.NEED_CAPACITY:
                self._grow_lists(who)
                self._rebuild()
                self._forces(0.5 * self.dt)
                left -= 1
                self.steps += 1
                self.time += self.dt
                continue
            t = self.time + (self.dt if status != stepping.OVERLAP else 0.0)
            pid = self.particle_id(who)
            if status == stepping.OVERLAP:
                msg = (
                    f"blow-up at t = {t:.6g}: particle {pid} overlaps by {ov:.3g} of a "
                    f"diameter (limit {self.overlap_limit:g}); reduce dt or check the input"
                )
            elif status == stepping.NONFINITE:
                msg = f"blow-up at t = {t:.6g}: particle {pid} has a non-finite position"
            else:
                msg = f"blow-up at t = {t:.6g}: a particle escaped far above the box"
            raise BlowUp(msg, t, pid)

    # -- particle numbers ------------------------------------------------------------------------
    def particle_id(self, k: int) -> int:
        """The input number (position in the arrays given to the constructor) of the particle
        stored at ``k`` (-1 for none)."""
        if k < 0:
            return -1
        return int(self.order[self.ident[k]] if k < self.nflow else self.order[k])

    def input_order(self) -> np.ndarray:
        """Indices that put the stored particles in a fixed order, whatever renumbering the
        list rebuilds did: flowing particles as the constructor ordered them, then the base
        (``x[sim.input_order()]`` is the same particle at the same row in every snapshot)."""
        inv = np.empty(self.nflow, dtype=np.int64)
        inv[self.ident] = np.arange(self.nflow)
        return np.concatenate([inv, np.arange(self.nflow, self.n)])

    # -- diagnostics ---------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        nf = self.nflow
        v, w = self.v[:nf], self.w[:nf]
        return float(
            0.5 * np.sum(self.mass * np.sum(v * v, axis=1))
            + 0.5 * np.sum(np.sum(w * w, axis=1) / self.invI)
        )

    def elastic_energy(self) -> float:
        """Energy stored in the normal and tangential springs of current contacts."""
        nf = self.nflow
        total = 0.0
        i = np.repeat(np.arange(nf), np.diff(self.nb_start))
        j = self.nb_j[: self.nb_start[-1]]
        d = self.x[i] - self.x[j]
        d[:, 0] -= self.Lx * np.rint(d[:, 0] / self.Lx)
        d[:, 1] -= self.Ly * np.rint(d[:, 1] / self.Ly)
        delta = self.rad[i] + self.rad[j] - np.linalg.norm(d, axis=1)
        on = delta > 0
        si, sj = self.sp[i], self.sp[j]
        total += 0.5 * np.sum(self.KN[si, sj][on] * delta[on] ** 2)
        h = self.nb_hist[: j.size]
        total += 0.5 * np.sum(self.KT[si, sj][on] * np.sum(h[on] ** 2, axis=1))
        dw = self.rad[:nf] - (self.x[:nf, 2] - self.zwall)
        onw = dw > 0
        total += 0.5 * np.sum(self.KN[self.sp[:nf], 0][onw] * dw[onw] ** 2)
        total += 0.5 * np.sum(self.KT[self.sp[:nf], 0][onw] * np.sum(self.hw[onw] ** 2, axis=1))
        return float(total)

    def momentum(self) -> np.ndarray:
        return (self.mass[:, None] * self.v[: self.nflow]).sum(axis=0)
