"""The steady mode on an adapted psi mesh (``[mesh] levels > 0``, ``time.mode = "steady"``):
the adaptive march against the uniform one, its error against the exact steady section as the
levels grow (at fewer DOFs than the uniform psi mesh of the same finest h), the species flux
through the stations and the bounds, and what ``dgseg.run`` writes."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.dg.adapt import Tree
from dgseg.errors import CaseError
from dgseg.problems import (
    observed_orders,
    section_case,
    section_march,
)
from dgseg.runs.compose import build_semidiscretisation
from dgseg.runs.steady import march_x_adaptive, x_quadrature

LEVELS = [0, 1, 2, 3]


@pytest.fixture(scope="module")
def study() -> dict[int, tuple]:
    """Adapted marches (base 10 psi elements, levels 0..3) and the uniform marches of the same
    finest h (10 * 2^L equal psi elements), on :func:`dgseg.problems.section_error`'s section."""
    out = {}
    for L in LEVELS:
        out[L] = (section_march(L)[:2], section_march(None, refine=2**L)[:2])
    return out


def _check_values(m) -> np.ndarray:
    t = m.march.tables
    return np.concatenate([(U @ t.Vc.T).ravel() for U in m.states])


def test_levels_zero_march_is_the_uniform_march(study):
    """Without refinement the adapted march (the column's kernels on psi) is the uniform march
    (``PsiMarch1D``) on the same mesh: same steps and the same states to round-off."""
    (ada, e_ada), (uni, e_uni) = study[0]
    assert ada.steps == uni.steps and ada.march.n == uni.march.n == 10
    diff = max(float(np.abs(a - b).max()) for a, b in zip(ada.states, uni.states, strict=True))
    assert diff < 1e-12
    assert abs(e_ada - e_uni) < 1e-12


def test_error_falls_as_levels_grow_at_fewer_dofs(study):
    """The L1 error of the march against the exact steady section (TBT14 section 3.1.3) falls
    like the finest h (shocks: order about 1), within 5 % of the uniform psi mesh of the same
    finest h (measured: the same to 3 digits), which holds more elements than the adapted mesh
    ever does."""
    errs = [study[L][0][1] for L in LEVELS]
    orders = observed_orders([2.0**-L for L in LEVELS], errs)
    assert np.all(orders > 0.75), (errs, orders)
    for L in LEVELS[1:]:
        (ada, e_ada), (uni, e_uni) = study[L]
        assert e_ada < 1.05 * e_uni, (L, e_ada, e_uni)
        assert ada.dofs_max < uni.march.ndofs, (L, ada.dofs_max, uni.march.ndofs)
        assert max(tr.level.max() for tr in ada.trees) == L  # the shocks reach the finest level
    # far fewer elements than the uniform mesh at the deepest level
    (ada, _), (uni, _) = study[LEVELS[-1]]
    assert ada.elements_max < 0.5 * uni.march.n


def test_initial_mesh_is_refined_where_the_first_steps_make_shocks():
    """Homogeneous inflow: flat data, but shocks start at both walls at x = 0; by the first
    station (a few x-steps) the wall elements are at the finest level, and few others are
    refined (the grading of 2:1 balance)."""
    m, _, _ = section_march(3)
    tree = m.trees[0]
    assert tree.level[0] == 3 and tree.level[-1] == 3
    assert tree.n < 40


def test_flux_balance_and_bounds(study):
    """``int phi dpsi`` (the species-1 flux through a station) is the same at x = 0 and x = L to
    1e-12 across every adaptation, and every station's check-point values are in [0, 1]."""
    for L in LEVELS:
        (ada, _), _ = study[L]
        assert abs(ada.flux_out - ada.flux_in) <= 1e-12 * ada.flux_in
        # at every station too, each on its own mesh
        for tree, U in zip(ada.trees, ada.states, strict=True):
            h = tree.size()[:, 0]
            assert abs(float((U @ ada.march.tables.mean * h).sum()) - ada.flux_in) < 1e-12
        v = _check_values(ada)
        assert v.min() >= -1e-14 and v.max() <= 1.0 + 1e-14


def test_graded_inflow_error_falls_with_levels():
    """Normally graded inflow (an expansion fan and two shocks; oracle
    ``dgseg.exact.GradedInflow``): the adapted march's error falls with the levels and stays
    within 5 % of the uniform psi mesh of the same finest h (measured: the same to 3 digits up
    to L = 3, where the fan is still refined almost everywhere: 75 elements at most against 80)."""
    from dgseg.exact import steady_solution
    from dgseg.physics import SegregationFlux
    from dgseg.problems import l1_error_march, march_error

    errs = []
    for L in (0, 1, 2, 3):
        case = section_case(
            flow__alpha=0.5,
            mesh__nx=20,
            mesh__nz=10,
            mesh__length=2.0,
            inflow__kind="normally-graded",
            time__mode="steady",
            mesh__levels=L,
            adapt__every=2,
        )
        sol = steady_solution(case.S, SegregationFlux(case.k), case.inflow.phi0, case.inflow.kind)
        m, _, _ = march_error(case, L)
        mu, _, _ = march_error(case, None, refine=2**L)
        e, eu = l1_error_march(case, m, solution=sol), l1_error_march(case, mu, solution=sol)
        assert e < 1.05 * eu, (L, e, eu)
        assert abs(m.flux_out - m.flux_in) <= 1e-12 * m.flux_in
        errs.append(e)
    orders = observed_orders([1.0, 0.5, 0.25, 0.125], errs)
    assert np.all(orders > 0.75), (errs, orders)


@pytest.mark.parametrize("p", [0, 2])
def test_other_degrees_keep_flux_and_bounds(p):
    """p = 0 and p = 2 (the children of a p = 2 parent need the bounds limiter after transfer)."""
    m, err, _ = section_march(3, p=p)
    assert abs(m.flux_out - m.flux_in) <= 1e-12 * m.flux_in
    v = _check_values(m)
    assert v.min() >= -1e-14 and v.max() <= 1.0 + 1e-14
    assert err < section_march(0, p=p)[1]


def test_bagnold_march_adapts_and_conserves():
    """Bagnold shear rate (S(z(psi)), TBT14 (3.12)), graded inflow: the psi-dependent S path."""
    case = dgseg.Case.from_dict(
        {
            "name": "bagnold",
            "scene": "xz",
            "mixture": {"flux": "tunuguntla", "size_ratio": 1.26, "density_ratio": 0.5, "a": 3},
            "flow": {"velocity": "bagnold", "shear_rate": "bagnold", "M": 0.1},
            "inflow": {"kind": "normally-graded", "phi0": 0.6},
            "initial": {"kind": "uniform", "phi": 0.6},
            "mesh": {"length": 2.0, "nx": 10, "nz": 10, "levels": 3},
            "solver": {"order": 1},
            "time": {"end": 1.0, "mode": "steady"},
            "output": {"every": 1.0},
        }
    )
    semi = build_semidiscretisation(case)
    _, _, xs = x_quadrature(semi, 3)
    m = march_x_adaptive(case, semi, xs)
    assert abs(m.flux_out - m.flux_in) <= 1e-12 * m.flux_in
    v = _check_values(m)
    assert v.min() >= -1e-14 and v.max() <= 1.0 + 1e-14
    assert max(tr.level.max() for tr in m.trees) == 3  # the inflow interface is refined


def test_run_writes_the_adapted_march(tmp_path):
    """``dgseg.run``: the JSON's psi element counts, the mass balance and the bounds; the raw
    step holds every station's state and tree, and they give back the station values."""
    case = section_case(
        flow__alpha=0.5, mesh__nx=10, mesh__nz=10, time__mode="steady", mesh__levels=3
    )
    res = dgseg.run(case, outdir=tmp_path, quiet=True)
    s = res.summary
    assert s["mode"] == "steady" and s["psi_mesh"] == "adaptive"
    assert s["mass_balance"] < 1e-12
    assert -1e-14 <= s["phi_min"] and s["phi_max"] <= 1.0 + 1e-14  # round-off of the projection
    per = s["psi_elements_per_station"]
    assert len(per) == s["stations"] and per[0] >= 10 and s["psi_elements_max"] >= max(per)
    assert s["psi_dofs_max"] == 2 * s["psi_elements_max"] and s["psi_level_max"] == 3
    assert s["elements_final"] == 100  # the 2-D projection, as for levels = 0
    assert s["output_elements"] == sum(per)  # the written mesh: every station's tree
    assert s["psi_elements"] == per[-1]
    with h5py.File(res.paths["h5"], "r") as f:
        raw = f["raw/000000"]
        off = raw["march_offsets"][()]
        assert np.array_equal(np.diff(off), per)
        U = raw["march_coefficients"][()]
        k = len(per) - 1
        tree = Tree(
            tuple(raw["march_tree_n0"][()]),
            raw["march_tree_level"][off[k] : off[k + 1]],
            raw["march_tree_index"][off[k] : off[k + 1]],
        )
        assert np.allclose(np.append(tree.corner()[:, 0], 1.0), raw["psi_faces"][()])
        assert U.shape == (off[-1], 2)
    # phi_at_points answers from the march (tests/test_march_output.py checks the values)
    assert np.all(np.isfinite(res.phi_at_points(np.array([0.5]), np.array([0.5]))))


def test_levels_zero_steady_run_is_unchanged():
    """levels = 0 takes the fixed graded psi mesh and writes no adapted-march keys."""
    case = section_case(flow__alpha=0.5, mesh__nx=10, mesh__nz=10, time__mode="steady")
    res = dgseg.run(case, write=False, quiet=True)
    assert res.summary["psi_mesh"] == "graded"
    assert "psi_elements_per_station" not in res.summary


def test_steady_levels_with_subcell_is_refused():
    with pytest.raises(CaseError) as e:
        section_case(time__mode="steady", mesh__levels=2, solver__limiter="subcell")
    assert "mesh.levels" in str(e.value) and "\n" not in str(e.value)


def test_benchmark_quick_mode(tmp_path):
    """``benchmarks/adaptive_march.py --quick`` runs and writes its JSON and PNG; the errors in
    it fall with the levels and the adapted march holds fewer elements than the uniform one."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "adaptive_march.py"
    res = subprocess.run(
        [sys.executable, str(script), "--quick", "--outdir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    data = json.loads((tmp_path / "adaptive_march_quick.json").read_text())
    assert (tmp_path / "adaptive_march_quick.png").stat().st_size > 1000
    errs = [r["adaptive"]["l1_error"] for r in data["rows"]]
    assert len(errs) == 3 and errs[0] > errs[1] > errs[2]
    last = data["rows"][-1]
    assert last["adaptive"]["elements_max"] < last["uniform"]["elements"]
    assert all(r["adaptive"]["flux_balance"] < 1e-12 for r in data["rows"])
    assert len(data["bagnold"]["rows"]) == 2 and data["provenance"]["command"]


def _bagnold(**changes):
    base = dict(
        flow__velocity="bagnold",
        flow__shear_rate="bagnold",
        flow__M=0.1,
        flow__S=None,
        flow__alpha=None,
        mesh__length=4.0,
        mesh__nx=20,
        mesh__nz=15,
        time__mode="steady",
        adapt__every=2,
    )
    return section_case(**(base | changes))


def test_bagnold_march_defaults_to_lower_thresholds():
    """With a psi-dependent S and no threshold given, the march's thresholds are the [adapt]
    defaults / 10 (``steady.march_thresholds``); a given one is kept; constant S is unchanged.
    The lower thresholds keep the adapted march closer to the uniform psi mesh of the same
    finest h than the column's thresholds do (L = 3; docs/steady.md section 6)."""
    from dgseg.runs.steady import march_thresholds, march_x, station_values

    case = _bagnold()
    semi = build_semidiscretisation(case)
    assert march_thresholds(case, semi) == pytest.approx((0.002, 0.0005), rel=1e-12)
    given = case.replace({"adapt.refine": 0.02, "adapt.coarsen": 0.005})
    assert march_thresholds(given, semi) == (0.02, 0.005)
    flat = section_case(time__mode="steady", mesh__levels=2)
    assert march_thresholds(flat, build_semidiscretisation(flat)) == (0.02, 0.005)
    _, _, xs = x_quadrature(semi, 3)
    uni = march_x(case, semi, xs, psi_mesh="uniform", refine=8)
    psi = (np.arange(2000) + 0.5) / 2000
    ref = station_values(uni, psi)

    def diff(c) -> float:
        m = march_x_adaptive(c, semi, xs, levels=3)
        return float(np.abs(station_values(m, psi) - ref).mean())

    d_low, d_col = diff(case), diff(given)
    assert d_low < 0.7 * d_col, (d_low, d_col)
