"""Steady mode (issue 4): x-marching of the psi-form ``phi_x + (-S F(phi))_psi = 0``.

Oracles: the exact steady solutions of ``dgseg.exact`` (linear shear, constant S), the
conservation of the species-1 flux ``int phi dpsi`` along x, the outputs of the time-dependent
route (same JSON keys, same HDF5 layout) and its long-time state.
"""

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
import dgseg.errors
from dgseg.dg.fields import output_mesh
from dgseg.exact import field_xz, steady_solution
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.problems import observed_orders, section_case
from dgseg.runs.compose import build_semidiscretisation
from dgseg.runs.steady import march_x, run_steady, x_quadrature

# k = 1: Gray & Thornton's flux; k = 2: s = 2, a = 1 (S = 1.5 either way)
K_CHANGES = {
    1: {"mixture__flux": "gray-thornton"},
    2: {"mixture__size_ratio": 2.0, "mixture__a": 1.0},
}
LENGTH = {"homogeneous": 1.4, "normally-graded": 2.0}  # past x_s resp. x_full for k = 1, 2


def make_case(inflow, alpha, k, nz, **changes):
    L = LENGTH[inflow]
    return section_case(
        inflow__kind=inflow,
        flow__alpha=alpha,
        mesh__length=L,
        mesh__nz=nz,
        mesh__nx=int(round(L * nz)),
        **K_CHANGES[k],
        **changes,
    )


def l1_error(case, res, n=12):
    """int |phi_h - phi| dx dz, n x n midpoints per element (the exact field has shocks)."""
    semi = res.semi
    s = (np.arange(n) + 0.5) / n
    x = (semi.x0[:, None] + semi.hx * s).ravel()
    z = (semi.z0[:, None] + semi.hz * s).ravel()
    X, Z = np.meshgrid(x, z)
    sol = steady_solution(case.S, SegregationFlux(case.k), case.inflow.phi0, case.inflow.kind)
    ex = field_xz(X, Z, sol, LinearShear(case.flow.alpha))
    return float(np.abs(res.phi_at_points(X, Z) - ex).mean() * semi.length)


@pytest.mark.parametrize("inflow", ["homogeneous", "normally-graded"])
@pytest.mark.parametrize("alpha", [0.0, 0.5])
@pytest.mark.parametrize("k", [1, 2])
def test_steady_mode_converges_to_exact(inflow, alpha, k):
    """L1 error on nz = 10, 20, 40 (hx = 0.1, 0.05, 0.025).

    Default (graded) psi mesh: for alpha = 0.5 the mapped one, for alpha = 0 the mapped one
    with the base rows merged up to 1 / (8 nz) in psi.  Measured (p = 1,
    default smooth limiter; TVD minmod within 15 %): finest errors 0.007-0.034, pairwise orders
    0.62-1.8, overall (nz 10 -> 40) 0.67-1.3.  Shocks are smeared over a fixed number of
    elements, so the L1 error is O(h) asymptotically (order 1) and approaches it from below on
    coarse meshes; a psi-form with a wrong flux (e.g. divided by u) or a wrong map would not
    converge at all (order ~ 0, errors O(0.1)).  Bounds: every pairwise order > 0.5, overall
    order > 0.6, finest error < 0.045.
    """
    errs = []
    for nz in (10, 20, 40):
        case = make_case(inflow, alpha, k, nz)
        res = run_steady(case, write=False, quiet=True)  # graded psi mesh
        assert res.summary["mass_balance"] < 1e-12
        assert res.summary["phi_min"] >= -1e-14 and res.summary["phi_max"] <= 1 + 1e-14
        errs.append(l1_error(case, res))
    orders = observed_orders([1 / 10, 1 / 20, 1 / 40], errs)
    overall = np.log(errs[0] / errs[-1]) / np.log(4.0)
    print(inflow, alpha, k, errs, orders)
    assert np.all(np.diff(errs) < 0), errs
    assert orders.min() > 0.5, orders
    assert overall > 0.6, overall
    assert errs[-1] < 0.045, errs


@pytest.mark.parametrize(("alpha", "S"), [(0.5, -1.5), (1.0, 1.5)])
def test_reversed_segregation_and_plug_flow(alpha, S):
    """S < 0 (s^a < r: species 1 rises; the exact solution is the mirror image) and plug flow
    (alpha = 1, psi = z), homogeneous inflow, k = 2.  Measured: 0.045, 0.025, 0.0092 (S < 0),
    0.032, 0.017, 0.0088 (plug flow); bounds as in the refinement test above."""
    errs = []
    for nz in (10, 20, 40):
        case = make_case("homogeneous", alpha, 2, nz, flow__S=S)
        errs.append(l1_error(case, run_steady(case, write=False, quiet=True)))
    print(alpha, S, errs)
    assert np.all(np.diff(errs) < 0), errs
    assert np.log(errs[0] / errs[-1]) / np.log(4.0) > 0.6, errs
    assert errs[-1] < 0.045, errs


def test_psi_meshes_agree_with_exact():
    """alpha = 0, k = 2, 20 rows: uniform, graded and mapped psi meshes are all within 40 % of
    each other against the exact solution (measured 0.0225, 0.0273, 0.0279; on 40 rows 0.0088,
    0.0104, 0.0106), and the graded mesh needs far fewer x-steps than the mapped one (728 vs
    2829; 1737 vs 11312 on 40 rows: the mapped base element is hz**2 wide)."""
    case = make_case("homogeneous", 0.0, 2, 20)
    errs, steps = {}, {}
    for mesh in ("uniform", "graded", "mapped"):
        res = run_steady(case, write=False, quiet=True, psi_mesh=mesh)
        errs[mesh], steps[mesh] = l1_error(case, res), res.summary["steps"]
    print(errs, steps)
    assert max(errs.values()) < 1.4 * min(errs.values()), errs
    assert steps["uniform"] < steps["graded"] < steps["mapped"] / 3, steps


@pytest.mark.parametrize("psi_mesh", ["uniform", "graded", "mapped"])
def test_species_flux_conserved_along_x(psi_mesh):
    """``int_0^1 phi dpsi`` is the same at every station (walls at psi = 0, 1): round-off."""
    case = make_case("normally-graded", 0.0, 2, 10)
    semi = build_semidiscretisation(case)
    _, _, xs = x_quadrature(semi, 3)
    m = march_x(case, semi, xs, psi_mesh=psi_mesh)
    fluxes = np.array([m.march.flux_integral(U) for U in m.states])
    # the inflow's species-1 flux fraction, up to the 64-point Gauss rule across the step of the
    # graded inflow (its largest weight is < 1/40 of the element)
    assert abs(m.flux_in - case.inflow.phi0) < m.march.h.max() / 40
    assert np.max(np.abs(fluxes - m.flux_in)) < 1e-13
    assert np.allclose(m.x, xs, rtol=0, atol=1e-14)  # the march landed on every station


def _transient_keys(tmp_path):
    case = section_case(mesh__nx=4, mesh__nz=3, time__end=0.05, output__every=0.05)
    res = dgseg.run(case, tmp_path / "transient", quiet=True)
    return set(json.loads(res.paths["json"].read_text())), res


def test_outputs_like_a_transient_run(tmp_path):
    """Same JSON keys as ``dgseg.run`` (and strict JSON), one XDMF/HDF5 step with (nz, nx, nb)
    coefficients that ``Result.phi_at_points`` and the point field agree with."""
    keys, _ = _transient_keys(tmp_path)
    case = section_case(mesh__nx=14, mesh__nz=10, time__mode="steady")
    res = run_steady(case, tmp_path / "steady", quiet=True)
    text = res.paths["json"].read_text()
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert keys <= set(summary), keys - set(summary)
    assert summary["steady"] is True and summary["mode"] == "steady"
    assert summary["steps"] > 0 and summary["rhs_evaluations"] == 3 * summary["steps"]
    assert summary["dofs"] == 14 * 10 * 4
    with h5py.File(res.paths["h5"], "r") as f:
        assert f["time"].shape == (1,)
        U = f["raw/000000/coefficients"][()]
        phi_pts = f["steps/000000/phi"][()]
        pts = f["mesh/points"][()]
        assert U.shape == (10, 14, 4)
        assert f["raw/000000/march_coefficients"].shape[0] == f["raw/000000/march_x"].shape[0]
    np.testing.assert_array_equal(U, res.U)
    # the point field is the coefficients at each element's own sub-cell nodes
    omesh = output_mesh(res.semi, case.output.subcells)
    np.testing.assert_array_equal(pts, omesh.points)
    np.testing.assert_allclose(phi_pts, omesh.values(res.U), rtol=0, atol=1e-15)
    assert res.paths["xdmf"].read_text().count("<Grid Name=") >= 1
    with pytest.raises(dgseg.errors.CaseError):  # no silent overwrite
        run_steady(case, tmp_path / "steady", quiet=True)


def test_run_dispatches_steady_mode():
    case = section_case(mesh__nx=7, mesh__nz=5, time__mode="steady")
    res = dgseg.run(case, write=False, quiet=True)
    assert res.summary["mode"] == "steady" and res.U.shape == (5, 7, 4)


def test_steady_mode_matches_time_dependent_linear_shear():
    """alpha = 0.5, 28 x 20, mapped psi mesh (the 2-D mesh's z resolution): L1 difference of
    the two routes' steady states against their errors.  Measured: difference 0.0036, errors
    0.0232 (time-dependent) and 0.0215 (march) (TVD minmod: 0.0026, 0.0194, 0.0182): the two
    smear the same shocks over about the same width, so they differ far less than either
    differs from the exact solution.  Bound: 30 % of the smaller error (measured 17 %)."""
    case = section_case(flow__alpha=0.5, mesh__nx=28, mesh__nz=20)
    t = dgseg.run(case, write=False, quiet=True)
    assert t.summary["steady"], t.summary["steady_rate"]
    s = run_steady(case, write=False, quiet=True, psi_mesh="mapped")
    semi = t.semi
    n = 12
    sp = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(
        (semi.x0[:, None] + semi.hx * sp).ravel(), (semi.z0[:, None] + semi.hz * sp).ravel()
    )
    diff = float(np.abs(t.phi_at_points(X, Z) - s.phi_at_points(X, Z)).mean() * semi.length)
    e_t, e_s = l1_error(case, t), l1_error(case, s)
    print("difference", diff, "errors", e_t, e_s)
    assert diff < 0.3 * min(e_t, e_s), (diff, e_t, e_s)


@pytest.mark.parametrize(
    "name", ["fig2a-steady", "fig2e-steady", "fig2e-homogeneous-bagnold", "fig2g-graded-bagnold"]
)
def test_shipped_cases_validate(name):
    from pathlib import Path

    case = dgseg.Case.from_toml(Path(__file__).parents[1] / "cases" / f"{name}.toml")
    assert (case.mesh.nx, case.mesh.nz, case.mesh.length) == (160, 60, 4.0)
    assert case.time.mode == ("steady" if name.endswith("steady") else "transient")


def test_figure2_panels_from_outputs(tmp_path):
    """dgseg.figures.plot_case on a transient run (one transient and the last panel) and on a
    steady-mode run: PNGs at figsize * dpi pixels, exact shock lines on the last panel."""
    import matplotlib.image

    from dgseg.figures import plot_case

    case = section_case(mesh__nx=14, mesh__nz=10, time__end=2.0, output__every=0.5)
    dgseg.run(case, tmp_path / "t", quiet=True)
    drawn = plot_case(case.replace({"plot.times": [0.5]}), tmp_path / "t")
    assert [Path(d["path"]).name for d in drawn] == ["section-t0.5.png", "section-t2.png"]
    assert drawn[-1]["shocks"] and not drawn[0]["shocks"]
    steady = case.replace({"time.mode": "steady"})
    run_steady(steady, tmp_path / "s", quiet=True)
    (d,) = plot_case(steady, tmp_path / "s")
    assert Path(d["path"]).name == "section.png" and d["shocks"]
    for path in [*(x["path"] for x in drawn), d["path"]]:
        assert matplotlib.image.imread(path).shape[:2] == (300, 1000)
