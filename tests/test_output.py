"""XDMF/HDF5/JSON outputs: readable by meshio, pyvista and ParaView; last step = final state."""

import json
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.dg.fields import output_mesh
from dgseg.io.xdmf import read_series
from dgseg.problems import column_case, section_case

REQUIRED_JSON = {
    "version",
    "wall_time",
    "steps",
    "rhs_evaluations",
    "dofs",
    "final_time",
    "phi_min",
    "phi_max",
    "mass_balance",
    "steady",
}
# shared/ sits beside the repository (in CI too); the check is ParaView's own XDMF reader
PARAVIEW_CHECK = next(
    (
        d / "shared" / "tools" / "paraview_check.py"
        for d in Path(__file__).resolve().parents
        if (d / "shared" / "tools" / "paraview_check.py").exists()
    ),
    None,
)


@pytest.fixture(scope="module")
def xz_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("xz")
    case = section_case(
        mesh__nx=12,
        mesh__nz=6,
        solver__order=2,
        time__end=0.6,
        time__steady_tol=0.0,
        output__every=0.2,
    )
    return out, dgseg.run(case, out, quiet=True)


def test_meshio_reads_every_step_and_last_equals_solver(xz_run):
    out, res = xz_run
    points, cells, times, data = read_series(out / "section.xdmf")
    assert np.allclose(times, [0.0, 0.2, 0.4, 0.6], atol=1e-12)
    om = output_mesh(res.semi, res.case.output.subcells)
    assert points.shape == om.points.shape and cells.shape == om.cells.shape
    assert np.array_equal(data[-1]["phi"], om.values(res.U))
    # the sub-cell points are where the solution was evaluated: compare with point evaluation
    # away from element edges (inside-element points are unique)
    with h5py.File(out / "section.h5") as f:
        assert np.array_equal(f["raw/000003/coefficients"][()], res.U)


def test_pyvista_reads_last_step(xz_run):
    pv = pytest.importorskip("pyvista")
    out, res = xz_run
    reader = pv.get_reader(str(out / "section.xdmf"))
    assert reader.number_time_points == 4
    reader.set_active_time_point(3)
    mesh = reader.read()
    om = output_mesh(res.semi, res.case.output.subcells)
    assert np.allclose(np.asarray(mesh.points), om.points)
    assert np.array_equal(np.asarray(mesh.point_data["phi"]), om.values(res.U))


def test_json_has_the_contract_keys(xz_run):
    out, res = xz_run
    info = json.loads((out / "section.json").read_text())
    assert REQUIRED_JSON <= set(info)
    assert info["status"] == "completed" and info["final_time"] == pytest.approx(0.6)
    assert info["dofs"] == 12 * 6 * 9
    assert info["steps"] > 0 and info["rhs_evaluations"] == 3 * info["steps"]
    assert info["case"]["solver"]["order"] == 2  # the resolved case, defaults filled in
    assert info["mass_balance"] < 1e-12


def test_column_output_lines(tmp_path):
    res = dgseg.run(
        column_case(mesh__nz=10, time__end=0.5, output__every=0.25), tmp_path, quiet=True
    )
    points, cells, times, data = read_series(tmp_path / "column.xdmf")
    assert len(times) == 3 and cells.shape[1] == 2
    assert np.allclose(points[:, 1:], 0.0)  # scene z: points (z, 0, 0)
    assert np.array_equal(data[-1]["phi"], output_mesh(res.semi, 1).values(res.U))


@pytest.mark.skipif(shutil.which("pvpython") is None, reason="ParaView (pvpython) not installed")
@pytest.mark.skipif(PARAVIEW_CHECK is None, reason="shared/tools/paraview_check.py not found")
def test_paraview_reads_it(xz_run):
    out, _ = xz_run
    proc = subprocess.run(
        ["pvpython", "--force-offscreen-rendering", str(PARAVIEW_CHECK), str(out / "section.xdmf")],
        capture_output=True,
        text=True,
        timeout=300,
        env={"QT_QPA_PLATFORM": "offscreen", "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "4 time steps" in proc.stdout


def test_exact_kind_writes_same_outputs(tmp_path):
    doc = {
        "name": "ex",
        "kind": "exact",
        "scene": "xz",
        "mixture": {"size_ratio": 1.26, "density_ratio": 0.5, "a": 3},
        "flow": {"S": 1.5},
        "inflow": {"phi0": 0.6},
        "mesh": {"length": 2.0, "nx": 20, "nz": 10},
    }
    from dgseg.runs.exact import run_exact

    res = run_exact(dgseg.Case.from_dict(doc), tmp_path)
    points, cells, times, data = read_series(tmp_path / "ex.xdmf")
    assert len(times) == 1
    # the field is the exact steady solution: phi = 1 at the base and 0 at the surface
    # downstream of x_s = 0.933, phi0 at the inflow
    phi = data[0]["phi"]
    x, z = points[:, 0], points[:, 1]
    assert np.all(phi[(x > 1.2) & (z < 0.7)] == 1.0)
    assert np.all(phi[(x > 1.2) & (z > 0.85)] == 0.0)
    assert np.all(phi[(x < 0.01) & (z > 0.05) & (z < 0.95)] == 0.6)
    assert res.summary["x_full"] == pytest.approx((0.6 + 0.4 * 1.26**3) / 1.5, rel=1e-12)
    lines = res.summary["shock_lines"]
    i = np.searchsorted(lines["x"], 0.5)
    assert lines["psi1"][i] == pytest.approx(
        np.sqrt(1.5 * 0.6 * lines["x"][i] / (0.6 + 0.4 * 1.26**3))
    )


def test_compare_exact_reports_errors_that_fall_with_h():
    """compare = "exact": l1_error and max_error in the summary; L1 halves when h halves."""
    errs = []
    for nz in (40, 80):
        case = column_case(mesh__nz=nz, time__end=0.5, compare="exact")
        s = dgseg.run(case, write=False, quiet=True).summary
        assert 0.0 < s["l1_error"] <= s["max_error"]
        errs.append(s["l1_error"])
    assert 1.6 < errs[0] / errs[1] < 2.6


def test_progress_lines_name_time_steps_wall_and_time_left():
    import io

    from dgseg.dg.callbacks import ProgressCallback
    from dgseg.dg.fields import project_initial
    from dgseg.dg.timestepping import integrate
    from dgseg.io.progress import Progress
    from dgseg.runs.compose import build_semidiscretisation, initial_profile, make_limiter

    case = column_case(mesh__nz=10, time__end=0.2)
    semi = build_semidiscretisation(case)
    out = io.StringIO()
    cb = ProgressCallback(Progress(0.2, interval=0.0, stream=out, bound="<="))
    U0 = project_initial(semi, initial_profile(case))
    integrate(U0, 0.0, 0.2, semi.stable_dt(), semi.rhs, make_limiter(case, semi), "ssprk3", [cb])
    last = out.getvalue().strip().splitlines()[-1]
    for word in ("t = 0.2 / 0.2 (100%)", "steps", "wall", "left <="):
        assert word in last, last


@pytest.mark.skipif(shutil.which("pvpython") is None, reason="ParaView (pvpython) not installed")
@pytest.mark.skipif(PARAVIEW_CHECK is None, reason="shared/tools/paraview_check.py not found")
def test_paraview_reads_particle_snapshots(tmp_path):
    """The particle series (one Polyvertex point set per snapshot, ``dgseg.io.xdmf``) opens in
    ParaView with its radius field at every snapshot."""
    from dgseg.dpm import run_dpm_case

    doc = {
        "name": "p",
        "kind": "dpm",
        "dpm": {
            "size_ratio": 1.4,
            "box": [6.0, 4.0, 3.0],
            "end": 0.5,
            "save_every": 0.05,
            "snapshot_every": 0.25,
        },
    }
    res = run_dpm_case(doc, tmp_path, quiet=True)
    proc = subprocess.run(
        [
            "pvpython",
            "--force-offscreen-rendering",
            str(PARAVIEW_CHECK),
            str(tmp_path / "p.xdmf"),
            "radius",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={"QT_QPA_PLATFORM": "offscreen", "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    n = sum(res["n_particles"].values())
    assert f"3 time steps, {n} points" in proc.stdout


def test_an_xdmf_file_exists_only_once_it_holds_a_step(tmp_path):
    """A run stopped between opening its outputs and saving step 0 leaves no XDMF file rather
    than an empty Temporal collection, which meshio refuses ("Couldn't find the mesh grid");
    once a step is written the series reads back, and truncating it to no step removes it
    again.  The same holds for particle snapshots."""
    from dgseg.io.xdmf import ParticleSeriesWriter, XdmfSeriesWriter

    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    w = XdmfSeriesWriter(tmp_path, "s", pts, np.array([[0, 1, 2, 3]]))
    assert (tmp_path / "s.h5").exists() and not (tmp_path / "s.xdmf").exists()
    w.write_step(0.5, {"phi": np.arange(4.0)})
    _, _, times, data = read_series(tmp_path / "s.xdmf")
    assert times == [0.5] and np.array_equal(data[0]["phi"], np.arange(4.0))
    w.truncate(0)
    assert not (tmp_path / "s.xdmf").exists()

    p = ParticleSeriesWriter(tmp_path / "p.h5", tmp_path / "p.xdmf", ("time",))
    assert not (tmp_path / "p.xdmf").exists()
    p.snapshot(0.0, pts, np.ones(4), np.zeros(4), np.zeros((4, 3)))
    assert (tmp_path / "p.xdmf").read_text().count("<Time ") == 1
