"""Figures from shipped cases: the file exists with the expected size and the plotted data are the
solver's (or the exact solution's) data."""

from pathlib import Path

import numpy as np
import pytest

import dgseg
from dgseg.cli import main
from dgseg.exact import HomogeneousInflow
from dgseg.figures import plot_case, sampling_grid
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.solve import evaluate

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


@pytest.mark.parametrize("name", ["fig2a-homogeneous-simple-shear", "fig2c-graded-simple-shear"])
def test_figure2_panels_plot_the_solver_data(name, tmp_path):
    """A coarse version of the shipped case (same keys, 40 x 15 elements, t = 2): the PNGs
    exist with the expected size and their pixels' data are the DG solution's values."""
    case = dgseg.Case.from_toml(CASES / f"{name}.toml").replace(
        {"mesh.nx": 40, "mesh.nz": 15, "time.end": 2.0}
    )
    res = dgseg.run(case, tmp_path, quiet=True)
    drawn = plot_case(case, tmp_path)
    assert [d["time"] for d in drawn] == [1.0, 2.0]
    x, z = sampling_grid(res.semi, 4)
    X, Z = np.meshgrid(x, z)
    assert np.array_equal(drawn[-1]["phi"], evaluate(res.semi, res.U, X, Z))
    assert png_size(Path(drawn[-1]["path"])) == (1000, 300)
    assert drawn[-1]["shocks"] and not drawn[0]["shocks"]
