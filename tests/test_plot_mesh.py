"""``[plot] mesh = true``: the element edges drawn on the figures are the faces of the mesh of the
step shown (read back from the matplotlib artists: count and coordinates), for uniform meshes,
for an adapted column run, and for a synthetic adapted x-z output (a quadtree with hanging faces
written per step with the output writer); ``mesh = false`` draws none; a bad value is one line
and exit status 2."""

from __future__ import annotations

import copy
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.case import Case
from dgseg.cli import main
from dgseg.dg.adapt import Tree, adapt_tree, uniform_tree
from dgseg.dg.fields import evaluate
from dgseg.errors import CaseError
from dgseg.figures import plot_case
from dgseg.io.series_mesh import (
    SeriesStep,
    element_boxes,
    element_edges,
    read_series_steps,
    sample_2d,
)
from dgseg.io.xdmf import XdmfSeriesWriter
from dgseg.problems import column_case, section_case

ROUND = 12  # decimals: faces compared as sets of rounded coordinates


def segment_set(segs: np.ndarray) -> set[tuple[float, ...]]:
    """Segments as a set of rounded ``(x0, z0, x1, z1)``, each with its lower end first."""
    out = set()
    for (a, b), (c, d) in np.asarray(segs):
        p, q = sorted([(round(a, ROUND), round(b, ROUND)), (round(c, ROUND), round(d, ROUND))])
        out.add((*p, *q))
    return out


def rectangle_faces(lo: np.ndarray, hi: np.ndarray) -> set[tuple[float, ...]]:
    """The faces of a mesh of rectangles, brute force: every side of every rectangle, without a
    side that holds another rectangle's side strictly inside it (a hanging face: its finer
    halves are the faces)."""
    sides = set()
    for (x0, z0), (x1, z1) in zip(lo, hi, strict=True):
        sides |= segment_set([[(x0, z0), (x1, z0)], [(x0, z1), (x1, z1)]])
        sides |= segment_set([[(x0, z0), (x0, z1)], [(x1, z0), (x1, z1)]])

    def covers(big, small):
        if big == small:
            return False
        if big[1] == big[3] == small[1] == small[3]:  # both on one line z = c
            return big[0] <= small[0] and small[2] <= big[2]
        if big[0] == big[2] == small[0] == small[2]:  # both on one line x = c
            return big[1] <= small[1] and small[3] <= big[3]
        return False

    return {s for s in sides if not any(covers(s, o) for o in sides)}


# ------------------------------------------------------------------------ uniform meshes


def test_uniform_section_edges_are_the_element_faces(tmp_path):
    """8 x 4 elements: nx (nz + 1) + nz (nx + 1) = 76 faces on the element boundaries of the
    run's mesh, on every picture; with two sub-cells per element (the XDMF cells are the
    sub-cells) still the element faces, not the sub-cells'."""
    case = section_case(
        mesh__nx=8, mesh__nz=4, time__end=0.5, output__every=0.25, output__subcells=2
    ).replace({"plot.mesh": True, "plot.times": [0.25]})
    res = dgseg.run(case, tmp_path, quiet=True)
    drawn = plot_case(case, tmp_path)
    semi = res.semi
    x = np.r_[semi.x0, semi.x0[-1] + semi.hx]
    z = np.r_[semi.z0, semi.z0[-1] + semi.hz]
    X0, Z0 = np.meshgrid(x[:-1], z[:-1], indexing="ij")
    lo = np.column_stack([X0.ravel(), Z0.ravel()])
    expected = rectangle_faces(lo, lo + [semi.hx, semi.hz])
    assert len(expected) == 8 * 5 + 4 * 9
    assert len(drawn) == 2
    for d in drawn:
        assert d["edges"].shape == (76, 2, 2)
        assert segment_set(d["edges"]) == expected
    # the picture itself is unchanged by the edges: the DG solution on the sampling grid
    off = plot_case(case.replace({"plot.mesh": False}), tmp_path)
    np.testing.assert_array_equal(off[-1]["phi"], drawn[-1]["phi"])


def test_mesh_false_draws_no_edges(tmp_path):
    case = section_case(mesh__nx=6, mesh__nz=3, time__end=0.2, output__every=0.2)
    assert case.replace({"plot.times": []}).data["plot"]["mesh"] is False  # the default
    dgseg.run(case, tmp_path, quiet=True)
    for changes in ({"plot.times": []}, {"plot.mesh": False}):
        for d in plot_case(case.replace(changes), tmp_path):
            assert d["edges"].shape == (0, 2, 2)


def test_uniform_column_edges_span_the_whole_time(tmp_path):
    """Scene z on a fixed mesh: nz + 1 horizontal lines at the element ends, across the whole
    space-time picture (from half a save interval before the first step to half after the
    last, where matplotlib's cells end)."""
    case = column_case(mesh__nz=6, time__end=0.4, output__every=0.1).replace({"plot.mesh": True})
    res = dgseg.run(case, tmp_path, quiet=True)
    (d,) = plot_case(case, tmp_path)
    e = d["edges"]
    assert e.shape == (7, 2, 2)
    np.testing.assert_allclose(np.sort(e[:, 0, 1]), np.r_[res.semi.z0, 1.0], atol=1e-14)
    np.testing.assert_array_equal(e[:, 0, 1], e[:, 1, 1])  # horizontal
    np.testing.assert_allclose(e[:, 0, 0], -0.05, atol=1e-14)
    np.testing.assert_allclose(e[:, 1, 0], 0.45, atol=1e-14)
    np.testing.assert_allclose(d["x"], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-14)


def test_exact_section_draws_the_case_mesh(tmp_path):
    doc = copy.deepcopy(section_case().data["_input"])
    doc.update(kind="exact", name="exact-mesh")
    for key in ("initial", "solver", "time", "adapt"):
        doc.pop(key, None)
    doc["mesh"].update(nx=5, nz=2)
    doc["plot"] = {"mesh": True}
    case = Case.from_dict(doc)
    dgseg.run_case(case, tmp_path)
    (d,) = plot_case(case, tmp_path)
    assert d["edges"].shape == (5 * 3 + 2 * 6, 2, 2)
    assert {s[0] for s in segment_set(d["edges"])} == {
        round(v, ROUND) for v in np.linspace(0.0, case.mesh.length, 6)
    }


def test_exact_column_draws_the_case_mesh(tmp_path):
    doc = copy.deepcopy(column_case(mesh__nz=5).data["_input"])
    doc.update(kind="exact", name="exact-column-mesh")
    for key in ("solver", "adapt"):
        doc.pop(key, None)
    doc["plot"] = {"mesh": True}
    case = Case.from_dict(doc)
    dgseg.run_case(case, tmp_path)
    (d,) = plot_case(case, tmp_path)
    e = d["edges"]
    np.testing.assert_allclose(e[:, 0, 1], np.linspace(0.0, 1.0, 6), atol=1e-15)
    np.testing.assert_array_equal(e[:, 1, 1], e[:, 0, 1])
    t = d["x"]  # from the first to the last column of the picture
    assert np.all(e[:, 0, 0] < t[0]) and np.all(e[:, 1, 0] > t[-1])


# ------------------------------------------------------------------------- adapted column


def test_adapted_column_edges_follow_every_saved_mesh(tmp_path):
    """An adapted column run (levels 3): at each saved time, the drawn element ends are the
    faces of the tree saved with that step (``/raw``, independent of the XDMF mesh the figure
    reads), and the drawn phi is the DG solution on that step's mesh (p = 1, one sub-cell)."""
    case = column_case(
        initial__kind="normally-graded",
        initial__phi=0.4,
        mesh__nz=8,
        mesh__levels=3,
        solver__limiter="venkat",
        time__end=0.3,
        output__every=0.05,
    ).replace({"plot.mesh": True})
    res = dgseg.run(case, tmp_path, quiet=True)
    (d,) = plot_case(case, tmp_path)
    times, e = d["x"], d["edges"]
    assert np.all(e[:, 0, 1] == e[:, 1, 1])
    semi = res.semi
    changed = 0
    with h5py.File(tmp_path / f"{case.name}.h5", "r") as f:
        trees = [
            Tree.from_arrays({k: f[f"raw/{i:06d}/{k}"][()] for k in Tree.ARRAYS})
            for i in range(len(times))
        ]
        coefficients = [f[f"raw/{i:06d}/coefficients"][()] for i in range(len(times))]
    for i, (t, tree) in enumerate(zip(times, trees, strict=True)):
        here = e[(e[:, 0, 0] < t) & (t < e[:, 1, 0])]
        faces = np.r_[tree.corner()[:, 0], 1.0]
        assert here.shape[0] == tree.n + 1
        np.testing.assert_allclose(np.sort(here[:, 0, 1]), faces, atol=1e-13)
        semi.set_tree(tree)
        np.testing.assert_allclose(
            d["phi"][:, i], evaluate(semi, coefficients[i], None, d["z"]), atol=1e-12
        )
        changed += i > 0 and not tree.same_as(trees[i - 1])
    assert changed >= 2  # the mesh did move with the shocks
    assert max(t.n for t in trees) > 8 and d["elements"] == trees[-1].n


# ------------------------------------------------------------ adapted section (synthetic)


def phi_bilinear(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """A field in [0, 1], bilinear on every element (so the figure must reproduce it)."""
    return 0.2 + 0.1 * x + 0.3 * z + 0.05 * x * z


def quad_output_mesh(tree: Tree, length: float, nsub: int) -> tuple[np.ndarray, np.ndarray]:
    """The discontinuous output mesh of ``dgseg.dg.fields.output_mesh`` on the leaves of a
    quadtree: nsub x nsub sub-cells per element, every element with its own points."""
    lo, h = tree.corner((length, 1.0)), tree.size((length, 1.0))
    s = np.linspace(0.0, 1.0, nsub + 1)
    X, Z = np.repeat(s, nsub + 1), np.tile(s, nsub + 1)
    x = (lo[:, 0:1] + h[:, 0:1] * X).ravel()
    z = (lo[:, 1:2] + h[:, 1:2] * Z).ravel()
    n1 = nsub + 1
    i, j = np.meshgrid(np.arange(nsub), np.arange(nsub), indexing="ij")
    a = (i * n1 + j).ravel()
    local = np.column_stack([a, a + n1, a + n1 + 1, a + 1])
    cells = (np.arange(tree.n)[:, None, None] * n1 * n1 + local[None]).reshape(-1, 4)
    return np.column_stack([x, z, np.zeros_like(x)]), cells


def refined_trees() -> list[Tree]:
    """Three meshes of a 4 x 2 section: uniform, one corner refined twice (2:1 balance adds
    more), and a band refined once."""
    t0 = uniform_tree((4, 2))
    marks = np.zeros(t0.n, dtype=int)
    marks[0] = 1
    t1 = adapt_tree(t0, marks, 3)
    marks = np.zeros(t1.n, dtype=int)
    marks[0] = 1
    t1 = adapt_tree(t1, marks, 3)
    band = np.where(t0.corner()[:, 1] > 0.4, 1, 0)
    t2 = adapt_tree(t0, band, 3)
    return [t0, t1, t2]


def write_synthetic_section(outdir: Path, name: str, nsub: int, length: float) -> list[Tree]:
    """A series with one quadtree mesh per step, as an adapted section writes it: points,
    cells, phi and the level of every cell per step (``XdmfSeriesWriter``)."""
    trees = refined_trees()
    pts, cells = quad_output_mesh(trees[0], length, nsub)
    w = XdmfSeriesWriter(outdir, name, pts, cells)
    for k, tree in enumerate(trees):
        pts, cells = quad_output_mesh(tree, length, nsub)
        w.write_step(
            0.5 * k,
            {"phi": phi_bilinear(pts[:, 0], pts[:, 1])},
            mesh=(pts, cells),
            cell_fields={"level": np.repeat(tree.level, nsub * nsub).astype(float)},
        )
    return trees


def adapted_section_case(nsub: int, times: list[float]) -> Case:
    """A figure-2(a) section case marked as adapted (``levels = 3``).  Built around the
    validation, which accepts levels > 0 for scene z only so far: the figures read the output
    file, not the scheme, so the case only names the files and the labels."""
    base = section_case(mesh__nx=4, mesh__nz=2, output__subcells=nsub).replace(
        {"plot.mesh": True, "plot.times": times, "plot.exact_lines": False}
    )
    data = copy.deepcopy(base.data)
    data["mesh"]["levels"] = 3
    return Case(data)


def test_edges_of_a_hanging_face_are_its_finer_halves():
    """2 x 1 rectangles on [0, 2] x [0, 1], the left one cut in four: 15 faces, the left
    rectangle's right side drawn as its two halves."""
    lo = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [0.5, 0.5], [1.0, 0.0]])
    hi = lo + np.array([[0.5, 0.5]] * 4 + [[1.0, 1.0]])
    segs = element_edges(lo, hi)
    assert segs.shape == (15, 2, 2)
    got = segment_set(segs)
    assert (1.0, 0.0, 1.0, 0.5) in got and (1.0, 0.5, 1.0, 1.0) in got
    assert (1.0, 0.0, 1.0, 1.0) not in got
    assert got == rectangle_faces(lo, hi)


@pytest.mark.parametrize("nsub", [1, 2])
def test_adapted_section_figures_draw_each_steps_mesh(tmp_path, nsub):
    """The synthetic adapted section: the picture of each step carries the faces of that step's
    quadtree (count and coordinates, brute-force faces of its leaves), and its phi is the
    bilinear field the output holds."""
    case = adapted_section_case(nsub, [0.0, 0.5])
    trees = write_synthetic_section(tmp_path, case.name, nsub, case.mesh.length)
    drawn = plot_case(case, tmp_path)
    assert [d["step"] for d in drawn] == [0, 1, 2]
    ext = (case.mesh.length, 1.0)
    for d, tree in zip(drawn, trees, strict=True):
        lo, size = tree.corner(ext), tree.size(ext)
        faces = rectangle_faces(lo, lo + size)
        assert d["edges"].shape[0] == len(faces)
        assert segment_set(d["edges"]) == faces
        assert d["elements"] == tree.n
        X, Z = np.meshgrid(d["x"], d["z"])
        np.testing.assert_allclose(d["phi"], phi_bilinear(X, Z), rtol=0, atol=1e-13)
        # the sampling resolves the smallest element: 2 (p + 1) = 4 samples across it
        assert np.min(np.diff(d["x"])) <= size[:, 0].min() / 4 * (1 + 1e-12)
    assert len(trees[1].level) > len(trees[0].level)  # hanging faces exist in step 1
    assert segment_set(drawn[0]["edges"]) != segment_set(drawn[1]["edges"])
    # the layout reader sees one mesh per step, and the level field of each
    steps = read_series_steps(tmp_path / f"{case.name}.h5")
    assert [s.level.max() for s in steps] == [0, 2, 1]
    lo, hi = element_boxes(steps[1].points, steps[1].cells, nsub)
    assert lo.shape[0] == trees[1].n


def test_element_boxes_check_the_subcells():
    tree = uniform_tree((2, 2))
    pts, cells = quad_output_mesh(tree, 1.0, 2)
    assert element_boxes(pts, cells, 2)[0].shape == (4, 2)
    with pytest.raises(ValueError, match="sub-cells"):
        element_boxes(pts, cells, 3)
    # one sub-cell: every cell is an element, even if the writer shared the points
    lo, hi = element_boxes(pts, cells, 1)
    assert lo.shape == (16, 2)


# ----------------------------------------------------------------------------- bad values


@pytest.mark.parametrize("value", ["yes", 1, 0.0, [True]])
def test_bad_plot_mesh_is_one_line(value):
    with pytest.raises(CaseError) as e:
        section_case().replace({"plot.mesh": value})
    msg = str(e.value)
    assert "plot.mesh" in msg and "true or false" in msg and "\n" not in msg


def test_bad_plot_mesh_exits_2(tmp_path, capsys):
    src = (Path(__file__).parents[1] / "cases" / "column-graded-adaptive.toml").read_text()
    path = tmp_path / "column-graded-adaptive.toml"
    path.write_text(src + '\n[plot]\nmesh = "yes"\n')
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "plot.mesh" in err
    assert not (tmp_path / "out" / "column-graded-adaptive.h5").exists()


def test_samples_on_faces_belong_to_a_cell():
    """Samples exactly on the faces of an adapted mesh, whose two sides were computed from two
    elements' corners and differ in the last bits: each is in a cell (no hole in the picture)
    and takes the field's value."""
    tree = uniform_tree((10, 5))
    for _ in range(3):
        c = tree.corner((0.7, 1.0))
        tree = adapt_tree(tree, (np.abs(c[:, 1] - 0.3 - 0.5 * c[:, 0]) < 0.1).astype(int), 3)
    pts, cells = quad_output_mesh(tree, 0.7, 1)
    step = read_like_writer(pts, cells, tree)
    lo, hi = tree.corner((0.7, 1.0)), tree.corner((0.7, 1.0)) + tree.size((0.7, 1.0))
    x = np.unique(np.r_[lo[:, 0], hi[:, 0]])
    z = np.unique(np.r_[lo[:, 1], hi[:, 1]])
    phi = sample_2d(step, x, z)
    X, Z = np.meshgrid(x, z)
    np.testing.assert_allclose(phi, phi_bilinear(X, Z), rtol=0, atol=1e-13)


def read_like_writer(pts: np.ndarray, cells: np.ndarray, tree: Tree) -> SeriesStep:
    """The step a reader of the layout gets for this mesh (no file needed)."""
    return SeriesStep(
        0.0, pts, cells, phi_bilinear(pts[:, 0], pts[:, 1]), tree.level.astype(float), "/mesh"
    )


def test_cli_plots_an_adapted_column_with_its_mesh(tmp_path, capsys):
    """``dgseg run`` on an adaptive column case with ``[plot] mesh = true`` (the refusal of
    [plot] with levels > 0 is gone): exit 0 and the picture written."""
    src = (Path(__file__).parents[1] / "cases" / "column-graded-adaptive.toml").read_text()
    src = src.replace("nz = 20", "nz = 8").replace("levels = 5", "levels = 2")
    src = src.replace("end = 1.0", "end = 0.2")
    path = tmp_path / "column-graded-adaptive.toml"
    path.write_text(src + "\n[plot]\nmesh = true\n")
    assert main(["run", str(path), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    assert (tmp_path / "out" / "column-graded-adaptive.png").stat().st_size > 1000
    assert "column-graded-adaptive.png" in capsys.readouterr().out
