"""dgseg.dpm sweep: the zero-contour fit and a tiny sweep on a dask LocalCluster, with resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dgseg.dpm import run_sweep_case
from dgseg.dpm.sweep import fit_exponent
from dgseg.errors import CaseError


@pytest.mark.parametrize("a_true", [1.0, 3.0])
def test_fit_recovers_exponent(a_true):
    s = np.array([0.6, 0.8, 1.0, 1.2, 1.4])
    r = np.array([0.3, 0.5, 0.8, 1.0, 1.3, 2.0, 3.0])
    S, R = np.meshgrid(s, r, indexing="ij")
    D = 0.2 * (a_true * np.log(S) - np.log(R))  # linear in the logs: crossings exact
    fit = fit_exponent(s, r, D)
    assert fit["a"] == pytest.approx(a_true, rel=1e-10)
    assert fit["n_points"] >= 4
    # noisy data: the fit moves but stays close, and says how uncertain it is
    noisy = D + 0.01 * np.random.default_rng(0).normal(size=D.shape)
    fit = fit_exponent(s, r, noisy, np.full(D.shape, 0.01))
    assert abs(fit["a"] - a_true) < 3 * fit["a_error"] + 0.05
    assert 0 < fit["a_error"] < 0.5


def test_fit_without_crossings_is_nan():
    D = np.ones((2, 2))
    fit = fit_exponent([0.8, 1.2], [0.5, 2.0], D)
    assert fit["n_points"] == 0 and np.isnan(fit["a"])


@pytest.mark.slow
def test_tiny_sweep_stores_points_and_resumes(tmp_path, capsys):
    doc = {
        "name": "sw",
        "kind": "sweep",
        "sweep": {"size_ratios": [0.8, 1.25], "density_ratios": [1.0], "workers": 2},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 1.0, "save_every": 0.1, "snapshot_every": 1.0},
    }
    res = run_sweep_case(doc, tmp_path, quiet=True)
    assert res["complete"] and len(res["points"]) == 2
    for p in ("s0.8-r1", "s1.25-r1"):
        for ext in ("h5", "json", "png", "xdmf"):
            assert (tmp_path / "sw" / f"{p}.{ext}").exists()
    assert (tmp_path / "sw.png").exists()
    summary = json.loads((tmp_path / "sw.json").read_text())
    assert np.isfinite(np.array(summary["D_com"], dtype=float)).all()
    # a finished sweep is not silently redone
    with pytest.raises(CaseError, match="--force") as err:
        run_sweep_case(doc, tmp_path, quiet=True)
    assert err.value.key == "output"
    # an interrupted sweep: one point missing; the rerun does only that one
    keep = (tmp_path / "sw" / "s0.8-r1.json").read_text()
    (tmp_path / "sw" / "s1.25-r1.json").unlink()
    summary["complete"] = False
    (tmp_path / "sw.json").write_text(json.dumps(summary))
    run_sweep_case(doc, tmp_path, quiet=False)
    assert "1 done, 1 to run" in capsys.readouterr().out
    assert (tmp_path / "sw" / "s0.8-r1.json").read_text() == keep
    assert (tmp_path / "sw" / "s1.25-r1.json").exists()
    # points computed with other settings are not mixed in
    doc["dpm"]["end"] = 2.0
    (tmp_path / "sw.json").unlink()
    with pytest.raises(CaseError, match="other"):
        run_sweep_case(doc, tmp_path, quiet=True)


@pytest.mark.slow
def test_sweep_on_an_existing_scheduler(tmp_path, monkeypatch):
    """``scheduler=ADDRESS`` sends the points to a running cluster; files come back to the
    client's outdir. A point that fails is reported, the others are kept, a rerun does it."""
    from dask.distributed import LocalCluster

    from dgseg.dpm import sweep

    doc = {
        "name": "remote",
        "kind": "sweep",
        "sweep": {"size_ratios": [0.9, 1.2], "density_ratios": [1.0]},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 0.5, "save_every": 0.1, "snapshot_every": 0.5},
    }
    real = sweep.simulate

    def flaky(name, d, paths, **kw):
        if d["size_ratio"] == 0.9:
            raise RuntimeError("worker lost")
        return real(name, d, paths, **kw)

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        monkeypatch.setattr(sweep, "simulate", flaky)  # in-process workers see the patch
        res = run_sweep_case(doc, tmp_path, quiet=True, scheduler=cluster.scheduler_address)
        assert not res["complete"] and list(res["points"]) == ["s1.2-r1"]
        assert "worker lost" in res["failed"]["s0.9-r1"]
        assert (tmp_path / "remote" / "s1.2-r1.h5").exists()
        monkeypatch.setattr(sweep, "simulate", real)
        res = run_sweep_case(doc, tmp_path, quiet=True, scheduler=cluster.scheduler_address)
    assert res["complete"] and sorted(res["points"]) == ["s0.9-r1", "s1.2-r1"]
    assert (tmp_path / "remote.png").exists()


@pytest.mark.slow
def test_sweep_wait_loop_raises_a_swallowed_stop(tmp_path, monkeypatch):
    """A SIGINT whose KeyboardInterrupt was lost (only ``dgseg.interrupt``'s record is left)
    while the sweep waits for a point that never finishes by itself: the wait loop raises it,
    and the summary says "interrupted"."""
    import signal
    import threading

    from dask.distributed import LocalCluster

    from dgseg import interrupt
    from dgseg.dpm import sweep

    monkeypatch.setattr(interrupt, "_pending", [])
    release = threading.Event()

    def stuck(name, d, paths, **kw):
        interrupt._pending.append(signal.SIGINT)  # the signal came, its raise was swallowed
        release.wait(120)
        raise RuntimeError("released")

    doc = {
        "name": "stuck",
        "kind": "sweep",
        "sweep": {"size_ratios": [1.2], "density_ratios": [1.0]},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 0.5, "save_every": 0.1, "snapshot_every": 0.5},
    }
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        monkeypatch.setattr(sweep, "simulate", stuck)  # in-process workers see the patch
        try:
            with pytest.raises(KeyboardInterrupt):
                run_sweep_case(doc, tmp_path, quiet=True, scheduler=cluster.scheduler_address)
        finally:
            release.set()
    summary = json.loads((tmp_path / "stuck.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted"] is True
    assert summary["points"] == {}
