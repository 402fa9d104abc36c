"""``[adapt] stepping``: the case-file route of the compiled adaptation loop
(``dg/adaptive_stepper.py``) and of local time stepping (``dg/lts_column.py``) for an adaptive
column: mass, bounds, the saved steps with their meshes, the error against ``dgseg.exact``
next to the Python route's, restart, the interrupt between chunks, and bad values."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import dgseg
from dgseg.cli import main
from dgseg.dg.fields import output_mesh
from dgseg.errors import CaseError
from dgseg.io.xdmf import read_series_meshes
from dgseg.problems import column_case, section_case
from dgseg.runs import adapt_stepping

CASES = Path(__file__).parents[1] / "cases"

#: how far the error of a route may exceed the Python route's: the compiled adaptation is the
#: same scheme to round-off; local time stepping interpolates the coarse traces linearly in
#: time across a level interface (tests/test_column_stepper.py allows it 1.5 times)
FACTOR = {"python": 1.0, "compiled": 1.0 + 1e-9, "local": 1.5}


def graded(**changes) -> dgseg.Case:
    """The graded column (species 1 on top, phi = 0.4: a fan and two shocks) on 10 elements
    and 4 levels, to t = 0.5, saved every 0.1."""
    base = dict(
        initial__kind="normally-graded",
        initial__phi=0.4,
        mesh__nz=10,
        mesh__levels=4,
        solver__limiter="bounds",
        compare="exact",
        time__end=0.5,
        output__every=0.1,
    )
    return column_case(**(base | changes))


@pytest.fixture(scope="module")
def python_l1() -> dict[str, float]:
    """The Python route's L1 error per limiter (the reference of FACTOR)."""
    return {
        lim: dgseg.run(
            graded(solver__limiter=lim, adapt__stepping="python"), write=False, quiet=True
        ).summary["l1_error"]
        for lim in ("bounds", "venkat")
    }


@pytest.mark.parametrize(
    "stepping, limiter",
    [("python", "bounds"), ("compiled", "bounds"), ("compiled", "venkat"), ("local", "bounds")],
)
def test_every_route_conserves_bounds_saves_and_is_accurate(stepping, limiter, python_l1, tmp_path):
    """Mass to 1e-12, 0 <= phi <= 1, every saved step readable with its own mesh and level
    field (the last one the final state), the JSON counts, and the L1 error within FACTOR of
    the Python route's."""
    res = dgseg.run(graded(solver__limiter=limiter, adapt__stepping=stepping), tmp_path, quiet=True)
    s = res.summary
    assert s["status"] == "completed"
    assert s["mass_balance"] < 1e-12
    assert s["phi_min"] >= -1e-12 and s["phi_max"] <= 1.0 + 1e-12
    steps = read_series_meshes(tmp_path / "column.xdmf")
    assert [round(st[0], 12) for st in steps] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    for _, pts, cells, pd, cd in steps:
        assert pd["phi"].shape == (pts.shape[0],) and cd["level"].shape == (cells.shape[0],)
        assert pd["phi"].min() >= -1e-12 and pd["phi"].max() <= 1.0 + 1e-12
    assert len({st[1].shape for st in steps}) > 2  # the mesh changed between saves
    om = output_mesh(res.semi, res.case.output.subcells)
    _, pts, cells, pd, cd = steps[-1]
    assert np.array_equal(pts, om.points) and np.array_equal(pd["phi"], om.values(res.U))
    assert cd["level"].max() == 4
    assert s["elements_final"] == res.semi.n
    assert s["elements_max"] >= s["elements_final"] and s["dofs_max"] == 2 * s["elements_max"]
    assert s["l1_error"] <= FACTOR[stepping] * python_l1[limiter], (s["l1_error"], python_l1)


@pytest.mark.parametrize("stepping", ["compiled", "local"])
def test_restart_gives_the_straight_answer(stepping, tmp_path):
    """Run to t = 0.3, restart to 0.5 from the saved step: the straight run's mesh and
    coefficients (both routes adapt at steps counted from t = 0 / per save interval)."""
    first = graded(adapt__stepping=stepping, time__end=0.3, compare="none")
    dgseg.run(first, tmp_path / "a", quiet=True)
    longer = first.replace({"time.end": 0.5})
    res = dgseg.run(longer, tmp_path / "a", quiet=True, restart=True)
    straight = dgseg.run(longer, tmp_path / "b", quiet=True)
    assert res.semi.tree.same_as(straight.semi.tree)
    assert np.max(np.abs(res.U - straight.U)) < 1e-13
    assert res.summary["mass_balance"] < 1e-12


@pytest.mark.parametrize("stepping", ["compiled", "local"])
def test_an_interrupt_between_chunks_keeps_the_saved_steps(stepping, tmp_path, monkeypatch):
    """A stop seen by ``interrupt.check()`` between two chunks ends the run as interrupted
    with the steps saved so far readable and the JSON saying where it stopped."""
    calls = []

    def check():
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt

    monkeypatch.setattr(adapt_stepping.interrupt, "check", check)
    with pytest.raises(KeyboardInterrupt):
        dgseg.run(graded(adapt__stepping=stepping), tmp_path, quiet=True)
    info = json.loads((tmp_path / "column.json").read_text())
    assert info["status"] == "interrupted" and 0.0 < info["stopped_at"] < 0.5
    steps = read_series_meshes(tmp_path / "column.xdmf")
    assert 1 <= len(steps) < 6 and info["mass_balance"] < 1e-12


@pytest.mark.parametrize(
    "changes, says",
    [
        ({"adapt.stepping": "local", "solver.limiter": "venkat"}, "solver.limiter = 'bounds'"),
        ({"adapt.stepping": "local", "solver.integrator": "ssprk2"}, "ssprk3"),
        ({"adapt.stepping": "compiled", "mesh.levels": 2}, "scene = 'z'"),
        ({"adapt.stepping": "compiled", "time.steady_tol": 1e-6}, "steady_tol"),
        ({"adapt.stepping": "compiled", "mesh.levels": 3}, "flow.shear_rate = 'constant'"),
    ],
)
def test_settings_a_route_cannot_take_are_refused_in_one_line(changes, says, tmp_path):
    if "flow.shear_rate" in says:  # the shipped adaptive column with Bagnold's S(z)
        doc = tomllib.loads((CASES / "column-graded-adaptive.toml").read_text())
        doc.update(flow={"shear_rate": "bagnold", "M": 0.1}, compare="none")
        case = dgseg.Case.from_dict(doc).replace(changes)
    elif "scene" in says:  # the figure 2(a) section on an adapted mesh
        case = section_case().replace(changes)
    else:
        case = graded().replace(changes)
    with pytest.raises(CaseError) as e:
        dgseg.run(case, tmp_path, quiet=True)
    msg = str(e.value)
    assert "adapt.stepping" in msg and changes["adapt.stepping"] in msg and says in msg
    assert "\n" not in msg


@pytest.mark.parametrize(
    "line, says",
    [
        ('stepping = "gpu"', "adapt.stepping"),
        ('stepping = "local"', "solver.limiter = 'bounds'"),  # the case's limiter is venkat
        ('stepping = "compiled"\n[flow]\nshear_rate = "bagnold"\nM = 1.0', "adapt.stepping"),
    ],
)
def test_cli_exits_2_in_one_line(line, says, tmp_path, capsys):
    text = (CASES / "column-graded-adaptive.toml").read_text()
    text = re.sub(r'stepping = "[a-z]*"\n', "", text)
    text = text.replace("every = 2\n", f"every = 2\n{line}\n")
    text = text.replace('limiter = "bounds"', 'limiter = "venkat"')
    if "bagnold" in line:  # [flow] appears twice now: keep the second
        text = text.replace('[flow]\nshear_rate = "constant"\nS = 1.5\n', "")
        text = text.replace('compare = "exact"\n', "")
    path = tmp_path / "column-graded-adaptive.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dgseg: error: ") and says in err[0], err
    assert not out.exists() or not any(out.iterdir())


def test_with_levels_zero_the_key_changes_nothing():
    """On a uniform column nothing adapts: every value is the uniform run, bit for bit."""
    runs = [
        dgseg.run(graded(mesh__levels=0, adapt__stepping=s), write=False, quiet=True).U
        for s in ("python", "compiled", "local")
    ]
    assert all(np.array_equal(runs[0], U) for U in runs[1:])


def _l1_adapted(res: dgseg.Result, U: np.ndarray) -> float:
    """int_0^1 |phi_h - phi| with 16 Gauss points per element of the adapted mesh, against
    the exact graded column of ``cases/column-graded-1e-5.toml`` (k = 2, S = 1, share 0.5)."""
    from dgseg.exact import column_solution
    from dgseg.physics import SegregationFlux

    semi = res.semi
    s, w = np.polynomial.legendre.leggauss(16)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = semi.z0[:, None] + semi.h[:, None] * s[None, :]
    at = dgseg.Result({}, U=U, semi=semi).phi_at_points(None, z.ravel())
    exact = column_solution(1.0, z.ravel(), 1.0, SegregationFlux(2.0), 0.5, "normally-graded")
    return float(((np.abs(at - exact).reshape(z.shape) @ w) * semi.h).sum())


def test_kink_and_directed_buffer_keys_give_the_direct_run_lts_call():
    """``cases/column-graded-1e-5.toml`` (levels 10, r = 0.015, lts_K 6, kink 3e-4 below level
    7, directed buffer): the answer of ``run_lts`` called directly with those arguments (the
    curve of benchmarks/column_speed.py), L1 <= 1e-5 against the exact column, mass to 1e-12."""
    from dgseg.dg.fields import initial_adapted
    from dgseg.dg.lts_column import run_lts
    from dgseg.runs.compose import build_semidiscretisation, initial_profile
    from dgseg.runs.transient import adapt_marks, output_aligned_step

    case = dgseg.Case.from_toml(CASES / "column-graded-1e-5.toml")
    res = dgseg.run(case, write=False, quiet=True)
    s = res.summary
    assert s["status"] == "completed" and s["mass_balance"] < 1e-12
    semi = build_semidiscretisation(case)
    U0 = initial_adapted(semi, initial_profile(case), adapt_marks(case))
    dt = output_aligned_step(0.9 * semi.stable_dt(), 1.0)
    out = run_lts(
        semi, U0, 0.0, 1.0, dt, K=6, limiter="bounds", refine=0.015, coarsen=0.00375,
        buffer=1, kink=3e-4, directed=True, kink_level=7,
    )  # fmt: skip
    assert semi.tree.same_as(res.semi.tree)
    l1_case, l1_direct = _l1_adapted(res, res.U), _l1_adapted(res, out.U)
    assert abs(l1_case - l1_direct) <= 1e-12
    assert l1_case <= 1e-5 and s["l1_error"] <= 1e-5  # the summary's own quadrature too
    # without the kink indicator (the other keys kept) the fan's edges stay coarse
    plain = dgseg.run(case.replace({"adapt.kink": 0.0}), write=False, quiet=True)
    assert plain.summary["l1_error"] > 1e-5


@pytest.mark.parametrize(
    "changes, key, says",
    [
        ({"adapt.kink": 1e-3, "adapt.stepping": "python"}, "adapt.kink", "'compiled' or 'local'"),
        ({"adapt.lts_K": 4, "adapt.stepping": "compiled"}, "adapt.lts_K", "'local' only"),
        ({"adapt.buffer": "directed", "adapt.stepping": "python"}, "adapt.buffer", "'local'"),
        ({"adapt.kink_level": 2, "adapt.stepping": "compiled"}, "adapt.kink_level", "'local'"),
        ({"adapt.kink_level": 5, "adapt.stepping": "local"}, "adapt.kink_level", "mesh.levels"),
    ],
)
def test_kink_and_lts_keys_are_refused_where_they_do_not_apply(changes, key, says, tmp_path):
    case = graded().replace(changes)
    with pytest.raises(CaseError) as e:
        dgseg.run(case, tmp_path, quiet=True)
    msg = str(e.value)
    assert key in msg and says in msg and "\n" not in msg


def test_kink_on_the_compiled_route_conserves_and_refines_more():
    """``adapt.kink`` reaches ``run_adaptive`` too: mass and bounds kept, more elements."""
    runs = {
        k: dgseg.run(graded(adapt__stepping="compiled", adapt__kink=k), write=False, quiet=True)
        for k in (0.0, 1e-3)
    }
    s = runs[1e-3].summary
    assert s["mass_balance"] < 1e-12 and s["phi_min"] >= -1e-12 and s["phi_max"] <= 1 + 1e-12
    assert s["elements_max"] > runs[0.0].summary["elements_max"]
