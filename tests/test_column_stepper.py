"""The compiled column loops (``dgseg/dg/column_stepper.py``, ``dgseg/dg/adaptive_stepper.py``).

* ``column_stepper``: the whole time loop of a column run in numba, callbacks between chunks.
  It calls the kernels the Python loop calls, so a run must give the Python loop's answer bit
  for bit (same steps, same coefficients): uniform and normally graded fills, p = 0..3,
  every limiter it covers, constant and Bagnold S, with saved outputs and a steady stop, on the
  uniform and the adaptive column.
* ``adaptive_stepper``: the adaptive column with its adaptations compiled as well; the same
  meshes as ``dg/adapt.py`` and the same coefficients to round-off, mass to 1e-12 and bounds
  at every saved state, with a wider buffer too.
"""

from __future__ import annotations

import numpy as np
import pytest

import dgseg
from dgseg.dg import adaptive_stepper, column_stepper
from dgseg.dg.fields import initial_adapted, mass
from dgseg.dg.timestepping import step_factor
from dgseg.problems import column_case
from dgseg.runs.compose import build_semidiscretisation, initial_profile
from dgseg.runs.transient import adapt_marks, output_aligned_step


def _both(case, **kw) -> tuple[dgseg.Result, dgseg.Result]:
    """The case with the Python loop, then with the compiled one."""
    out = []
    try:
        for on in (False, True):
            column_stepper.set_enabled(on)
            if "outdir" in kw:
                kw = {**kw, "outdir": kw["outdir"] / ("compiled" if on else "python")}
            out.append(dgseg.run(case, quiet=True, **kw))
    finally:
        column_stepper.set_enabled(True)
    return out[0], out[1]


def _assert_same(a: dgseg.Result, b: dgseg.Result) -> None:
    assert a.summary["steps"] == b.summary["steps"]
    assert a.summary["final_time"] == b.summary["final_time"]
    assert a.U.shape == b.U.shape
    assert np.array_equal(a.U, b.U), np.abs(a.U - b.U).max()
    assert a.summary["mass_balance"] == b.summary["mass_balance"]


BAGNOLD = {
    "flow__shear_rate": "bagnold",
    "flow__velocity": "bagnold",
    "flow__M": 0.1,
    "flow__S": None,
    "flow__alpha": None,
    "mixture__size_ratio": 1.26,
    "mixture__density_ratio": 0.5,
    "mixture__a": 3.0,
}


@pytest.mark.parametrize("p", [0, 1, 2, 3])
@pytest.mark.parametrize("limiter", ["bounds", "venkat", "tvb"])
@pytest.mark.parametrize("fill", ["uniform", "normally-graded"])
def test_compiled_column_loop_is_the_python_loop(p, limiter, fill):
    """Bit for bit, with three saves on the way (the chunks end there)."""
    case = column_case(
        initial__kind=fill,
        initial__phi=0.4,
        mesh__nz=60,
        solver__order=p,
        solver__limiter=limiter,
        solver__tvb_M=10.0,
        time__end=0.6,
        output__every=0.2,
    )
    a, b = _both(case, write=False)
    _assert_same(a, b)


@pytest.mark.parametrize("p", [1, 2])
def test_compiled_column_loop_bagnold(p):
    """A z-dependent S (Bagnold, TBT14 (3.12)) goes through the same kernels."""
    case = column_case(
        **BAGNOLD, mesh__nz=40, solver__order=p, solver__limiter="venkat", time__end=0.5
    )
    a, b = _both(case, write=False)
    _assert_same(a, b)


def test_compiled_column_loop_stops_steady_as_python(tmp_path):
    """A column that segregates fully stops at the same step by the steady test, and writes
    the same saved steps."""
    case = column_case(
        mesh__nz=30,
        solver__order=1,
        solver__limiter="venkat",
        time__end=20.0,
        time__steady_tol=1e-6,
        output__every=0.5,
    )
    a, b = _both(case, write=True, outdir=tmp_path)
    assert a.summary["steady"] and b.summary["steady"]
    assert b.summary["final_time"] < case.time.end
    _assert_same(a, b)
    assert a.summary["saved_steps"] == b.summary["saved_steps"] > 2


@pytest.mark.parametrize("p", [1, 2])
def test_compiled_loop_adaptive_column_is_the_python_loop(p):
    """Between the adaptations of ``[mesh] levels`` the compiled loop steps; same bits."""
    case = dgseg.Case.from_toml("cases/column-graded-adaptive.toml").replace(
        {"mesh.levels": 3, "solver.order": p, "time.end": 0.4, "output.every": 0.1}
    )
    a, b = _both(case, write=False)
    _assert_same(a, b)
    assert a.summary["elements_max"] == b.summary["elements_max"]


def test_stepper_for_refuses_what_it_does_not_cover():
    """Other integrators, the sub-cell limiter and the local step take the Python loop."""
    for changes in (
        {"solver__integrator": "ssprk10_4"},
        {"solver__limiter": "subcell"},
    ):
        case = column_case(**changes)
        semi = build_semidiscretisation(case)
        assert column_stepper.stepper_for(semi, case.solver) is None
    case = column_case()
    semi = build_semidiscretisation(case)
    assert column_stepper.stepper_for(semi, case.solver, step_size=lambda U, t: 1.0) is None
    assert column_stepper.stepper_for(semi, case.solver) is not None


# ------------------------------------------------------------------------ adaptive_stepper


def _adaptive(case):
    semi = build_semidiscretisation(case)
    U0 = initial_adapted(semi, initial_profile(case), adapt_marks(case))
    p = case.solver.order
    dt = output_aligned_step(
        case.solver.cfl * step_factor("ssprk3", p) * semi.stable_dt(), case.output.every
    )
    return semi, U0, dt


@pytest.mark.parametrize("p,limiter", [(0, "bounds"), (1, "venkat"), (2, "venkat"), (3, "tvb")])
def test_compiled_adaptation_matches_adapt_py(p, limiter):
    """Same meshes as ``dg/adapt.py`` (the same trees at the end), coefficients to round-off."""
    case = dgseg.Case.from_toml("cases/column-graded-adaptive.toml").replace(
        {"mesh.levels": 4, "solver.order": p, "solver.limiter": limiter, "time.end": 0.5}
    )
    ref = dgseg.run(case, write=False, quiet=True)
    semi, U0, dt = _adaptive(case)
    a = case.adapt
    out = adaptive_stepper.run_adaptive(
        semi, U0, 0.0, case.time.end, dt, limiter=limiter, refine=a.refine,
        coarsen=a.coarsen, every=a.every,
    )  # fmt: skip
    assert out.steps == ref.summary["steps"]
    assert semi.tree.same_as(ref.semi.tree)
    assert out.elements_max == ref.summary["elements_max"]
    np.testing.assert_allclose(out.U, ref.U, rtol=0, atol=1e-10)


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("buffer", [1, 3])
def test_compiled_adaptation_mass_and_bounds(p, buffer):
    """Mass to 1e-12 and the check-point values in [0, 1] at every saved state, with the
    adaptation interval of the buffer (``safe_every``); the shocks stay resolved."""
    case = dgseg.Case.from_toml("cases/column-graded-adaptive.toml").replace(
        {"mesh.levels": 5, "solver.order": p, "time.end": 0.6}
    )
    semi, U0, dt = _adaptive(case)
    m0 = mass(semi, U0)
    every = adaptive_stepper.safe_every(p, buffer, case.solver.cfl)
    out = adaptive_stepper.run_adaptive(
        semi, U0, 0.0, case.time.end, dt, refine=0.02, coarsen=0.005, every=every,
        buffer=buffer, save_every=0.1,
    )  # fmt: skip
    assert out.stop_reason == ""
    assert len(out.saved) == 6
    assert out.adaptations >= out.steps // every
    for _, U, tree in out.saved:
        semi.set_tree(tree)
        assert abs(mass(semi, U) - m0) <= 1e-12 * m0
        vals = U @ semi.tables.Vc.T
        assert vals.min() >= -1e-12 and vals.max() <= 1.0 + 1e-12
    assert semi.tree.level.max() == 5  # the shocks keep the finest level
    assert semi.n < 20 * 2**5 // 2  # and the flat parts stay coarse


# ------------------------------------------------------------------------------ lts_column


def _graded_adaptive(p: int, levels: int, refine: float):
    case = column_case(
        initial__kind="normally-graded", initial__phi=0.5, mesh__nz=20, mesh__levels=levels,
        solver__order=p, solver__limiter="bounds", time__end=0.5, output__every=0.5,
        adapt__refine=refine, adapt__coarsen=refine / 4,
    )  # fmt: skip
    semi = build_semidiscretisation(case)
    U0 = initial_adapted(semi, initial_profile(case), adapt_marks(case))
    dt = 0.9 * step_factor("ssprk3", p) * semi.stable_dt()
    return semi, U0, dt


@pytest.mark.parametrize("p", [1, 2])
def test_lts_without_subcycling_is_the_adaptive_stepper(p):
    """K = 0 (one group) is the plain step with an adaptation after every step: the compiled
    adaptive loop with ``every = 1`` gives the same meshes and coefficients to round-off."""
    from dgseg.dg import lts_column

    semi, U0, dt = _graded_adaptive(p, 4, 0.01)
    a = lts_column.run_lts(semi, U0, 0.0, 0.5, dt, K=0, refine=0.01, coarsen=0.0025)
    tree_a = semi.tree
    semi2, U02, _ = _graded_adaptive(p, 4, 0.01)
    dt2 = 0.5 / a.steps
    b = adaptive_stepper.run_adaptive(
        semi2, U02, 0.0, 0.5, dt2, limiter="bounds", refine=0.01, coarsen=0.0025, every=1,
        buffer=3,
    )  # fmt: skip
    assert b.steps == a.steps
    assert tree_a.same_as(semi2.tree)
    np.testing.assert_allclose(a.U, b.U, rtol=0, atol=1e-11)


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("K", [2, 4])
def test_lts_mass_bounds_and_accuracy(p, K):
    """Subcycled levels with refluxing: mass to 1e-12, check-point values in [0, 1], the
    finest level kept at the shocks, and the error within 50% of the global step's (the coarse
    traces are interpolated linearly in time across a level interface)."""
    from dgseg.dg import lts_column

    buffer = 2**K  # one smallest element per step at most (cfl coefficient <= 1/3 for p >= 1)
    semi, U0, dt = _graded_adaptive(p, 5, 0.01)
    m0 = mass(semi, U0)
    out = lts_column.run_lts(
        semi, U0, 0.0, 0.5, dt, K=K, refine=0.01, coarsen=0.0025, buffer=buffer
    )
    assert out.stop_reason == ""
    assert abs(mass(semi, out.U) - m0) <= 1e-12 * m0
    vals = out.U @ semi.tables.Vc.T
    assert vals.min() >= -1e-12 and vals.max() <= 1.0 + 1e-12
    assert semi.tree.level.max() == 5
    res = dgseg.Result({}, U=out.U, semi=semi)
    exact = dgseg.exact.column_solution
    flux = dgseg.physics.SegregationFlux(2.0)
    z = np.linspace(0.0, 1.0, 4001)[1:-1]
    err = np.abs(res.phi_at_points(None, z) - exact(0.5, z, 1.0, flux, 0.5, "normally-graded"))
    semi2, U02, _ = _graded_adaptive(p, 5, 0.01)
    g = adaptive_stepper.run_adaptive(
        semi2, U02, 0.0, 0.5, 0.5 / (out.steps * 2**K), limiter="bounds", refine=0.01,
        coarsen=0.0025, every=2**K, buffer=buffer,
    )  # fmt: skip
    res2 = dgseg.Result({}, U=g.U, semi=semi2)
    err2 = np.abs(res2.phi_at_points(None, z) - exact(0.5, z, 1.0, flux, 0.5, "normally-graded"))
    assert err.mean() <= 1.5 * err2.mean()


def test_lts_refuses_a_macro_step_beyond_the_buffer():
    from dgseg.dg import lts_column

    semi, U0, dt = _graded_adaptive(1, 3, 0.01)
    with pytest.raises(ValueError, match="buffer"):
        lts_column.run_lts(semi, U0, 0.0, 0.5, dt, K=4, buffer=3)
