"""Contact model of dgseg.dpm against closed-form two-body and single-sphere results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dgseg.dpm.system import BlowUp, Contact, Simulation

TC, E, MU = 0.005, 0.88, 0.5
RHO = 6.0 / math.pi


def collide(r1, rho1, r2, rho2, sp2, v0=1.0, wall=False, sp1=1, contact=None, dt=None):
    """Head-on collision along x (particle 2 fixed if ``sp2 == 0``; against the flat wall if
    ``wall``) with ``contact`` (default ``Contact()``) and time step ``dt`` (default tc/50).
    Returns (contact duration, restitution) with the overlap zero crossings found by linear
    interpolation between steps (resolution well below dt)."""
    if wall:
        sim = Simulation(
            [[5.0, 5.0, r1 + 0.01]],
            [r1],
            rho1,
            [1],
            (10, 10),
            g=(0, 0, 0),
            zwall=0.0,
            v=[[0, 0, -v0]],
            contact=contact,
            dt=dt,
        )

        def overlap():
            return r1 - (sim.x[0, 2] - sim.zwall)

        def vrel():
            return sim.v[0, 2]
    else:
        x = [[3.0, 5.0, 5.0], [3.0 + r1 + r2 + 0.01, 5.0, 5.0]]
        v = [[v0, 0, 0], [-v0 if sp2 else 0.0, 0, 0]]
        sim = Simulation(
            x,
            [r1, r2],
            [rho1, rho2],
            [sp1, sp2],
            (12, 10),
            g=(0, 0, 0),
            v=v,
            contact=contact,
            dt=dt,
        )

        def overlap():
            return r1 + r2 - abs(sim.x[1, 0] - sim.x[0, 0])

        def vrel():
            return sim.v[0, 0] - sim.v[1, 0]

    v_in = vrel()
    t_on = t_off = None
    prev = overlap()
    for _ in range(100_000):
        sim.advance(1)
        cur = overlap()
        if t_on is None and cur > 0 >= prev:
            t_on = sim.time - sim.dt * cur / (cur - prev)
        if t_on is not None and cur <= 0 < prev:
            t_off = sim.time - sim.dt * cur / (cur - prev)
            break
        prev = cur
    assert t_on is not None and t_off is not None
    sim.advance(5)
    return t_off - t_on, abs(vrel() / v_in)


# (radius, density, species) of the second body: equal masses, a mass ratio of about 10,
# the heavy one of the pair, and a fixed base particle (reduced mass = the moving one's mass)
PAIRS = {
    "1-1 equal": (0.5, RHO, 1, 0.5, RHO, 1),
    "1-2 unequal": (0.4, RHO, 1, 0.7, 2.0 * RHO, 2),
    "2-2 heavy": (0.7, 2.0 * RHO, 2, 0.7, 2.0 * RHO, 2),
    "1-base": (0.4, RHO, 1, 0.5, RHO, 0),
    "2-base": (0.7, 2.0 * RHO, 2, 0.5, RHO, 0),
}


@pytest.mark.parametrize("pair", list(PAIRS))
def test_head_on_collision_duration_and_restitution(pair):
    r1, rho1, s1, r2, rho2, s2 = PAIRS[pair]
    tc, e = collide(r1, rho1, r2, rho2, s2, sp1=s1)
    # the half-step (velocity-Verlet) dashpot velocity costs about 0.5 % in e at dt = tc/50
    assert tc == pytest.approx(TC, rel=0.01)
    assert e == pytest.approx(E, rel=0.01)


def test_collision_with_flat_wall():
    tc, e = collide(0.6, RHO, None, None, None, wall=True)
    assert tc == pytest.approx(TC, rel=0.01)
    assert e == pytest.approx(E, rel=0.01)


def test_collision_restitution_tracks_input():
    """Same measurement at another restitution: the constants really follow e. The half-step
    dashpot velocity biases e upwards by about 0.5 % at e = 0.88 and 1.4 % at e = 0.5 (measured);
    at e = 0.6 allow 2 %."""
    sim_e = 0.6
    x = [[3.0, 5.0, 5.0], [4.01, 5.0, 5.0]]
    sim = Simulation(
        x,
        [0.5, 0.5],
        RHO,
        [1, 1],
        (12, 10),
        g=(0, 0, 0),
        v=[[1, 0, 0], [-1, 0, 0]],
        contact=Contact(TC, sim_e, MU),
    )
    sim.advance(2000)
    e = abs(sim.v[0, 0] - sim.v[1, 0]) / 2.0
    assert e == pytest.approx(sim_e, rel=0.02)


def sphere_on_incline(theta_deg, mu=MU, R=0.5, t_end=2.0, contact=None):
    """A sphere resting on the flat wall under gravity (sin, 0, -cos) of ``theta_deg``, with
    ``contact`` (default: tc, e of this module and friction ``mu``); returns the simulation and
    the series (t, v_x, omega_y, overlap) sampled every 0.05, and the resting overlap."""
    th = math.radians(theta_deg)
    g = (math.sin(th), 0.0, -math.cos(th))
    contact = contact or Contact(TC, E, mu)
    sim0 = Simulation([[1.0, 1.0, 1.0]], [R], RHO, [1], (10, 10), g=g, zwall=0.0, contact=contact)
    m = sim0.mass[0]
    delta0 = m * math.cos(th) / sim0.KN[1, 0]
    sim = Simulation(
        [[1.0, 1.0, R - delta0]],
        [R],
        RHO,
        [1],
        (10, 10),
        g=g,
        zwall=0.0,
        contact=contact,
    )
    ts, vs, ws, ovs = [], [], [], []
    n = int(round(0.05 / sim.dt))
    while sim.time < t_end - 1e-9:
        sim.advance(n)
        ts.append(sim.time)
        vs.append(sim.v[0, 0])
        ws.append(sim.w[0, 1])
        ovs.append(R - (sim.x[0, 2] - sim.zwall))
    return sim, np.array(ts), np.array(vs), np.array(ws), np.array(ovs), delta0


def test_rolling_without_slip_below_the_friction_limit():
    theta = 20.0  # tan = 0.36 < 7/2 mu = 1.75
    sim, t, v, w, ov, delta0 = sphere_on_incline(theta)
    sel = t > 0.5
    acc = np.polyfit(t[sel], v[sel], 1)[0]
    assert acc == pytest.approx(5.0 / 7.0 * math.sin(math.radians(theta)), rel=0.01)
    # rolling: contact point at rest, v = omega_y R (centre-to-contact distance R - delta)
    assert np.allclose(v[sel], w[sel] * (0.5 - ov[sel]), rtol=1e-3, atol=1e-4)
    # resting overlap on the flat wall: m g cos(theta) / k_n
    assert ov[-1] == pytest.approx(delta0, rel=1e-3)


def test_sliding_above_the_friction_limit():
    theta = 65.0  # tan = 2.14 > 1.75
    th = math.radians(theta)
    sim, t, v, w, ov, _ = sphere_on_incline(theta)
    sel = t > 0.5
    acc = np.polyfit(t[sel], v[sel], 1)[0]
    alpha = np.polyfit(t[sel], w[sel], 1)[0]
    assert acc == pytest.approx(math.sin(th) - MU * math.cos(th), rel=0.01)
    # Coulomb torque mu N R on I = 2/5 m R^2 (lever arm R - delta)
    assert alpha == pytest.approx(MU * math.cos(th) * (0.5 - ov[-1]) / (0.4 * 0.25), rel=0.01)
    assert v[-1] > 1.05 * w[-1] * 0.5  # the contact point slips


def test_resting_overlap_on_base_particle():
    """A particle dropped onto a fixed base particle settles at m g / k_n (reduced mass m)."""
    sim = Simulation(
        [[5.0, 5.0, 1.0 + 1e-3], [5.0, 5.0, 0.0]], [0.5, 0.5], RHO, [1, 0], (10, 10), g=(0, 0, -1)
    )
    sim.advance(int(2.0 / sim.dt))
    overlap = 1.0 - (sim.x[0, 2] - sim.x[1, 2])
    assert overlap == pytest.approx(sim.mass[0] / sim.KN[1, 0], rel=1e-3)
    assert sim.x[1, 2] == 0.0  # the base does not move


def gas(n=300, L=6.0, seed=3, mu=MU):
    rng = np.random.default_rng(seed)
    from dgseg.dpm.chute import random_packing

    rad = np.where(rng.random(n) < 0.5, 0.4, 0.56)
    x = random_packing(rad, L, L, 0.0, 0.25, seed)
    sp = np.where(rad < 0.5, 1, 2)
    dens = np.where(sp == 1, RHO, 2.0 * RHO)
    v = rng.normal(size=(n, 3))
    w = rng.normal(size=(n, 3))
    return Simulation(x, rad, dens, sp, (L, L), g=(0, 0, 0), v=v, w=w, contact=Contact(TC, E, mu))


def test_momentum_conserved_across_periodic_boundaries():
    sim = gas()
    p0 = sim.momentum()
    scale = float(np.sum(sim.mass * np.linalg.norm(sim.v[: sim.nflow], axis=1)))
    x0 = sim.x[:, :2].copy()
    crossings = 0
    for _ in range(40):
        before = sim.x[: sim.nflow, :2].copy()
        sim.advance(100)
        crossings += int(np.sum(np.abs(sim.x[: sim.nflow, :2] - before) > 3.0))
    assert crossings > 20  # the test really exercises the periodic images
    assert not np.allclose(sim.x[:, :2], x0)
    assert np.all(np.abs(sim.momentum() - p0) < 1e-12 * scale)


def test_energy_never_grows_in_a_free_gas():
    """Mechanical energy (translational, rotational and the energy in the contact springs) of a
    colliding gas without gravity only decreases. Kinetic energy alone rises while a contact
    unloads, and velocity Verlet's energy error oscillates within a contact at O((omega dt)^2)
    (measured: up to 5e-4 of the total between single steps), so the energy is compared in
    means over blocks of one contact duration, where dissipation wins (measured margin 4e-4)."""
    sim = gas(seed=5)
    block = int(round(TC / sim.dt))
    energies = []
    for _ in range(60 * block):
        sim.advance(1)
        energies.append(sim.kinetic_energy() + sim.elastic_energy())
    energies = np.array(energies)
    means = energies.reshape(-1, block).mean(axis=1)
    assert np.all(np.diff(means) < 0.0)
    assert energies[-1] < 0.9 * energies[0]  # and it does dissipate


def test_same_input_same_run():
    a, b = gas(seed=11), gas(seed=11)
    a.advance(1500)
    b.advance(1500)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v) and np.array_equal(a.w, b.w)
    c = gas(seed=12)
    c.advance(1500)
    assert not np.array_equal(a.x[: c.nflow], c.x[: a.nflow])


def test_two_threads_agree_with_one():
    a, b = gas(seed=13), gas(seed=13)
    b.set_threads(2)
    a.advance(300)
    b.advance(300)
    # only the summation order of the per-chunk forces differs
    assert np.allclose(a.x, b.x, rtol=0, atol=1e-9)


def test_blow_up_names_time_and_particle():
    x = [[3.0, 5.0, 5.0], [4.01, 5.0, 5.0]]
    sim = Simulation(
        x,
        [0.5, 0.5],
        RHO,
        [1, 1],
        (12, 10),
        g=(0, 0, 0),
        v=[[50, 0, 0], [-50, 0, 0]],
        overlap_limit=0.05,
    )
    with pytest.raises(BlowUp, match=r"blow-up at t = [0-9.e-]+: particle [01] overlaps"):
        sim.advance(1000)


def test_escaped_particle_is_a_blow_up():
    """A particle absurdly far above the others would need a gigantic cell grid: refused."""
    with pytest.raises(BlowUp, match="escaped"):
        Simulation([[1.0, 1.0, 0.0], [1.0, 1.0, 1e8]], [0.5, 0.5], RHO, [1, 1], (10, 10))


def test_neighbour_list_growth_keeps_the_run():
    """When a rebuild needs more list entries than allocated, the list grows and the step is
    finished in Python; the trajectory matches a run that never ran out of room."""
    a, b = gas(seed=17), gas(seed=17)
    n = int(b.nb_start[-1])
    b.nb_j, b.nb_hist = b.nb_j[:n].copy(), b.nb_hist[:n].copy()
    b.tmp_j, b.tmp_hist = b.tmp_j[:n].copy(), b.tmp_hist[:n].copy()
    for sim in (a, b):  # a wider skin: the next rebuild lists more pairs than b has room for
        sim.skin = 0.5
        sim.csize = 2.0 * sim.rad.max() + sim.skin
    a.advance(2000)
    b.advance(2000)
    assert a.rebuilds > 1 and b.nb_j.size > n  # it did rebuild and grow
    assert np.allclose(a.x, b.x, rtol=0, atol=1e-9) and np.allclose(a.w, b.w, atol=1e-7)
