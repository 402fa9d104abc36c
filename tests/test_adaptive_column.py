"""The adaptive column (``[mesh] levels > 0``, scene z): the semidiscretisation on a non-uniform
mesh, mass and bounds through runs with adaptation, the error against ``dgseg.exact`` as the
levels grow, restart, and the per-step meshes of the output (meshio, pyvista, ParaView)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.dg import kernels
from dgseg.dg.adapt import uniform_tree
from dgseg.dg.adaptive_column import AdaptiveColumn1D
from dgseg.dg.callbacks import AdaptCallback
from dgseg.dg.fields import eval_basis_1d, initial_adapted, mass, output_mesh, project_initial
from dgseg.dg.semidiscretisation import Column1D
from dgseg.dg.tables import tables_1d
from dgseg.dg.timestepping import Callback, integrate
from dgseg.errors import CaseError
from dgseg.io.xdmf import read_series_meshes
from dgseg.physics import make_flux
from dgseg.problems import column_case, section_case
from dgseg.runs.compose import build_semidiscretisation, initial_profile, make_limiter
from dgseg.runs.transient import adapt_marks

PARAVIEW_CHECK = next(
    (
        d / "shared" / "tools" / "paraview_check.py"
        for d in Path(__file__).resolve().parents
        if (d / "shared" / "tools" / "paraview_check.py").exists()
    ),
    None,
)


def graded(**changes) -> dgseg.Case:
    """The graded column (species 1 on top, phi = 0.4: a fan and two shocks), to t = 0.5."""
    base = dict(
        initial__kind="normally-graded",
        initial__phi=0.4,
        mesh__nz=10,
        solver__limiter="venkat",
        compare="exact",
        time__end=0.5,
        output__every=0.5,
    )
    return column_case(**(base | changes))


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("p", [0, 1, 3])
def test_uniform_tree_is_the_uniform_column(p, backend):
    """On the uniform tree of level 2 over 5 elements the adaptive RHS is Column1D's on 20."""
    flux = make_flux("tunuguntla", 2.0, "constant")
    t = tables_1d(p)
    col = Column1D(t, 20, flux, S=1.0, backend=backend)
    ada = AdaptiveColumn1D(t, 5, 2, flux, S=1.0, backend=backend, tree=uniform_tree(5, 2))
    U = project_initial(col, lambda z: 0.5 + 0.4 * np.sin(7 * z))
    np.testing.assert_allclose(ada.rhs(U)[0], col.rhs(U)[0], rtol=0, atol=1e-12)
    assert ada.stable_dt() == col.stable_dt()


def test_nonuniform_rhs_numba_equals_numpy():
    """A graded mesh (levels 0..3): the fused kernels and the numpy reference agree."""
    flux = make_flux("tunuguntla", 1.26**3, "constant")
    ada = AdaptiveColumn1D(tables_1d(2), 6, 3, flux, S=1.5)
    U = initial_adapted(ada, lambda z: np.where(z > 0.55, 1.0, 0.0), _marks(graded(mesh__levels=3)))
    assert ada.tree.level.max() == 3 and ada.tree.level.min() == 0
    np.testing.assert_allclose(ada.rhs(U)[0], ada.rhs_numpy(U)[0], rtol=0, atol=1e-11)


def _marks(case):
    return adapt_marks(case)


class _Check(Callback):
    """After every step: the mass, the means and the check-point values."""

    def __init__(self, semi, mass0):
        self.semi, self.mass0 = semi, mass0
        self.worst_mass = 0.0
        self.lo, self.hi = np.inf, -np.inf
        self.sizes = set()

    def after_step(self, state, U_old):
        t = self.semi.tables
        assert state.U.shape == self.semi.shape
        self.worst_mass = max(self.worst_mass, abs(mass(self.semi, state.U) - self.mass0))
        vals = state.U @ t.Vc.T
        self.lo = min(self.lo, float(vals.min()), float((state.U @ t.mean).min()))
        self.hi = max(self.hi, float(vals.max()), float((state.U @ t.mean).max()))
        self.sizes.add(self.semi.n)
        return False


@pytest.mark.parametrize(
    "kind, p, limiter",
    [("normally-graded", 1, "venkat"), ("uniform", 2, "tvb"), ("uniform", 3, "bounds")],
)
def test_mass_and_bounds_after_every_adaptation(kind, p, limiter):
    """Through a run that adapts every other step (checked after each adaptation, which comes
    last among the callbacks): mass to 1e-12 relative, means and check points in [0, 1]."""
    case = graded(
        initial__kind=kind, solver__order=p, solver__limiter=limiter, mesh__levels=4, time__end=0.3
    )
    semi = build_semidiscretisation(case)
    marks = _marks(case)
    U0 = initial_adapted(semi, initial_profile(case), marks)
    m0 = mass(semi, U0)
    dt = 0.9 * semi.stable_dt()
    adapt = AdaptCallback(semi, marks, case.adapt.every, dt)
    check = _Check(semi, m0)
    integrate(U0, 0.0, 0.3, dt, semi.rhs, make_limiter(case, semi), "ssprk3", [adapt, check])
    assert adapt.adaptations > 10
    assert len(check.sizes) > 3  # the mesh did change
    assert check.worst_mass <= 1e-12 * m0
    assert check.lo >= -1e-13 and check.hi <= 1 + 1e-13


@pytest.mark.parametrize("kind", ["normally-graded", "uniform"])
def test_error_falls_as_levels_grow_at_fewer_dofs(kind):
    """The L1 error against ``dgseg.exact`` falls with every level, and the adapted mesh of
    level 4 is nearly as good as the uniform mesh of its finest h (measured: 1.01 times its
    error for the graded column, 1.10 for the uniform fill, whose shocks start at the walls
    on the coarse mesh) with fewer degrees of freedom (measured: 0.6 and 0.25 times)."""
    errs, dofs = [], []
    for L in range(5):
        res = dgseg.run(
            graded(initial__kind=kind, **({"mesh__levels": L} if L else {})),
            write=False,
            quiet=True,
        )
        errs.append(res.summary["l1_error"])
        dofs.append(res.summary["dofs_max"])
        assert res.summary["mass_balance"] < 1e-12
    assert all(b < 0.85 * a for a, b in zip(errs, errs[1:], strict=False)), errs
    uni = dgseg.run(graded(initial__kind=kind, mesh__nz=160), write=False, quiet=True)
    assert errs[-1] <= 1.15 * uni.summary["l1_error"], (errs[-1], uni.summary["l1_error"])
    assert dofs[-1] < 0.7 * uni.summary["dofs"], (dofs[-1], uni.summary["dofs"])


def test_levels_zero_is_the_uniform_run_bit_for_bit():
    """``mesh.levels = 0`` builds the uniform Column1D and gives the same coefficients."""
    a = dgseg.run(graded(), write=False, quiet=True)
    b = dgseg.run(graded(mesh__levels=0), write=False, quiet=True)
    assert type(a.semi) is Column1D and type(b.semi) is Column1D
    assert np.array_equal(a.U, b.U)


def test_restart_of_an_adaptive_run_gives_the_same_answer(tmp_path):
    """Run to t = 0.3, restart to 0.5 from the saved step (its tree read back): the same
    coefficients on the same mesh as a straight run to 0.5."""
    first = graded(mesh__levels=3, time__end=0.3, output__every=0.1, compare="none")
    dgseg.run(first, tmp_path / "a", quiet=True)
    longer = first.replace({"time.end": 0.5})
    res = dgseg.run(longer, tmp_path / "a", quiet=True, restart=True)
    straight = dgseg.run(longer, tmp_path / "b", quiet=True)
    assert res.semi.tree.same_as(straight.semi.tree)
    assert np.max(np.abs(res.U - straight.U)) < 1e-13
    assert res.summary["mass_balance"] < 1e-12
    with h5py.File(tmp_path / "a" / "column.h5") as f:
        assert np.allclose(f["time"][()], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    # a restart with another mesh, or without levels, is refused in one line
    for changes in ({"mesh.nz": 12}, {"mesh.levels": 0}):
        with pytest.raises(CaseError) as e:
            dgseg.run(longer.replace(changes), tmp_path / "a", quiet=True, restart=True)
        assert "--restart" in str(e.value)


@pytest.fixture(scope="module")
def adaptive_output(tmp_path_factory):
    out = tmp_path_factory.mktemp("adaptive")
    case = graded(mesh__levels=3, output__every=0.1, compare="none")
    return out, dgseg.run(case, out, quiet=True)


def test_output_has_a_mesh_per_step_and_opens_with_meshio_and_pyvista(adaptive_output):
    """Each saved step has its own mesh (stored when it changed), the level as a cell field;
    meshio's reader gives every step's fields on it, pyvista reads the last step, and the last
    step is the final state; the JSON has the element counts."""
    out, res = adaptive_output
    steps = read_series_meshes(out / "column.xdmf")
    assert [round(s[0], 12) for s in steps] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    for _, pts, cells, pd, cd in steps:
        assert pd["phi"].shape == (pts.shape[0],) and cd["level"].shape == (cells.shape[0],)
    assert len({s[1].shape for s in steps}) > 2  # the mesh changed between saves
    om = output_mesh(res.semi, res.case.output.subcells)
    t, pts, cells, pd, cd = steps[-1]
    assert np.array_equal(pts, om.points) and np.array_equal(cells, om.cells)
    assert np.array_equal(pd["phi"], om.values(res.U))
    assert cd["level"].max() == 3
    s = res.summary
    assert s["elements_final"] == res.semi.n and s["elements_max"] >= s["elements_final"]
    assert s["dofs_max"] == 2 * s["elements_max"]
    pv = pytest.importorskip("pyvista")
    reader = pv.get_reader(str(out / "column.xdmf"))
    assert len(reader.time_values) == 6
    reader.set_active_time_value(reader.time_values[-1])
    grid = reader.read()
    while hasattr(grid, "n_blocks"):
        grid = grid[0]
    assert grid.n_points == pts.shape[0] and grid.n_cells == cells.shape[0]
    np.testing.assert_allclose(grid.point_data["phi"], pd["phi"])
    np.testing.assert_allclose(grid.cell_data["level"], cd["level"])
    # phi_at_points on the adapted mesh: each element's own polynomial (at its midpoint)
    semi = res.semi
    z = semi.z0 + 0.5 * semi.h
    want = res.U @ eval_basis_1d(semi.tables.p, np.array([0.5]))[0]
    np.testing.assert_allclose(res.phi_at_points(None, z), want, rtol=0, atol=1e-14)


@pytest.mark.skipif(
    PARAVIEW_CHECK is None or shutil.which("pvpython") is None, reason="no ParaView"
)
def test_paraview_reads_the_adapted_output(adaptive_output):
    out, _ = adaptive_output
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    for field in ("phi", "level"):
        r = subprocess.run(
            ["pvpython", "--force-offscreen-rendering", str(PARAVIEW_CHECK)]
            + [str(out / "column.xdmf"), field],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert "6 time steps" in r.stdout


@pytest.mark.parametrize(
    "changes, key",
    [
        ({"mesh.levels": 13}, "mesh.levels"),
        ({"mesh.levels": -1}, "mesh.levels"),
        ({"mesh.levels": 1.5}, "mesh.levels"),
        ({"mesh.levels": 2, "adapt.coarsen": 0.5}, "adapt.coarsen"),
        ({"mesh.levels": 2, "adapt.every": 0}, "adapt.every"),
        ({"mesh.levels": 2, "adapt.indicator": "magic"}, "adapt.indicator"),
        ({"adapt.refine": 0.001}, "adapt.coarsen"),
    ],
)
def test_bad_adapt_keys_are_one_line_errors(changes, key):
    with pytest.raises(CaseError) as e:
        graded().replace(changes)
    assert key in str(e.value) and "\n" not in str(e.value)


def test_section_takes_levels_in_both_modes():
    """Both routes of the section adapt (tests/test_adaptive_section.py for the time-dependent
    one, tests/test_adaptive_march.py for the x-march): neither is refused."""
    for mode in ("transient", "steady"):
        assert section_case(time__mode=mode, mesh__levels=2).mesh.levels == 2


@pytest.mark.skipif(kernels.default_backend() != "numba", reason="timing-free, but numba path")
def test_modal_indicator_runs_and_conserves():
    res = dgseg.run(
        graded(mesh__levels=3, adapt__indicator="modal", adapt__refine=0.01, adapt__coarsen=0.002),
        write=False,
        quiet=True,
    )
    assert res.summary["mass_balance"] < 1e-12
    assert (
        res.summary["l1_error"]
        < 0.5 * dgseg.run(graded(), write=False, quiet=True).summary["l1_error"]
    )


@pytest.mark.parametrize("kind", ["venkat", "tvb"])
def test_slope_limiters_numba_equal_numpy_on_a_graded_mesh(kind):
    """The slope limiters with a threshold per element (h_j) equal their numpy reference."""
    flux = make_flux("tunuguntla", 2.0, "constant")
    out = []
    for backend in ("numba", "numpy"):
        rng = np.random.default_rng(3)
        ada = AdaptiveColumn1D(tables_1d(2), 8, 3, flux, S=1.0, backend=backend)
        ada.adapt(np.array([1, 1, 0, 0, 1, 0, 0, 0]), np.zeros((8, ada.tables.nb)))
        ada.adapt(np.where(ada.tree.level > 0, 1, 0), np.zeros(ada.shape))
        U = np.ascontiguousarray(rng.normal(0.5, 0.3, ada.shape))
        n = ada._slope_limit(U, kind, 20.0, 5.0)
        out.append((n, U))
    assert out[0][0] == out[1][0] > 0
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=0, atol=1e-14)
