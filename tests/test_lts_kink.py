"""The kink indicator and the directed buffer of the adaptive column (``adaptive_stepper._marks``,
``lts_column.run_lts(kink=..., directed=True)``): exact on linear data, mass and bounds, and
a smaller error on the graded column, whose fan edges are kinks."""

from __future__ import annotations

import numpy as np
import pytest

import dgseg
from dgseg.dg import adaptive_stepper, lts_column
from dgseg.dg.fields import initial_adapted, mass
from dgseg.dg.timestepping import step_factor
from dgseg.problems import column_case
from dgseg.runs.compose import build_semidiscretisation, initial_profile
from dgseg.runs.transient import adapt_marks

T = 1.0  # the fan's lower edge reaches the wall near t = 1


def _graded(p: int, levels: int, refine: float):
    case = column_case(
        initial__kind="normally-graded", initial__phi=0.5, mesh__nz=50, mesh__levels=levels,
        solver__order=p, solver__limiter="bounds", time__end=T, output__every=T,
        adapt__refine=refine, adapt__coarsen=refine / 4,
    )  # fmt: skip
    semi = build_semidiscretisation(case)
    U0 = initial_adapted(semi, initial_profile(case), adapt_marks(case))
    dt = 0.9 * step_factor("ssprk3", p) * semi.stable_dt()
    return semi, U0, dt


def _l1(semi, U) -> float:
    s, w = np.polynomial.legendre.leggauss(8)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = semi.z0[:, None] + semi.h[:, None] * s[None, :]
    res = dgseg.Result({}, U=U, semi=semi)
    flux = dgseg.physics.SegregationFlux(2.0)
    ex = dgseg.exact.column_solution(T, z.ravel(), 1.0, flux, 0.5, "normally-graded")
    err = np.abs(res.phi_at_points(None, z.ravel()) - ex).reshape(z.shape)
    return float(((err @ w) * semi.h).sum())


def test_kink_indicator_is_zero_on_a_linear_profile_over_mixed_levels():
    """Means of a linear profile on a mesh with levels 0, 1, 2 side by side: the slope change
    of the means vanishes, so only the jump indicator marks (here: nothing above 0.5)."""
    nz = 4
    lv = np.array([0, 1, 1, 2, 2, 2, 2, 1, 1, 0], dtype=np.int64)
    h = (1.0 / nz) / 2.0**lv
    c = np.cumsum(h) - 0.5 * h
    U = np.stack([0.1 + 0.5 * c, np.zeros_like(c)], axis=1)  # mean row = (1, 0)
    mean = np.array([1.0, 0.0])
    marks = adaptive_stepper._marks(U, mean, np.zeros(2), 0, 0.5, 0.0, 1, lv, nz, 1e-12)
    assert (marks == 0).all()
    # a kink (slope 0 -> 2 at c = 0.5) is marked, by the kink indicator alone
    U[:, 0] = np.where(c < 0.5, 0.2, 0.2 + 2.0 * (c - 0.5))
    marks = adaptive_stepper._marks(U, mean, np.zeros(2), 0, 0.5, 0.0, 0, lv, nz, 1e-3)
    assert marks.max() == 1


@pytest.mark.parametrize("p", [1, 2])
def test_lts_kink_directed_mass_bounds_and_error(p):
    """With the kink indicator and the directed buffer: mass to 1e-12, check-point values in
    [0, 1], and a smaller L1 error than the jump indicator alone at the same levels."""
    levels, K, refine = 6, 3, 0.01
    semi, U0, dt = _graded(p, levels, refine)
    m0 = mass(semi, U0)
    out = lts_column.run_lts(
        semi, U0, 0.0, T, dt, K=K, refine=refine, coarsen=refine / 4, buffer=1, kink=3e-4,
        directed=True,
    )  # fmt: skip
    assert out.stop_reason == ""
    assert abs(mass(semi, out.U) - m0) <= 1e-12 * m0
    vals = out.U @ semi.tables.Vc.T
    assert vals.min() >= -1e-12 and vals.max() <= 1.0 + 1e-12
    e_kink = _l1(semi, out.U)
    semi2, U02, _ = _graded(p, levels, refine)
    plain = lts_column.run_lts(
        semi2, U02, 0.0, T, dt, K=K, refine=refine, coarsen=refine / 4, buffer=2**K
    )
    assert e_kink < 0.9 * _l1(semi2, plain.U)


def test_run_adaptive_with_kink_keeps_mass_and_bounds():
    semi, U0, dt = _graded(1, 5, 0.01)
    m0 = mass(semi, U0)
    out = adaptive_stepper.run_adaptive(
        semi, U0, 0.0, T, T / np.ceil(T / dt), limiter="bounds", refine=0.01,
        coarsen=0.0025, every=10, buffer=3, kink=3e-4,
    )  # fmt: skip
    assert out.stop_reason == ""
    assert abs(mass(semi, out.U) - m0) <= 1e-12 * m0
    vals = out.U @ semi.tables.Vc.T
    assert vals.min() >= -1e-12 and vals.max() <= 1.0 + 1e-12
