"""Figures from shipped cases: the file exists with the expected size and the plotted data are the
solver's (or the exact solution's) data."""

from pathlib import Path

import numpy as np
import pytest

import dgseg
from dgseg.cli import main
from dgseg.dg.fields import evaluate
from dgseg.exact import HomogeneousInflow
from dgseg.figures import plot_case, sampling_grid
from dgseg.io.series_mesh import read_series_steps, sample_2d
from dgseg.physics import LinearShear, SegregationFlux

CASES = Path(__file__).parents[1] / "cases"


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def test_figure1_from_shipped_case(tmp_path):
    assert main(["run", str(CASES / "fig1-shock-lines.toml"), "-o", str(tmp_path), "--quiet"]) == 0
    png = tmp_path / "fig1-shock-lines.png"
    assert png_size(png) == (1000, 400)
    case = dgseg.Case.from_toml(CASES / "fig1-shock-lines.toml")
    (res,) = plot_case(case, tmp_path)
    for panel, phi0 in zip(res["panels"], (0.5, 0.1), strict=True):
        sol = HomogeneousInflow(1.0, SegregationFlux(2.0), phi0)
        x = panel["x"]
        z1 = panel["model"]["lines"]["psi1"]
        ok = np.isfinite(z1)
        assert np.allclose(z1[ok], LinearShear(0.0).z_of_psi(sol.psi1(x[ok])), rtol=0, atol=1e-14)
        assert panel["model"]["x_s"] == pytest.approx(sol.x_s)


# adapted meshes (mesh.levels > 0) have no figures yet: case.py refuses [plot] with them
FIG2 = sorted(
    p.stem for p in CASES.glob("fig2*.toml") if dgseg.Case.from_toml(p).mesh.get("levels", 0) == 0
)


@pytest.mark.parametrize("name", FIG2)
def test_figure2_panels_plot_the_solver_data(name, tmp_path):
    """Every shipped figure-2 case, coarsened (same keys, 40 x 15 elements, t = 5): the PNGs
    exist with the expected size, their data are the DG solution's values, and the last panel
    carries the exact shock lines (constant S) or the steady-mode reference line (Bagnold)."""
    case = dgseg.Case.from_toml(CASES / f"{name}.toml").replace(
        {"mesh.nx": 40, "mesh.nz": 15, "time.end": 5.0, "output.every": 0.5, "plot.times": [1.0]}
    )
    res = dgseg.run(case, tmp_path, quiet=True)
    drawn = plot_case(case, tmp_path)
    if case.time.mode == "steady":  # one step, the steady state
        assert len(drawn) == 1
    else:  # the snapshot nearest t = 1 and the last step
        assert len(drawn) == 2 and drawn[0]["time"] == 1.0 and not drawn[0]["shocks"]
    if case.mesh.get("levels", 0) > 0:  # drawn from the adapted mesh the output holds
        step = read_series_steps(res.paths["h5"])[-1]
        assert np.array_equal(drawn[-1]["phi"], sample_2d(step, drawn[-1]["x"], drawn[-1]["z"]))
    else:
        x, z = sampling_grid(res.semi, 4)
        X, Z = np.meshgrid(x, z)
        assert np.array_equal(drawn[-1]["phi"], evaluate(res.semi, res.U, X, Z))
    assert png_size(Path(drawn[-1]["path"])) == (1000, 300)
    assert drawn[-1]["shocks"]
