"""Threads and renumbering in dgseg.dpm: the spin barrier, the team of threads that runs many
steps in one parallel region, its fall-back, and the cell-order renumbering at list rebuilds."""

from __future__ import annotations

import copy

import numba
import numpy as np
import pytest
from numba import njit, prange
from test_dpm_contacts import gas

from dgseg.dpm import sync
from dgseg.dpm.chute import Mixture, build_chute, make_base
from dgseg.dpm.system import Contact, Simulation, TeamChoice

two_threads = pytest.mark.skipif(
    numba.config.NUMBA_NUM_THREADS < 2, reason="needs numba with at least 2 threads"
)


@njit(parallel=True)
def _phases(a, seen, s, nsteps):
    """Each thread writes its step number, meets the others, and records whether it sees every
    thread's number of this step (a barrier that lets a thread through early, or stale reads,
    show as a mismatch)."""
    nth = a.shape[0]
    for t in prange(nth):
        if sync.team_start(s, nth):
            for k in range(nsteps):
                a[t] = k
                sync.barrier(s, nth)
                for q in range(nth):
                    if a[q] != k:
                        seen[t] += 1
                sync.barrier(s, nth)
        else:
            seen[t] = -1


@two_threads
def test_barrier_orders_the_phases():
    numba.set_num_threads(2)
    a, seen, s = np.zeros(2, np.int64), np.zeros(2, np.int64), sync.new_sync()
    _phases(a, seen, s, 200_000)
    assert seen.tolist() == [0, 0]
    assert s[sync.GENERATION] == 400_000  # every barrier completed once


def test_team_start_gives_up_when_the_threads_do_not_all_run():
    """With one thread the two iterations of the prange run one after the other: the first
    must give up (not wait for ever: it counts its yields, START_YIELDS at most) and the second
    must see that and not start either. Counted, not timed: the first arrival (PRESENT = 1)
    marks the team aborted, the second still announces itself, so PRESENT ends at ABORTED + 2,
    and no barrier was ever passed."""
    numba.set_num_threads(1)
    try:
        a, seen, s = np.zeros(2, np.int64), np.zeros(2, np.int64), sync.new_sync()
        _phases(a, seen, s, 10)
        assert seen.tolist() == [-1, -1]
        assert s[sync.PRESENT] == sync.ABORTED + 2
        assert s[sync.GENERATION] == 0 and s[sync.ARRIVED] == 0
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def chute(threads=1, seed=3):
    L, W, H = 8.0, 4.0, 5.0
    contact = Contact()
    base = make_base(L, W, seed, contact=contact)
    mix = Mixture.paper(1.4, 1.0, 0.5, L * W * H)
    return build_chute(mix, (L, W), 26.0, seed, contact=contact, base=base, threads=threads)


@pytest.fixture(scope="module")
def developed():
    """A small chute (s = 1.4) after 4 time units (settled and flowing), so particles have
    moved and been renumbered; copies of its state start the comparisons below."""
    sim = chute()
    sim.advance(40000)
    return sim


def clone(sim, threads, skin=0.02):
    """An independent copy of ``sim``'s whole state, its force chunks set for ``threads``; a
    thin skin, so that the young, slow flow rebuilds (and renumbers) its list often."""
    c = copy.deepcopy(sim)
    c.skin = skin
    c.csize = 2.0 * float(c.rad.max()) + skin
    c.set_threads(threads)
    c._rebuild()
    c._forces(0.0)
    return c


@two_threads
@pytest.mark.parametrize("system", ["chute", "gas"])
def test_team_equals_one_thread_doing_every_chunk(system, developed):
    """The team (2 threads, barriers) and one thread running both chunks in turn do the same
    arithmetic in the same order: identical bits, through list rebuilds and renumberings. In the
    unsorted gas the first chunk writes many forces into the second's particles, so a missing
    barrier shows here (measured: removing the one after the forces moves particles by 1e-2)."""
    if system == "chute":
        a = clone(developed, 2)
    else:
        a = gas(seed=13)
        a.set_threads(2)
        a._rebuild()
    b = copy.deepcopy(a)
    a.choice.forced, b.choice.forced = True, False
    r0 = a.rebuilds
    a.advance(3000)
    b.advance(3000)
    assert a.team and a.team_aborts == 0 and a.team_steps == 3000 and b.team_steps == 0
    assert a.rebuilds - r0 >= 3
    for name in ("x", "v", "w", "ident", "nb_hist"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@two_threads
def test_team_falls_back_when_its_threads_do_not_start(developed, monkeypatch):
    """If the threading layer runs fewer threads than asked (OMP_DYNAMIC, a thread limit), the
    team gives up at once and the step runs on one thread with the same chunks: same bits."""
    a, b = clone(developed, 2), clone(developed, 2)
    a.choice.forced, b.choice.forced = True, False
    real = numba.set_num_threads
    monkeypatch.setattr(numba, "set_num_threads", lambda n: real(1))
    try:
        a.advance(500)
    finally:
        real(numba.config.NUMBA_NUM_THREADS)
    b.advance(500)
    assert a.team_aborts == 1 and not a.team and a.team_steps == 0
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)


def springs(sim):
    """Every listed pair with a tangential spring, keyed by the input numbers of its two
    particles in increasing order, the spring oriented from the first to the second."""
    out = {}
    for i in range(sim.nflow):
        for kk in range(sim.nb_start[i], sim.nb_start[i + 1]):
            h = sim.nb_hist[kk]
            if np.any(h != 0.0):
                a, b = sim.particle_id(i), sim.particle_id(int(sim.nb_j[kk]))
                out[(a, b) if a < b else (b, a)] = tuple(h if a < b else -h)
    return out


def test_renumbering_carries_each_spring_to_its_pair(developed):
    """Start from the developed flow stored in a random order, then let one rebuild renumber it
    in cell order: every tangential spring must land on the same pair of particles, and where
    the pair's order swapped, with its sign flipped (exactly: values are only copied)."""
    rng = np.random.default_rng(0)
    sim = copy.deepcopy(developed)
    nf = sim.nflow
    perm = np.concatenate([rng.permutation(nf), np.arange(nf, sim.n)])
    dens = np.concatenate([sim.mass / (4.0 / 3.0 * np.pi * sim.rad[:nf] ** 3), np.ones(sim.n - nf)])
    scrambled = Simulation(
        sim.x[perm], sim.rad[perm], dens[perm], sim.sp[perm], (sim.Lx, sim.Ly), g=sim.g,
        zwall=sim.zwall, contact=sim.contact, dt=sim.dt, v=sim.v[perm], w=sim.w[perm],
    )  # fmt: skip
    scrambled.advance(300)  # contacts build their springs; no renumbering yet
    before = springs(scrambled)
    ident0 = scrambled.ident.copy()
    scrambled.sort_by_cell = True
    scrambled._rebuild()
    after = springs(scrambled)
    moved = np.flatnonzero(scrambled.ident != ident0).size
    assert moved > 0.9 * nf  # nearly every particle got a new number
    assert len(before) > 30 and after == before
    # and many of those pairs did swap order (so the sign flip is exercised)
    pos = np.empty(nf, np.int64)
    pos[scrambled.ident] = np.arange(nf)
    old = np.empty(nf, np.int64)
    old[ident0] = np.arange(nf)
    swapped = sum(1 for a, b in before if b < nf and (pos[a] < pos[b]) != (old[a] < old[b]))
    assert swapped > 5, swapped


def test_renumbering_keeps_every_particle_and_its_spring(developed):
    """A run that renumbers particles in cell order at each rebuild and one that never does
    follow the same trajectory, compared particle by particle through ``input_order``: only
    the summation order of the forces differs (1e-16 relative, grown to at most 1e-9 here).
    With the sign flip of swapped springs removed from ``neighbours.rebuild`` this test fails.
    """
    a, b = clone(developed, 1), clone(developed, 1)
    b.sort_by_cell = False
    before = a.ident.copy()
    a.advance(1500)
    b.advance(1500)
    assert not np.array_equal(a.ident, before)  # it did renumber
    ka, kb = a.input_order(), b.input_order()
    assert np.array_equal(a.sp[ka], b.sp[kb]) and np.array_equal(a.rad[ka], b.rad[kb])
    assert np.allclose(a.x[ka], b.x[kb], rtol=0, atol=1e-9)
    assert np.allclose(a.w[ka], b.w[kb], rtol=0, atol=1e-7)


def test_input_order_is_a_fixed_labelling(developed):
    """``input_order`` is a permutation that gives every particle the row it had in the input,
    so species and radius per row never change, and ``particle_id`` inverts it."""
    sim = clone(developed, 1)
    k0 = sim.input_order()
    sp0, rad0 = sim.sp[k0].copy(), sim.rad[k0].copy()
    sim.advance(2000)
    k = sim.input_order()
    assert np.array_equal(np.sort(k), np.arange(sim.n))
    assert np.array_equal(sim.sp[k], sp0) and np.array_equal(sim.rad[k], rad0)
    rows = [0, 7, sim.nflow - 1, sim.nflow, sim.n - 1]
    assert [sim.particle_id(int(k[r])) for r in rows] == [int(sim.order[r]) for r in rows]


def test_team_choice_follows_the_measured_rates():
    """The faster way is used; every ``probe_every``-th slice re-measures the other, so when
    the load changes (the team falls behind one thread on a shared core) the choice follows."""
    c = TeamChoice(probe_every=5)
    assert c.pick() is True  # nothing measured: try the team first
    c.record(True, 2000, 30.0)  # its first slice compiles the kernel: not a rate
    assert c.pick() is True and c.rate[True] is None
    c.record(True, 2000, 1.0)
    assert c.pick() is False  # then measure one thread
    c.record(False, 2000, 20.0)
    assert c.pick() is False and c.rate[False] is None
    c.record(False, 2000, 0.6)  # one thread faster (a busy core)
    picks = [c.pick() for _ in range(20)]
    assert picks.count(True) == 4 and picks.count(False) == 16
    c.record(True, 2000, 0.3)  # load gone: the team is faster again
    picks = [c.pick() for _ in range(20)]
    assert picks.count(True) == 16
    c.record(False, 50, 0.001)  # too short a slice to say anything
    assert c.rate[False] == pytest.approx(2000 / 0.6)
    c.forced = False
    assert not any(c.pick() for _ in range(10))


def test_compile_takes_no_step(developed):
    """``Simulation.compile`` (called by a run before its timer starts) loads both kernels but
    changes nothing: same state, and the same trajectory afterwards as a copy that skipped it."""
    a, b = clone(developed, 2), clone(developed, 2)
    a.compile()
    assert a.steps == b.steps and a.time == b.time
    for name in ("x", "v", "w", "f", "tq", "nb_hist", "ident"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    a.choice.forced = b.choice.forced = True
    a.advance(500)
    b.advance(500)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.w, b.w)
