"""What an adapted steady run (``[mesh] levels > 0``, ``time.mode = "steady"``) writes and
answers: the march's own x-z quad mesh (one column per station, the elements of its tree mapped
to z, the level as a cell field, ``dg/march_mesh.py``), read back by meshio, pyvista, ParaView
and ``io.series_mesh``, drawn with its edges, and ``Result.phi_at_points`` equal to the DG
evaluation of the raw march coefficients."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.api import plot
from dgseg.dg.adapt import Tree
from dgseg.dg.fields import eval_basis_1d
from dgseg.dg.march_mesh import column_edges
from dgseg.io.series_mesh import element_boxes, element_edges, read_series_steps
from dgseg.physics import LinearShear
from dgseg.problems import field_xz, section_case, section_exact

PARAVIEW_CHECK = next(
    (
        d / "shared" / "tools" / "paraview_check.py"
        for d in Path(__file__).resolve().parents
        if (d / "shared" / "tools" / "paraview_check.py").exists()
    ),
    None,
)

SUBCELLS = 2  # more than one sub-cell per element: the elements are groups of cells


def _case(**changes) -> dgseg.Case:
    base = dict(
        flow__alpha=0.5,
        mesh__nx=10,
        mesh__nz=10,
        mesh__levels=3,
        time__mode="steady",
        output__subcells=SUBCELLS,
        plot__mesh=True,
    )
    return section_case(**(base | changes))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("march_output")
    case = _case()
    res = dgseg.run(case, out, quiet=True)
    with h5py.File(res.paths["h5"], "r") as f:
        raw = {k: v[()] for k, v in f["raw/000000"].items()}
    off = raw["march_offsets"]
    trees = [
        Tree(
            tuple(raw["march_tree_n0"]),
            raw["march_tree_level"][a:b],
            raw["march_tree_index"][a:b],
        )
        for a, b in zip(off[:-1], off[1:], strict=True)
    ]
    states = [raw["march_coefficients"][a:b] for a, b in zip(off[:-1], off[1:], strict=True)]
    return out, case, res, raw, trees, states


def _dg_value(tree: Tree, U: np.ndarray, p: int, psi: np.ndarray) -> np.ndarray:
    """The DG polynomial of the leaf holding each psi (a face: the leaf above), evaluated
    independently of ``adaptive_march.evaluate_on_tree``: leaf by leaf."""
    lo, h = tree.corner()[:, 0], tree.size()[:, 0]
    out = np.full(psi.shape, np.nan)
    for j in range(tree.n):
        top = lo[j] + h[j] if j < tree.n - 1 else np.inf
        sel = (psi >= lo[j]) & (psi < top)
        if sel.any():
            out[sel] = eval_basis_1d(p, (psi[sel] - lo[j]) / h[j]) @ U[j]
    return out


def test_written_mesh_is_the_trees_with_their_levels(written):
    """One element per leaf of every station's tree (each of SUBCELLS^2 cells), in x the
    station's column (the midpoints to its neighbours), in z the leaf's psi interval mapped by
    z(psi); the cell field ``level`` is the leaf's level, up to ``levels``."""
    out, case, res, raw, trees, _ = written
    (step,) = read_series_steps(res.paths["h5"])
    n = sum(t.n for t in trees)
    assert step.cells.shape == (n * SUBCELLS**2, 4)
    assert res.summary["output_elements"] == n
    assert step.mesh != "/mesh"  # the step's own mesh, not the coarse output mesh
    lo, hi = element_boxes(step.points, step.cells, SUBCELLS)
    assert lo.shape[0] == n
    vel = LinearShear(case.flow.alpha)
    edges = column_edges(raw["march_x"], case.mesh.length)
    want_lo, want_hi, want_level = [], [], []
    for k, t in enumerate(trees):
        a = t.corner()[:, 0]
        zf = vel.z_of_psi(np.append(a, 1.0))
        want_lo.append(np.column_stack([np.full(t.n, edges[k]), zf[:-1]]))
        want_hi.append(np.column_stack([np.full(t.n, edges[k + 1]), zf[1:]]))
        want_level.append(np.repeat(t.level, SUBCELLS**2))
    order = np.lexsort(np.concatenate(want_lo).T[::-1])
    np.testing.assert_allclose(lo, np.concatenate(want_lo)[order], atol=1e-12)
    np.testing.assert_allclose(hi, np.concatenate(want_hi)[order], atol=1e-12)
    assert np.array_equal(step.level, np.concatenate(want_level))  # written column by column
    assert step.level.max() == 3 and step.level.min() == 0


def test_written_phi_is_the_march_at_every_point(written):
    """phi at every written point: the station's DG polynomial at psi(z) of the point."""
    _, case, res, raw, trees, states = written
    (step,) = read_series_steps(res.paths["h5"])
    vel = LinearShear(case.flow.alpha)
    edges = column_edges(raw["march_x"], case.mesh.length)
    x, z = step.points[:, 0], step.points[:, 1]
    p = case.solver.order
    start = 0
    for k, t in enumerate(trees):
        npts = t.n * (SUBCELLS + 1) ** 2
        sl = slice(start, start + npts)
        assert np.all((x[sl] >= edges[k] - 1e-14) & (x[sl] <= edges[k + 1] + 1e-14))
        # each element's own points: evaluate leaf by leaf, a top point inside its own leaf
        j = np.repeat(np.arange(t.n), (SUBCELLS + 1) ** 2)
        a, h = t.corner()[j, 0], t.size()[j, 0]
        X = np.clip((vel.psi(z[sl]) - a) / h, 0.0, 1.0)
        want = np.einsum("pb,pb->p", eval_basis_1d(p, X), states[k][j])
        np.testing.assert_allclose(step.phi[sl], want, rtol=0, atol=1e-12)
        start += npts
    assert start == x.size


def test_phi_at_points_answers_from_the_adapted_march(written):
    """``Result.phi_at_points`` on the adapted steady result: at and between the stations, the
    DG evaluation of the raw march coefficients of the nearest station, to 1e-12 (not the
    projection onto the nx x nz mesh, which differs by far more)."""
    _, case, res, raw, trees, states = written
    vel = LinearShear(case.flow.alpha)
    xs = raw["march_x"]
    rng = np.random.default_rng(14)
    z = rng.uniform(0.0, 1.0, 200)
    p = case.solver.order
    for k in (0, 7, len(xs) // 2, len(xs) - 1):
        for x in (xs[k], xs[k] + 0.3 * (column_edges(xs, case.mesh.length)[k + 1] - xs[k])):
            got = res.phi_at_points(np.full_like(z, x), z)
            want = _dg_value(trees[k], states[k], p, vel.psi(z))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the written field and the coarse projection differ near the shocks
    X, Z = np.meshgrid(xs[::3], z)
    coarse = dgseg.Result(res.summary, U=res.U, semi=res.semi).phi_at_points(X, Z)
    assert np.abs(res.phi_at_points(X, Z) - coarse).max() > 0.05


def test_adapted_output_is_more_accurate_than_its_projection(written):
    """Against the exact steady section (TBT14 section 3.1.3): the adapted field's L1 error is
    below that of the projection onto the nx x nz output mesh the output used to hold."""
    _, case, res, *_ = written
    sol, vel = section_exact(case), LinearShear(case.flow.alpha)
    x = (np.arange(400) + 0.5) * case.mesh.length / 400
    X, Z = np.meshgrid(x, (np.arange(400) + 0.5) / 400)
    exact = field_xz(X, Z, sol, vel)
    coarse = dgseg.Result(res.summary, U=res.U, semi=res.semi).phi_at_points(X, Z)
    e_fine = float(np.abs(res.phi_at_points(X, Z) - exact).mean())
    e_coarse = float(np.abs(coarse - exact).mean())
    assert e_fine < 0.6 * e_coarse, (e_fine, e_coarse)


def test_meshio_and_pyvista_read_the_adapted_mesh(written):
    out, _, res, *_ = written
    meshio = pytest.importorskip("meshio")
    (step,) = read_series_steps(res.paths["h5"])
    with meshio.xdmf.TimeSeriesReader(str(out / "section.xdmf")) as r:
        points, cells = r.read_points_cells()
        t, pd, cd = r.read_data(0)
    assert t == 0.0
    np.testing.assert_array_equal(points, step.points)
    assert cells[0].type == "quad"
    np.testing.assert_array_equal(cells[0].data, step.cells)
    np.testing.assert_array_equal(pd["phi"], step.phi)
    np.testing.assert_array_equal(cd["level"][0], step.level)
    pv = pytest.importorskip("pyvista")
    grid = pv.get_reader(str(out / "section.xdmf")).read()
    while hasattr(grid, "n_blocks"):
        grid = grid[0]
    assert grid.n_points == step.points.shape[0] and grid.n_cells == step.cells.shape[0]
    np.testing.assert_allclose(grid.point_data["phi"], step.phi)
    np.testing.assert_allclose(grid.cell_data["level"], step.level)


@pytest.mark.skipif(
    PARAVIEW_CHECK is None or shutil.which("pvpython") is None, reason="no ParaView"
)
def test_paraview_reads_the_adapted_mesh(written):
    out, _, res, *_ = written
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    n_points = read_series_steps(res.paths["h5"])[0].points.shape[0]
    for field in ("phi", "level"):
        r = subprocess.run(
            ["pvpython", "--force-offscreen-rendering", str(PARAVIEW_CHECK)]
            + [str(out / "section.xdmf"), field],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert "1 time steps" in r.stdout and f"{n_points} points" in r.stdout


def test_figure_draws_the_adapted_edges(written):
    """``[plot] mesh = true``: the picture's edges are the faces of the written adapted mesh
    (hanging nodes between columns included), finer than the nx x nz mesh where it refined."""
    out, case, res, *_ = written
    (fig,) = plot(case, out)
    assert Path(fig["path"]).stat().st_size > 1000
    (step,) = read_series_steps(res.paths["h5"])
    lo, hi = element_boxes(step.points, step.cells, SUBCELLS)
    want = element_edges(lo, hi)
    got = np.asarray(fig["edges"])
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want)
    assert fig["elements"] == res.summary["output_elements"]
    horizontal = got[:, 0, 1] == got[:, 1, 1]
    rows = np.unique(np.round(got[horizontal, 0, 1], 9))
    assert rows.size > case.mesh.nz + 1  # refined rows (in z) beyond the base mesh's faces
