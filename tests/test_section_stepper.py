"""The compiled section loop (``dgseg.dg.section_stepper``, ``solver.stepper = "compiled"``)
against the Python loop of ``dg.timestepping.integrate``: whole runs, the same steps, the same
solution to 1e-14, the same stops and records."""

from __future__ import annotations

import numpy as np
import pytest

import dgseg
from dgseg.errors import CaseError
from dgseg.problems import section_case

TOL = 1e-14
#: Bagnold velocity and shear rate (TBT14 (3.12)), with M = 1
BAGNOLD = dict(flow__shear_rate="bagnold", flow__velocity="bagnold", flow__S=None, flow__M=1.0)


def _case(stepper: str, **changes) -> dgseg.Case:
    base = dict(
        flow__alpha=0.5,
        mesh__nx=12,
        mesh__nz=6,
        time__mode="transient",
        time__end=1.5,
        time__steady_tol=1e-8,
        output__every=0.5,
    )
    base.update(changes)
    return section_case(solver__stepper=stepper, **base)


def _both(tmp_path=None, **changes):
    out = []
    for stepper in ("python", "compiled"):
        case = _case(stepper, **changes)
        if tmp_path is None:
            out.append(dgseg.run(case, write=False, quiet=True))
        else:
            out.append(dgseg.run(case, tmp_path / stepper, quiet=True))
    return out


CASES = [
    dict(solver__order=0, solver__integrator="ssprk10_2"),
    dict(solver__order=0, solver__integrator="ssprk3"),
    dict(solver__order=1, solver__limiter="venkat_fused", solver__integrator="ssprk3_2"),
    dict(solver__order=1, solver__limiter="venkat", solver__integrator="ssprk3"),
    dict(solver__order=1, solver__limiter="bounds", solver__integrator="ssprk5_2"),
    dict(solver__order=2, solver__limiter="venkat_fused", solver__integrator="ssprk3"),
    dict(solver__order=2, solver__limiter="venkat", solver__integrator="ssprk4_3"),
    dict(solver__order=0, solver__integrator="ssprk10_2", **BAGNOLD),
    dict(
        solver__order=1,
        solver__limiter="venkat_fused",
        solver__integrator="ssprk3_2",
        **BAGNOLD,
    ),
    dict(
        solver__order=2,
        solver__limiter="venkat",
        solver__integrator="ssprk3",
        **BAGNOLD,
    ),
]


@pytest.mark.parametrize("changes", CASES, ids=lambda c: "-".join(str(v) for v in c.values()))
def test_compiled_loop_equals_python_loop(changes):
    """Same steps, RHS count, final time and balance; coefficients equal to 1e-14."""
    a, b = _both(**changes)
    sa, sb = a.summary, b.summary
    assert sb["steps"] == sa["steps"] >= 5
    assert sb["rhs_evaluations"] == sa["rhs_evaluations"]
    assert sb["final_time"] == pytest.approx(sa["final_time"], abs=1e-14)
    assert sb["steady"] == sa["steady"]
    assert np.abs(b.U - a.U).max() <= TOL
    assert sb["mass_final"] == pytest.approx(sa["mass_final"], rel=1e-13)
    assert sb["boundary_inflow"] == pytest.approx(sa["boundary_inflow"], rel=1e-13)
    assert sb["mass_balance"] < 1e-12


def test_steady_stop_is_the_same_step():
    """Run to the steady state (tolerance 1e-6): the compiled loop stops at the step the
    Python loop's SteadyStateCallback stops at, with the same residual."""
    a, b = _both(
        solver__order=1,
        solver__limiter="venkat_fused",
        solver__integrator="ssprk3_2",
        time__end=20.0,
        time__steady_tol=1e-6,
        output__every=20.0,
    )
    assert a.summary["steady"] and b.summary["steady"]
    assert b.summary["steps"] == a.summary["steps"]
    assert b.summary["steady_rate"] == pytest.approx(a.summary["steady_rate"], rel=1e-10)
    assert np.abs(b.U - a.U).max() <= TOL


def test_written_series_is_the_same(tmp_path):
    """With outputs: the loop lands on the output times and saves the same steps."""
    import h5py

    a, b = _both(tmp_path, solver__order=1, solver__limiter="venkat_fused")
    assert b.summary["saved_steps"] == a.summary["saved_steps"] == 4
    with h5py.File(a.paths["h5"]) as fa, h5py.File(b.paths["h5"]) as fb:
        for key in fa["raw"]:
            ua = fa[f"raw/{key}/coefficients"][()]
            ub = fb[f"raw/{key}/coefficients"][()]
            assert np.abs(ua - ub).max() <= TOL


def test_short_chunks_change_nothing():
    """Returning to Python every 3 steps gives the same run as chunks to the callback times."""
    from dgseg.dg.fields import project_initial
    from dgseg.dg.section_stepper import integrate_section
    from dgseg.runs.compose import build_semidiscretisation, initial_profile

    case = _case("compiled", solver__order=1, solver__limiter="venkat")
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, initial_profile(case))
    dt = 0.9 * semi.stable_dt()
    runs = [
        integrate_section(semi, "venkat", U0, 0.0, 0.7, dt, "ssprk3", chunk=c) for c in (3, 10_000)
    ]
    assert runs[0].step == runs[1].step
    assert runs[0].t == runs[1].t == pytest.approx(0.7)
    assert np.array_equal(runs[0].U, runs[1].U)


@pytest.mark.parametrize(
    "changes",
    [
        dict(solver__integrator="ck2n54"),
        dict(solver__limiter="tvb"),
        dict(solver__dt="local"),
        dict(mesh__levels=1),
    ],
)
def test_compiled_stepper_refuses_what_it_does_not_run(changes):
    with pytest.raises(CaseError, match="solver.stepper"):
        _case("compiled", solver__order=1, **changes)


def test_p0_takes_one_face_point_where_exact():
    """At p = 0 the compiled loop runs the lean section (one face point) for the linear shear
    with homogeneous inflow, and the full one for the Bagnold profile (section_lean refuses)."""
    from dgseg.dg.section_stepper import SectionStepper
    from dgseg.runs.compose import build_semidiscretisation

    lean = SectionStepper(
        build_semidiscretisation(_case("compiled", solver__order=0)), "venkat", "ssprk3"
    )
    full = SectionStepper(
        build_semidiscretisation(_case("compiled", solver__order=0, **BAGNOLD)), "venkat", "ssprk3"
    )
    assert lean.lean and not full.lean
    assert lean.fargs[0].shape[1] == 1 and full.fargs[0].shape[1] == 2  # face points


@pytest.mark.parametrize("limiter", ["none", "venkat"])
def test_unstable_step_stops_at_the_same_step(limiter):
    """Above the stable step the compiled loop stops where the Python loop does (its checks of
    admissibility and balance fire inside the chunk; the Python callbacks raise the error)."""
    from dgseg.dg.timestepping import SolverDiverged

    msgs = []
    for stepper in ("python", "compiled"):
        case = _case(stepper, solver__order=1, solver__limiter=limiter, solver__cfl=6.0)
        with pytest.raises(SolverDiverged) as err:
            dgseg.run(case, write=False, quiet=True)
        msgs.append(str(err.value))
    assert msgs[0] == msgs[1]
