"""The band of refined neighbours of the adaptive section (``AdaptiveSection2D.band_for``):
wide enough that a moving shock stays inside the finest elements between two adaptations, also
when the mesh is adapted only every 16 steps; with the one-neighbour band of before it leaves
them (so the test can fail)."""

from __future__ import annotations

import numpy as np
import pytest

from dgseg.dg.adaptive_section import (
    AdaptiveSection2D,
    jump_indicator_2d,
    marks_from_indicator_2d,
)
from dgseg.dg.callbacks import AdaptCallback
from dgseg.dg.fields import mass
from dgseg.dg.tables import tables_2d
from dgseg.dg.timestepping import Callback, integrate, step_factor
from dgseg.physics import make_flux, make_velocity

FLUX = make_flux("tunuguntla", 1.26**3, "constant")
LEVELS, EVERY, CFL = 3, 16, 0.9


def segregated(z):
    """Small particles below z = 0.5: a stationary shock in z (both states pure)."""
    return np.where(z < 0.5, 1.0, 0.0)


def front(p: int, scale: float = CFL, band: int | None = None):
    """A section of length 1.4 on 7 x 4 coarse elements whose inflow ``segregated`` is halfway
    in: a front (a jump of 1, moving at u(z)) at x = 0.6 below z = 0.5, and the stationary
    shock z = 0.5 behind it; the mesh refined to the finest level around both, in the band of
    ``band_for(scale, EVERY)`` (or ``band``), as a case run refines its initial mesh."""
    semi = AdaptiveSection2D(
        tables_2d(p), 7, 4, 1.4, LEVELS, FLUX, make_velocity("linear", 0.5), segregated, S=1.5
    )
    semi.band = semi.band_for(scale, EVERY) if band is None else band
    t = semi.tables

    def data():  # the elements never straddle x = 0.6 or z = 0.5 (coarse grid lines)
        xc, zc = semi.x0 + 0.5 * semi.hx, semi.z0 + 0.5 * semi.hz
        return np.where((xc < 0.6) & (zc < 0.5), 1.0, 0.0)[:, None] * t.one[None, :]

    for _ in range(LEVELS):
        semi.adapt(
            np.maximum(
                marks_from_indicator_2d(semi, jump_indicator_2d(semi, data()), 0.02, 0.005), 0
            ),
            data(),
        )
    return semi, np.ascontiguousarray(data())


class _ShockInFinest(Callback):
    """After every step, before the adaptation: the faces across which the mean jumps by more
    than 0.3 (the shocks; the smeared front's own faces) and whether both sides are finest."""

    def __init__(self, semi):
        self.semi = semi
        self.escaped = 0
        self.seen = 0

    def after_step(self, state, U_old):
        s = self.semi
        m = state.U @ s.tables.mean
        big = np.abs(m[s._hi] - m[s._lo]) > 0.3
        fine = (s.tree.level[s._lo] == LEVELS) & (s.tree.level[s._hi] == LEVELS)
        self.seen += int(big.any())
        self.escaped += int(np.count_nonzero(big & ~fine))
        return False


def run(p: int, limiter: str, integrator: str, band: int | None):
    scale = CFL * step_factor(integrator, p)
    semi, U0 = front(p, scale, band)
    dt = scale * semi.stable_dt()

    def marks(semi, U):
        return marks_from_indicator_2d(semi, jump_indicator_2d(semi, U), 0.02, 0.005)

    check = _ShockInFinest(semi)
    adapt = AdaptCallback(semi, marks, EVERY, dt)
    m0 = mass(semi, U0)
    lim = semi.limiter(limiter)
    st = integrate(U0, 0.0, 0.5, dt, semi.rhs, lim, integrator, [check, adapt])
    return semi, check, adapt, st, m0


@pytest.mark.parametrize(
    "p, limiter, integrator",
    [(1, "venkat_fused", "ssprk3"), (1, "venkat", "ssprk3_2"), (0, "bounds", "ssprk3")],
)
def test_moving_shock_stays_in_the_finest_elements_between_adaptations(p, limiter, integrator):
    """``every = 16``: the band of ``band_for`` keeps the front in the finest elements at every
    step; the species-1 balance closes to 1e-12 and the means stay in [0, 1]."""
    semi, check, adapt, st, m0 = run(p, limiter, integrator, None)
    assert semi.band > 1 and adapt.adaptations >= 3 and check.seen > 0
    assert check.escaped == 0
    m = mass(semi, st.U)
    assert abs(m - m0 - st.inflow_integral) <= 1e-12 * m0
    means = st.U @ semi.tables.mean
    assert means.min() >= -1e-13 and means.max() <= 1 + 1e-13


def test_one_neighbour_band_lets_the_shock_escape_at_every_16():
    """The control: the band of one neighbour (what ``every = 2`` needs) is too narrow here
    (p = 0: the largest steps, the front crosses 4 of the finest elements between adaptations;
    at p = 1 the front's own smeared width covered it in this run)."""
    _, check, *_ = run(0, "bounds", "ssprk3", 1)
    assert check.escaped > 0


def test_band_is_one_for_the_default_every():
    semi, _ = front(1)
    assert semi.band_for(CFL * step_factor("ssprk3", 1), 2) == 1
    assert semi.band_for(CFL * step_factor("ssprk3", 1), 16) > 1
