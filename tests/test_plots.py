"""Figures: files of the expected pixel size whose drawn data equal dgseg.exact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from dgseg.exact import GradedInflow, HomogeneousInflow, field_xz
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.plots import exact_overlay, figure1_data, plot_field, plot_figure1


def _pixels(path: Path) -> tuple[int, int]:
    img = imread(path)
    return img.shape[1], img.shape[0]  # width, height


def test_figure1_file_and_size(tmp_path: Path) -> None:
    out = plot_figure1(tmp_path / "fig1.png")
    assert out["path"].is_file()
    assert _pixels(out["path"]) == (1000, 400)
    small = plot_figure1(tmp_path / "sub" / "small.png", figsize=(6.0, 3.0), dpi=50)
    assert _pixels(small["path"]) == (300, 150)


def test_figure1_plotted_lines_are_the_exact_shocks(tmp_path: Path) -> None:
    out = plot_figure1(tmp_path / "fig1.png")
    assert [p["phi0"] for p in out["panels"]] == [0.5, 0.1]
    for panel in out["panels"]:
        x = panel["x"]
        for model, k in (("model", 2.0), ("gray-thornton", 1.0)):
            sol = HomogeneousInflow(1.0, SegregationFlux(k), panel["phi0"])
            psi = sol.shocks(x)
            assert set(panel[model]["lines"]) == {"psi1", "psi2", "psi3"}
            for name, z in panel[model]["lines"].items():
                np.testing.assert_array_equal(np.isnan(z), np.isnan(psi[name]))
                ok = np.isfinite(z)
                assert ok.sum() >= 2
                # simple shear: z = sqrt(psi) (TBT14 (3.10) with alpha = 0)
                np.testing.assert_allclose(z[ok], np.sqrt(psi[name][ok]), rtol=0, atol=1e-15)
            assert panel[model]["x_s"] == sol.x_s
            assert panel[model]["x_s"] in x  # the lines meet on the grid
    # the figure's numbers: x_s = phi0 + (1 - phi0) k for S = 1
    xs = {(p["phi0"], m): p[m]["x_s"] for p in out["panels"] for m in ("model", "gray-thornton")}
    assert xs[(0.5, "model")] == pytest.approx(1.5)
    assert xs[(0.1, "model")] == pytest.approx(1.9)
    assert xs[(0.5, "gray-thornton")] == pytest.approx(1.0)
    assert xs[(0.1, "gray-thornton")] == pytest.approx(1.0)


def test_figure1_data_follows_s_and_alpha() -> None:
    panels = figure1_data(s=19 / 9, phi0s=(0.1,), alpha=0.5)
    assert panels[0]["model"]["x_s"] == pytest.approx(2.0)  # the exact "factor of 2"
    v = LinearShear(0.5)
    assert panels[0]["model"]["z_s"] == pytest.approx(float(v.z_of_psi(0.1)), abs=1e-15)


def test_plot_field_returns_what_it_drew(tmp_path: Path) -> None:
    sol = GradedInflow(1.5, SegregationFlux(1.26**3), 0.6)
    v = LinearShear(0.0)
    x = np.linspace(0.0, 4.0, 41)  # cell edges
    z = np.linspace(0.0, 1.0, 16)
    xc, zc = 0.5 * (x[1:] + x[:-1]), 0.5 * (z[1:] + z[:-1])
    phi = field_xz(xc[None, :], zc[:, None], sol, v)
    overlay = exact_overlay(sol, xc, v, fan_edges=True)
    out = plot_field(tmp_path / "field.png", x, z, phi, shocks=overlay, title="t", dpi=50)
    assert _pixels(out["path"]) == (400, 150)
    np.testing.assert_array_equal(out["phi"], phi)
    assert set(out["shocks"]) == {"base", "surface", "interface", "fan_lower", "fan_upper"}
    for name, (xs, zs) in out["shocks"].items():
        np.testing.assert_array_equal(xs, overlay[name][0])
        np.testing.assert_array_equal(zs, overlay[name][1])
    # the overlay contains the points where lines start and end, and they are exact
    xb = overlay["base"][0]
    assert sol.x_base in xb and sol.x_full in xb
    i = np.flatnonzero(xb == sol.x_full)[0]
    assert overlay["base"][1][i] == pytest.approx(np.sqrt(sol.psi_full), abs=1e-12)
    assert overlay["surface"][1][i] == pytest.approx(np.sqrt(sol.psi_full), abs=1e-12)
