"""Figures 3 (centres of mass against time) and 4 (D_com over (r, s) with s^a = r lines)."""

from __future__ import annotations

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _fig3_axes(ax, series: dict, title: str, steady_from: float | None = None) -> None:
    t = series["time"]
    ok = np.isfinite(series["com_bulk"]) & (t > 0)
    scale = np.nanmean(series["com_bulk"][ok][-max(1, ok.sum() // 4) :]) if ok.any() else 1.0
    ax.plot(t, series["com_1"] / scale, color="tab:red", label=r"COM$_1$")
    ax.plot(t, series["com_2"] / scale, color="tab:blue", label=r"COM$_2$")
    ax.plot(t, series["com_bulk"] / scale, color="tab:green", label=r"COM$_B$")
    late = t >= min(10.0, 0.05 * t[-1]) if t.size else t
    if late.any():  # the initial dilute fill would squash the plot: range of the flowing part
        vals = np.concatenate([series[k][late] for k in ("com_1", "com_2", "com_bulk")]) / scale
        vals = vals[np.isfinite(vals)]
        if vals.size:
            pad = 0.05 * (vals.max() - vals.min() + 1e-9)
            ax.set_ylim(vals.min() - pad, vals.max() + pad)
    if steady_from is not None and np.isfinite(steady_from):
        ax.axvline(steady_from, color="0.6", ls=":", lw=1)
    ax.set_xlabel(r"$t\ /\ \sqrt{d_m/g}$")
    ax.set_ylabel(r"COM / $\overline{\mathrm{COM}_B}$")
    ax.set_title(title, fontsize=9)


def figure3(series: dict, result: dict, path: pathlib.Path) -> None:
    """One case: COM_1, COM_2, COM_B scaled by the bulk COM averaged over the last quarter."""
    c = result["case"]["dpm"]
    fig, ax = plt.subplots(figsize=(5.5, 3.6), constrained_layout=True)
    err = result.get("D_com_error")
    dtxt = (
        "n/a"
        if result.get("D_com") is None
        else (f"{result['D_com']:.3f}" + ("" if err is None else f" ± {err:.3f}"))
    )
    title = (
        f"s = {c['size_ratio']:g}, r = {c['density_ratio']:g}: D_com = {dtxt}"
        f"{'' if result.get('steady') else ' (not steady)'}"
    )
    _fig3_axes(ax, series, title, result.get("steady_from"))
    ax.legend(fontsize=8, loc="best")
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure3_panels(cases: list[tuple[dict, dict]], path: pathlib.Path) -> None:
    """Several cases side by side (the paper's figure 3 has four)."""
    n = len(cases)
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(
        rows, cols, figsize=(5 * cols, 3.2 * rows), squeeze=False, constrained_layout=True
    )
    for ax, (series, res) in zip(axes.flat, cases, strict=False):
        c = res["case"]["dpm"]
        d, e = res.get("D_com"), res.get("D_com_error")
        dtxt = "n/a" if d is None else f"{d:.3f}" + ("" if e is None else f" ± {e:.3f}")
        _fig3_axes(
            ax,
            series,
            f"(s, r) = ({c['size_ratio']:g}, {c['density_ratio']:g}): D_com = {dtxt}",
            res.get("steady_from"),
        )
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def figure4(
    s_vals, r_vals, dcom: np.ndarray, fit: dict, path: pathlib.Path, title: str = ""
) -> None:
    """D_com coloured over (r, s) with s^a = r for a = 1, 2, 3 and the fitted a."""
    s_vals = np.asarray(s_vals, dtype=float)
    r_vals = np.asarray(r_vals, dtype=float)
    fig, ax = plt.subplots(figsize=(5.6, 4.6), constrained_layout=True)
    lim = np.nanmax(np.abs(dcom)) if np.isfinite(dcom).any() else 1.0
    lim = lim if lim > 0 else 1.0

    def edges(v):
        mid = 0.5 * (v[1:] + v[:-1])
        if v.size == 1:
            return np.array([v[0] - 0.05, v[0] + 0.05])
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])

    pc = ax.pcolormesh(edges(r_vals), edges(s_vals), dcom, cmap="RdBu_r", vmin=-lim, vmax=lim)
    fig.colorbar(pc, ax=ax, label=r"$D_{com}$")
    for i, s in enumerate(s_vals):
        for j, r in enumerate(r_vals):
            if np.isfinite(dcom[i, j]):
                ax.text(r, s, f"{dcom[i, j]:.2f}", ha="center", va="center", fontsize=7)
    ss = np.linspace(edges(s_vals)[0], edges(s_vals)[-1], 200)
    for a, ls in ((1, "--"), (2, "-."), (3, "-")):
        ax.plot(ss**a, ss, color="k", ls=ls, lw=1, label=f"$s^{a} = r$")
    if fit.get("a") is not None and np.isfinite(fit["a"]):
        a, da = fit["a"], fit.get("a_error")
        lab = f"fit a = {a:.2f}" + ("" if da is None or not np.isfinite(da) else f" ± {da:.2f}")
        ax.plot(ss**a, ss, color="tab:orange", lw=2, label=lab)
        pts = np.asarray(fit.get("points", []), dtype=float)
        if pts.size:
            ax.plot(pts[:, 0], pts[:, 1], "o", mfc="none", mec="tab:orange", ms=6)
    ax.set_xlim(edges(r_vals)[0], edges(r_vals)[-1])
    ax.set_ylim(edges(s_vals)[0], edges(s_vals)[-1])
    ax.set_xlabel(r"density ratio $r = \rho_2/\rho_1$")
    ax.set_ylabel(r"size ratio $s = d_2/d_1$")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4)
    if title:
        ax.set_title(title, fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``python -m dgseg.dpm.plots OUT.png RUN1.json RUN2.json ...``: figure-3 panels from
    finished runs (each JSON next to its H5)."""
    import json

    from .output import read_series

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) < 2:
        print("usage: python -m dgseg.dpm.plots OUT.png RUN.json [RUN.json ...]")
        return 2
    cases = []
    for p in map(pathlib.Path, argv[1:]):
        res = json.loads(p.read_text())
        cases.append((read_series(p.with_suffix(".h5")), res))
    figure3_panels(cases, pathlib.Path(argv[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
