"""Every DG case key, CLI path and environment variable that no other test exercised (issue 12),
each checked against something that would fail if it were ignored: an exact solution, the
output's own shape, or the same run with the key at its default."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.cli import main
from dgseg.exact import SegregationFlux, column_shocks, column_solution
from dgseg.runs.exact import run_exact

CASES = Path(__file__).parents[1] / "cases"


def column(**changes) -> dgseg.Case:
    doc = {
        "name": "col",
        "scene": "z",
        "mixture": {"size_ratio": 2.0, "a": 1.0},
        "flow": {"S": 1.0},
        "initial": {"kind": "uniform", "phi": 0.4},
        "mesh": {"nz": 40},
        "solver": {"order": 1},
        "time": {"end": 0.5},
        "output": {"every": 0.5},
    }
    return dgseg.Case.from_dict(doc).replace(changes)


def section(**changes) -> dgseg.Case:
    case = dgseg.Case.from_toml(CASES / "fig2a-homogeneous-simple-shear.toml")
    base = {"mesh.nx": 20, "mesh.nz": 10, "mesh.length": 1.0, "time.end": 0.6}
    return case.replace(base | {"output.every": 0.6, "time.steady_tol": 0.0} | changes)


def test_normally_graded_fill_converges_to_the_exact_column():
    """initial.kind = "normally-graded" (species 1 on top, three shocks/fans in flight)."""
    errs = []
    for nz in (40, 80, 160):
        s = dgseg.run(
            column(**{"initial.kind": "normally-graded", "mesh.nz": nz, "compare": "exact"}),
            write=False,
            quiet=True,
        ).summary
        errs.append(s["l1_error"])
    # measured 1.21e-2, 6.87e-3, 3.63e-3 (orders 0.82, 0.92): first order with shocks and a fan
    assert errs[0] < 2e-2
    assert np.all(np.log2(np.array(errs[:-1]) / errs[1:]) > 0.7), errs


def test_limiter_none_really_turns_limiting_off():
    """Without a limiter a p = 1 shock overshoots; with ``bounds`` it stays in [0, 1]."""
    args = {"initial.kind": "normally-graded", "time.end": 0.1, "output.every": 0.1}
    off = dgseg.run(column(**args, **{"solver.limiter": "none"}), write=False, quiet=True)
    on = dgseg.run(column(**args, **{"solver.limiter": "bounds"}), write=False, quiet=True)
    assert off.summary["phi_max"] > 1.0 + 1e-3 or off.summary["phi_min"] < -1e-3
    assert -1e-13 <= on.summary["phi_min"] and on.summary["phi_max"] <= 1.0 + 1e-13
    assert off.summary["mass_balance"] < 1e-12  # no limiter, still conservative


def test_tvb_M_leaves_slopes_below_M_h2_alone():
    """tvb_M: a slope below M h^2 is kept; with M huge every slope is, which is the ``bounds``
    run to the bit, while the TVD minmod limiter (M = 0) changes the answer."""
    tvb = {"solver.limiter": "tvb"}
    huge = dgseg.run(section(**tvb, **{"solver.tvb_M": 1e12}), write=False, quiet=True).U
    tvd = dgseg.run(section(**tvb, **{"solver.tvb_M": 0.0}), write=False, quiet=True).U
    bounds = dgseg.run(section(**{"solver.limiter": "bounds"}), write=False, quiet=True).U
    assert np.array_equal(huge, bounds)
    assert np.abs(tvd - bounds).max() > 1e-3


def test_venkat_K_tends_to_no_slope_limiting():
    """eps^2 = (K h)^3: a huge K leaves the slopes alone (as ``bounds`` does), K = 5 does not."""
    runs = {
        K: dgseg.run(section(**{"solver.venkat_K": K}), write=False, quiet=True).U
        for K in (5.0, 1e4)
    }
    bounds = dgseg.run(section(**{"solver.limiter": "bounds"}), write=False, quiet=True).U
    assert np.abs(runs[1e4] - bounds).max() < 1e-6
    assert np.abs(runs[5.0] - bounds).max() > 1e-3


def test_exact_kind_on_scene_z_writes_the_exact_column(tmp_path):
    doc = {
        "name": "exact-col",
        "kind": "exact",
        "scene": "z",
        "mixture": {"size_ratio": 2.0, "a": 1.0},
        "flow": {"S": 1.0},
        "initial": {"kind": "normally-graded", "phi": 0.4},
        "mesh": {"nz": 20},
        "time": {"end": 0.8},
        "output": {"every": 0.2, "subcells": 2},
    }
    res = run_exact(dgseg.Case.from_dict(doc), tmp_path)
    flux = SegregationFlux(2.0)
    with h5py.File(tmp_path / "exact-col.h5") as f:
        times = f["time"][()]
        z = f["mesh/points"][:, 0]
        assert np.allclose(times, [0.0, 0.2, 0.4, 0.6, 0.8])
        assert z.size == 20 * 2 + 1  # shared points of the line mesh, 2 sub-cells per element
        for i, t in enumerate(times):
            want = column_solution(t, z, 1.0, flux, 0.4, "normally-graded")
            assert np.array_equal(f[f"steps/{i:06d}/phi"][()], want)
    for t, rec in zip(res.summary["shocks"]["time"], res.summary["shocks"]["z"], strict=True):
        want = column_shocks(t, 1.0, flux, 0.4, "normally-graded")
        for k, v in want.items():
            assert (rec[k] is None) == (not np.isfinite(v))
            if rec[k] is not None:
                assert rec[k] == pytest.approx(v, abs=1e-14)


def test_compare_exact_on_the_section_falls_with_h():
    errs = []
    for n in (1, 2):
        case = section(
            **{"mesh.nx": 20 * n, "mesh.nz": 10 * n, "time.end": 8.0, "output.every": 8.0}
        ).replace({"compare": "exact", "time.steady_tol": 1e-9})
        s = dgseg.run(case, write=False, quiet=True).summary
        assert 0.0 < s["l1_error"] <= s["max_error"] and s["steady"]
        errs.append(s["l1_error"])
    assert 1.5 < errs[0] / errs[1] < 2.8, errs  # first order with shocks


def test_output_subcells_sets_the_xdmf_mesh(tmp_path):
    res = dgseg.run(section(**{"output.subcells": 3}), tmp_path, quiet=True)
    with h5py.File(res.paths["h5"]) as f:
        assert f["mesh/cells"].shape == (20 * 10 * 9, 4)
        assert f["mesh/points"].shape[0] == 20 * 10 * 16


def _write(tmp_path: Path, case: dgseg.Case, plot: dict | None = None) -> Path:
    """The case as a TOML file (the CLI reads files)."""
    doc = dict(case.data["_input"])
    if plot is not None:
        doc["plot"] = plot
    lines = []
    for key, value in doc.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {json.dumps(value)}")
    for key, value in doc.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in value.items()]
    path = tmp_path / f"{case.name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_no_plot_skips_the_figures_and_plot_writes_them(tmp_path):
    path = _write(tmp_path, section(**{"output.every": 0.3}), {"times": [0.3]})
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet", "--no-plot"]) == 0
    assert not list(out.glob("*.png"))
    assert main(["plot", str(path), "-o", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == [f"fig2a-homogeneous-simple-shear-t{t}.png" for t in ("0.3", "0.6")]


def test_plot_exact_lines_false_draws_none(tmp_path):
    case = section()
    dgseg.run(case, tmp_path, quiet=True)
    from dgseg.figures import plot_case

    with_lines = plot_case(case.replace({"plot.times": []}), tmp_path)[-1]
    without = plot_case(case.replace({"plot.exact_lines": False}), tmp_path)[-1]
    assert with_lines["shocks"] and not without["shocks"]


def test_restart_refusals(tmp_path, capsys):
    path = _write(tmp_path, section())
    out = tmp_path / "out"
    # nothing to continue from
    assert main(["run", str(path), "-o", str(out), "--quiet", "--restart"]) == 2
    assert "no earlier run" in capsys.readouterr().err
    # an earlier run on another mesh
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 0
    other = _write(tmp_path, section(**{"mesh.nx": 10}))
    assert main(["run", str(other), "-o", str(out), "--quiet", "--restart"]) == 2
    assert "another mesh" in capsys.readouterr().err
    # the steady mode has no time to continue in
    steady = _write(tmp_path, section(**{"time.mode": "steady"}))
    assert main(["run", str(steady), "-o", str(out), "--quiet", "--restart"]) == 2
    assert "--restart" in capsys.readouterr().err


@pytest.mark.parametrize("env", [{"DGSEG_BACKEND": "numpy"}, {"DGSEG_THREADS": "2"}])
def test_environment_variables_reach_the_kernels(tmp_path, env):
    """DGSEG_BACKEND / DGSEG_THREADS are read at start-up; the answer does not change."""
    code = (
        "import sys, numpy as np, dgseg; from dgseg.dg import kernels;"
        "c = dgseg.Case.from_toml(sys.argv[1]);"
        "r = dgseg.run(c, write=False, quiet=True);"
        "np.save(sys.argv[2], r.U); print(kernels.default_backend(), kernels.threads())"
    )
    path = _write(tmp_path, section())
    out = subprocess.run(
        [sys.executable, "-c", code, str(path), str(tmp_path / "U.npy")],
        env=os.environ | env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    want = ("numpy", "1") if "DGSEG_BACKEND" in env else ("numba", "2")
    assert tuple(out) == want
    U = np.load(tmp_path / "U.npy")
    ref = dgseg.run(dgseg.Case.from_toml(path), write=False, quiet=True).U
    assert np.abs(U - ref).max() < 1e-12
