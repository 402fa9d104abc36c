"""Sub-cell shock capturing (``solver.limiter = "subcell"``, ``dgseg/dg/subcell.py``).

Against exact solutions: at the same mesh p = 2 and p = 3 are at least as accurate as p = 1 on
the shocked columns and the figure-2 section (both routes); phi stays in [0, 1] and the
species-1 balance closes to 1e-12; the smooth column keeps order p + 1; a section, a Bagnold
section and the x-marching steady mode reach their steady tolerance, the 80 x 40 section at
p = 1 and 2 too (the near-bound part of the weight).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import dgseg
from dgseg import problems as P
from dgseg.dg import subcell
from dgseg.dg.fields import project_initial
from dgseg.dg.subcell import SubcellBlend, step_factor
from dgseg.dg.tables import subcell_tables, tables_1d, tables_2d, tables_2d_lobatto_faces
from dgseg.dg.timestepping import integrate
from dgseg.runs.compose import build_semidiscretisation, make_limiter

CASES = Path(__file__).parents[1] / "cases"
PHI0 = 0.3 + 0.05 * math.sqrt(2.0)  # irrational: the final interface is never an element face


def _in_bounds_and_conservative(summary: dict) -> None:
    assert summary["phi_min"] >= -1e-13 and summary["phi_max"] <= 1.0 + 1e-13, summary
    assert summary["mass_balance"] < 1e-12, summary["mass_balance"]


# ---------------------------------------------------------------------------- tables


@pytest.mark.parametrize("p", [1, 2, 3])
@pytest.mark.parametrize("dim", [1, 2])
def test_subcell_tables_conserve_the_mean_and_give_the_traces(p: int, dim: int) -> None:
    """Mean of ``Q r`` is ``sum w r`` (Lobatto exact for the interpolant); P's end rows are the
    element traces, and the modal table maps the constant 1 to the first mode only."""
    st = subcell_tables(p, dim)
    t = tables_1d(p) if dim == 1 else tables_2d(p)
    w = st.weights if dim == 1 else np.outer(st.weights, st.weights).ravel()
    r = np.random.default_rng(p).random(st.P.shape[0])
    assert abs(t.mean @ (st.Q @ r) - w @ r) < 1e-14
    if dim == 1:
        np.testing.assert_allclose(st.P[0], t.Tlo, atol=1e-14)
        np.testing.assert_allclose(st.P[-1], t.Thi, atol=1e-14)
    else:
        tl = tables_2d_lobatto_faces(p)
        n = p + 1
        np.testing.assert_allclose(st.P[:n], tl.TW, atol=1e-14)  # a = 0: the west face
        np.testing.assert_allclose(st.P[::n], tl.TS, atol=1e-14)  # c = 0: the south face
    e0 = np.zeros(st.P.shape[0])
    e0[0] = 1.0
    np.testing.assert_allclose(st.modal @ t.one, e0, atol=1e-13)


def test_step_factor_keeps_the_smallest_sub_cell_inside_its_cfl() -> None:
    """1 for p <= 2; 7/12 at p = 3 with alpha_max = 1 (w_0 = 1/12 against the DG 1/7)."""
    assert step_factor(1, 1.0) == 1.0 and step_factor(2, 1.0) == pytest.approx(1.0)
    assert step_factor(3, 1.0) == pytest.approx(7.0 / 12.0)
    assert step_factor(3, 0.5) == 1.0


@pytest.mark.parametrize("bounds", [False, True])
def test_indicator_flags_a_jump_and_leaves_smooth_data_alone(bounds: bool, monkeypatch) -> None:
    """alpha in [0, alpha_max]; about alpha_max in the element holding a jump (the logistic
    approaches it), at least half that beside it, 0 where the data are linear or constant
    (away from 0 and 1 for the bounds part); alpha_max in the pure region by the near-bound
    part, 0 there without it; with the bounds part (``subcell.BOUNDS``, off by default) 1 in a
    linear element that reaches 0 and half that beside it."""
    monkeypatch.setattr(subcell, "BOUNDS", bounds)
    case = P.column_case(mesh__nz=20, solver__order=3, solver__limiter="subcell")
    semi = build_semidiscretisation(case)
    blend = semi.subcell
    assert isinstance(blend, SubcellBlend)
    U = project_initial(semi, lambda z: np.where(z > 0.512, 1.0, 0.05 + 0.3 * z))
    a = blend.alpha(U)
    assert a.min() >= 0.0 and a.max() <= case.solver.subcell_alpha_max
    assert a[10] > 0.99 * case.solver.subcell_alpha_max
    assert a[9] >= 0.5 * a[10] and a[11] >= 0.5 * a[10]
    assert np.all(a[:8] == 0.0)
    assert np.all(a[13:] == case.solver.subcell_alpha_max)  # mean 1: the near-bound part
    blend.near_c = 0.0
    assert np.all(blend.alpha(U)[13:] == 0.0)
    blend.near_c = subcell.NEAR_BOUND_C
    a = blend.alpha(project_initial(semi, lambda z: np.where(z > 0.512, 1.0, 0.3 * z)))
    if bounds:
        assert a[0] == pytest.approx(1.0) and a[1] == pytest.approx(0.5)
        assert np.all(a[2:8] == 0.0)
    else:
        assert np.all(a[:8] == 0.0)


def test_near_bound_part_is_the_smoothstep_of_the_distance_of_the_mean() -> None:
    """The near-bound weight ``s(2 - 2 d / m0)`` with ``m0 = NEAR_BOUND_C h**(p + 1)``: on
    constant elements (the modal indicator is 0 there) alpha_max for d <= m0 / 2, s(1/2) = 1/2
    at d = 3 m0 / 4, 0 from d = m0 on, the same at either bound."""
    case = P.column_case(mesh__nz=20, solver__order=1, solver__limiter="subcell")
    semi = build_semidiscretisation(case)
    m0 = subcell.NEAR_BOUND_C * semi.h**2
    d = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 2.0]) * m0
    means = np.concatenate([d, 1.0 - d, [0.5] * 8])
    U = np.outer(means, semi.tables.one)  # constant elements: the mode coefficients of 1
    a = semi.subcell.alpha(U)
    want = np.array([1.0, 1.0, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(a[:6], want, atol=1e-12)
    np.testing.assert_allclose(a[6:12], want, atol=1e-12)
    assert np.all(a[12:] == 0.0)


# ---------------------------------------------------------------------------- shocked columns


@pytest.mark.parametrize(
    "kind, k, phi, t",
    [
        ("uniform", 0.1, PHI0, 0.5 * (PHI0 + (1 - PHI0) * 0.1)),
        ("uniform", 10.0, PHI0, 0.5 * (PHI0 + (1 - PHI0) * 10.0)),
        ("normally-graded", 2.0, 0.4, 0.5),
    ],
    ids=["small-k", "large-k", "graded-fan"],
)
def test_higher_order_is_at_least_as_accurate_as_p1_on_shocked_columns(kind, k, phi, t) -> None:
    """On 100 elements p = 2 and p = 3 with subcell (what the default ``auto`` gives there) have
    an L1 error at most that of p = 1, with subcell and with the smooth limiter (the default at
    p = 1, and the old default at every p, under which p = 2, 3 lost to p = 1).
    The uniform columns are compared at half the time the two shocks take to meet.

    Measured (L1, venkat p = 1; subcell p = 1, 2, 3): small k 6.9e-3; 5.8e-3, 4.0e-3, 4.0e-3;
    large k 7.5e-3; 4.7e-3, 3.3e-3, 2.4e-3; graded 5.9e-3; 5.6e-3, 3.6e-3, 3.8e-3.
    """
    e1_venkat = P.column_error(kind, k, phi, t, 100, 1, "venkat")[1]
    errs = {}
    for p in (1, 2, 3):
        res, errs[p] = P.column_error(kind, k, phi, t, 100, p, "subcell" if p == 1 else "auto")
        assert res.case.solver.limiter == "subcell"
        _in_bounds_and_conservative(res.summary)
    for p in (2, 3):
        assert errs[p] <= errs[1], errs
        assert errs[p] <= e1_venkat, (errs, e1_venkat)


# ---------------------------------------------------------------------------- smooth column


@pytest.mark.parametrize("p", [1, 2, 3])
def test_smooth_column_keeps_order_p_plus_1(p: int) -> None:
    """The smooth column of ``problems.smooth_run`` with subcell: observed order between the
    two finest meshes above p + 0.5 (measured 2.22, 3.19, 4.83 at p = 1, 2, 3; 2.16, 3.35, 4.94
    with the bounds limiter alone), and on the finest mesh no element blended but those the
    near-bound part makes FV (means within m0 of 0 or 1)."""
    _, meshes, cfl = P.SMOOTH_SEQUENCES[p]
    errs = []
    for nz in meshes:
        case = P.column_case(
            mixture__size_ratio=P.SMOOTH_K,
            mesh__nz=nz,
            solver__order=p,
            solver__limiter="subcell",
            solver__cfl=cfl,
            time__end=P.SMOOTH_T_END,
        )
        semi = build_semidiscretisation(case)
        U0 = project_initial(semi, P.smooth_phi_initial)
        dt = cfl * semi.stable_dt()
        st = integrate(U0, 0.0, P.SMOOTH_T_END, dt, semi.rhs, make_limiter(case, semi), "ssprk3")
        res = dgseg.Result({}, U=st.U, semi=semi, case=case)
        errs.append(P.l1_error_column(res, P.smooth_exact))
    orders = P.observed_orders(1.0 / np.array(meshes), errs)
    assert orders[-1] > p + 0.5, (errs, orders)
    blend = semi.subcell
    assert np.all(blend.alpha(st.U)[blend.near_bound(st.U) == 0.0] == 0.0)


# ---------------------------------------------------------------------------- sections


def test_section_reaches_its_steady_state_and_p3_beats_p1() -> None:
    """Figure 2(a) with basal slip on 20 x 10 from the fill: with subcell p = 1, 2, 3 stop at
    their steady tolerance 1e-8 (the smooth limiter at p = 3 does not by t = 20), stay in
    [0, 1], conserve, and the error falls with p against the exact steady state (measured
    4.30e-2, 3.76e-2, 2.72e-2); p = 3 is also below p = 1 with the smooth limiter (3.4e-2)."""
    errs = {}
    for p in (1, 2, 3):
        res, errs[p] = P.section_error(p, "subcell")
        assert res.summary["steady"], (p, res.summary["steady_rate"])
        _in_bounds_and_conservative(res.summary)
    assert errs[3] <= errs[2] <= errs[1], errs
    assert errs[3] <= P.section_error(1, "venkat")[1], errs


def test_section_80x40_reaches_its_steady_state_at_p1_and_p2() -> None:
    """Figure 2(a) with basal slip on 80 x 40, time stepping from the fill: with the near-bound
    part of the weight p = 1 and p = 2 stop at steady_tol = 1e-8 (without it the residual
    stalls at 8e-7 and 7e-6 in an almost pure element that the bounds limiter clips; measured
    t = 1.96 and 1.98), in [0, 1], conservative; p = 2 is more accurate than p = 1 and than
    venkat p = 1 on the same mesh (measured L1 1.17e-2, with the section's bounds part,
    against 1.36e-2 and 1.235e-2, the latter from ``benchmarks/subcell_compare.py``)."""
    errs = {}
    for p in (1, 2):
        res, errs[p] = P.section_error(p, "subcell", "transient", 80, 40)
        assert res.summary["steady"], (p, res.summary["steady_rate"])
        _in_bounds_and_conservative(res.summary)
    assert errs[2] <= errs[1] and errs[2] <= 1.24e-2, errs


def test_marching_steady_mode_gains_from_subcell() -> None:
    """The x-marching steady mode (``time.mode = "steady"``, ``PsiMarch1D``) with the default
    limiter (``auto``: subcell there) on 20 x 10: p = 2 and p = 3 at most the error of p = 1
    with the smooth limiter (measured 3.1e-2, 2.3e-2 against 3.3e-2), in bounds."""
    e1 = P.section_error(1, "venkat", "steady")[1]
    for p in (2, 3):
        res, e = P.section_error(p, "auto", "steady")
        assert res.case.solver.limiter == "subcell"
        assert e <= e1, (p, e, e1)
        assert res.summary["phi_min"] >= -1e-13 and res.summary["phi_max"] <= 1 + 1e-13


def test_bagnold_section_converges_with_subcell() -> None:
    """Figure 2(e) (Bagnold velocity and shear rate, homogeneous inflow) on 24 x 10 at p = 2:
    steady by its tolerance, in [0, 1], conservative; the steady mode runs in bounds too."""
    base = dgseg.Case.from_toml(CASES / "fig2e-homogeneous-bagnold.toml")
    changes = {
        "mesh.nx": 24,
        "mesh.nz": 10,
        "solver.order": 2,
        "solver.limiter": "subcell",
        "time.steady_tol": 1e-8,
        "time.end": 40.0,
        "output.every": 40.0,
    }
    res = dgseg.run(base.replace(changes), write=False, quiet=True)
    assert res.summary["steady"], res.summary["steady_rate"]
    _in_bounds_and_conservative(res.summary)
    res = dgseg.run(base.replace(changes | {"time.mode": "steady"}), write=False, quiet=True)
    assert res.summary["phi_min"] >= -1e-13 and res.summary["phi_max"] <= 1 + 1e-13


@pytest.mark.parametrize("scene", ["z", "xz"])
def test_blended_rhs_is_the_same_on_both_backends_and_conserves(scene: str) -> None:
    """The blend on top of the numba and of the numpy DG right-hand side agrees to 1e-13 of its
    largest entry, and the rate of the total mass is the boundary inflow rate (the blend moves
    no mass) although alpha differs from element to element."""
    from dgseg.dg import kernels
    from dgseg.dg.fields import mass

    if scene == "z":
        case = P.column_case(mesh__nz=30, solver__order=2, solver__limiter="subcell")
    else:
        case = P.section_case(mesh__nx=9, mesh__nz=7, solver__order=3, solver__limiter="subcell")
    semi = build_semidiscretisation(case)
    U = project_initial(semi, lambda z: np.where(z > 0.52, 0.9, 0.1 + 0.2 * z))
    rng = np.random.default_rng(1)
    U = U + 0.01 * rng.standard_normal(U.shape)  # x-dependent too, alpha varies
    out, rate = semi.rhs(U)
    a = semi.subcell.last_alpha
    assert a.max() > 0.5 and np.any(a == 0.0)
    with kernels.use_backend("numpy"):
        ref = build_semidiscretisation(case)
    out_np, rate_np = ref.rhs(U)
    np.testing.assert_allclose(out, out_np, rtol=0, atol=1e-13 * np.abs(out_np).max())
    assert rate == pytest.approx(rate_np, abs=1e-13)
    dmass = (mass(semi, U + 1e-6 * out) - mass(semi, U)) / 1e-6
    assert dmass == pytest.approx(rate, abs=1e-9)


#: the cases the default is resolved on, without their limiter key
DEFAULT_BASES = {
    "column": lambda: P.column_case(),
    "section": lambda: P.section_case(),
    "fig2e-steady": lambda: dgseg.Case.from_toml(
        Path(__file__).parents[1] / "cases" / "fig2e-steady.toml"
    ),
}


@pytest.mark.parametrize(
    "base, changes, expected",
    [
        ("column", {}, "subcell"),
        ("column", {"solver.order": 1}, "venkat"),  # within 10 %, and the compiled column loop
        ("section", {"time.mode": "steady"}, "subcell"),  # the x-marching steady mode
        ("section", {}, "venkat"),  # the time-stepped section: figure 2(e) at p = 2
        ("fig2e-steady", {}, "venkat"),  # the Bagnold shear rate, x-march
        ("column", {"mesh.levels": 2}, "venkat"),  # adapted meshes have no blend yet
        ("section", {"solver.stepper": "compiled"}, "venkat"),
        ("column", {"flow.D": 1e-3}, "bounds"),  # diffusion: a slope limiter biases the layers
        ("column", {"solver.dt": "local"}, "venkat"),
        ("column", {"solver.limiter": "bounds"}, "bounds"),  # a given limiter is kept
    ],
)
def test_default_limiter_is_subcell_where_it_was_measured_to_win(base, changes, expected) -> None:
    """``solver.limiter = "auto"`` (the default, docs/numerics.md *Which limiter by default*)
    resolves by p, scene, mode and shear rate, and the resolved name is what the case (and its
    JSON) holds.  Every case is at p = 2 unless the changes say otherwise."""
    raw = DEFAULT_BASES[base]().data["_input"]
    raw["solver"].pop("limiter", None)
    case = dgseg.Case.from_dict(raw).replace({"solver.order": 2} | changes)
    assert case.solver.limiter == expected
    assert case.to_dict()["solver"]["limiter"] == expected


@pytest.mark.parametrize(
    "name, p, nx, nz, venkat_p1",
    [("simple-shear", 2, 80, 40, 1.005e-2), ("basal-slip", 3, 40, 20, 1.971e-2)],
)
def test_subcell_reaches_the_sections_steady_states_at_p_ge_2(name, p, nx, nz, venkat_p1) -> None:
    """The two sections where the blend without its bounds part did not reach a steady state
    (simple shear, the work-precision section, p = 2 on 80 x 40: a residual of 3.9e-4 at
    t = 20; basal slip, p = 3 on 40 x 20: 1.1e-4) stop at steady_tol = 1e-8 with subcell and
    the section's bounds part (``subcell.BOUNDS_SECTION``), in [0, 1]
    and conservative, at most the error of venkat p = 1 on the same mesh (measured: 9.98e-3
    against 1.005e-2 at t = 1.99; 1.635e-2 against 1.971e-2 at t = 2.12; the 1 % allows for
    the rounding of another CPU, not for a worse scheme)."""
    if name == "simple-shear":
        case = P.section_case().replace(
            {"mesh.nx": nx, "mesh.nz": nz, "solver.order": p, "solver.limiter": "subcell"}
            | {"time.end": 20.0}
            | {"time.steady_tol": 1e-8, "output.every": 20.0}
        )
        res = dgseg.run(case, write=False, quiet=True)
        err = P.l1_error_section(case, res)
    else:
        res, err = P.section_error(p, "subcell", "transient", nx, nz)
    assert res.case.solver.limiter == "subcell"
    assert res.summary["steady"], res.summary["steady_rate"]
    _in_bounds_and_conservative(res.summary)
    assert err <= 1.01 * venkat_p1, err
