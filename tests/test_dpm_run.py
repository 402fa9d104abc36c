"""dgseg.dpm case handling: validation, outputs, interruption, and the chute's segregation sign."""

from __future__ import annotations

import json
import math

import h5py
import meshio
import numba
import numpy as np
import pytest

from dgseg.dpm import BlowUp, run_dpm_case
from dgseg.dpm.chute import Mixture
from dgseg.dpm.diagnostics import block_error, steady_average
from dgseg.dpm.params import validate_dpm, validate_sweep
from dgseg.errors import CaseError

SMALL = {
    "size_ratio": 1.4,
    "density_ratio": 1.0,
    "box": [6.0, 4.0, 3.0],
    "end": 0.5,
    "save_every": 0.05,
    "snapshot_every": 0.25,
}


def doc(name="t", **dpm):
    return {"name": name, "kind": "dpm", "dpm": {**SMALL, **dpm}}


# -- validation --------------------------------------------------------------------------------

BAD = [
    ({"size_ratoi": 1.2}, "dpm.size_ratoi", "did you mean 'size_ratio'"),
    ({"size_ratio": 0.1}, "dpm.size_ratio", "0.2 <= value <= 5"),
    ({"size_ratio": "big"}, "dpm.size_ratio", "number"),
    ({"density_ratio": -1.0}, "dpm.density_ratio", "0.05 <= value <= 20"),
    ({"phi": 1.0}, "dpm.phi", "0 < value < 1"),
    ({"box": [20.0, 10.0]}, "dpm.box", "length, width, height"),
    ({"box": [2.0, 10.0, 10.0]}, "dpm.box", "length must be"),
    ({"phi": 0.001, "box": [4.0, 4.0, 1.0]}, "dpm.box", "each species needs at least one"),
    ({"box": [400.0, 400.0, 100.0]}, "dpm.box", "at most"),
    ({"angle": 75.0}, "dpm.angle", "0 <= value <= 60"),
    ({"restitution": 0.0}, "dpm.restitution", "0 < value <= 1"),
    ({"tc": 0.005, "dt": 0.001}, "dpm.dt", "at most tc/10"),
    ({"end": 1.0, "save_every": 2.0}, "dpm.save_every", "at most end"),
    ({"seed": 1.5}, "dpm.seed", "integer"),
    ({"threads": 0}, "dpm.threads", "1 <= value <= 256"),
    ({"snapshot_every": 1e-6}, "dpm.snapshot_every", "snapshots"),
    ({"steady_window": 0.01}, "dpm.steady_window", "4 measurements"),
]


@pytest.mark.parametrize(("change", "key", "message"), BAD)
def test_bad_input_names_the_key(change, key, message, tmp_path):
    with pytest.raises(CaseError, match=message) as err:
        run_dpm_case(doc(**change), tmp_path)
    assert err.value.key == key
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []  # refused before any output


def test_bad_top_level(tmp_path):
    with pytest.raises(CaseError) as err:
        run_dpm_case({"name": "x", "kind": "dpm", "dmp": {}}, tmp_path)
    assert err.value.key == "dmp" and "did you mean 'dpm'" in str(err.value)
    with pytest.raises(CaseError) as err:
        run_dpm_case({"name": "a/b", "kind": "dpm", "dpm": {}}, tmp_path)
    assert err.value.key == "name"
    with pytest.raises(CaseError) as err:
        run_dpm_case({"name": "a", "kind": "scene", "dpm": {}}, tmp_path)
    assert err.value.key == "kind"


def test_defaults_are_the_papers():
    name, d = validate_dpm({"name": "p", "kind": "dpm"})
    assert d["box"] == [20.0, 10.0, 10.0] and d["angle"] == 26.0 and d["phi"] == 0.5
    assert d["tc"] == 0.005 and d["dt"] == pytest.approx(1e-4) and d["restitution"] == 0.88
    assert d["friction"] == 0.5


def test_paper_counts():
    """Eq. (4.2): N_i = int(phi_i V / d_i^3), 1000/1000 at s = 1 with V = 2000."""
    m = Mixture.paper(1.0, 1.0, 0.5, 2000.0)
    assert (m.n1, m.n2) == (1000, 1000) and m.m1 == pytest.approx(1.0)
    m = Mixture.paper(1.4, 1.0, 0.5, 2000.0)
    assert m.d1 == pytest.approx(1 / 1.2) and m.d2 == pytest.approx(1.4 / 1.2)
    assert (m.n1, m.n2) == (int(1000 / m.d1**3), int(1000 / m.d2**3))
    assert 0.5 * m.d1 + 0.5 * m.d2 == pytest.approx(1.0)  # mean diameter 1
    m = Mixture.paper(1.0, 1.4, 0.5, 2000.0)
    assert 0.5 * m.rho1 + 0.5 * m.rho2 == pytest.approx(6 / math.pi)  # mean density 6/pi


def test_sweep_validation():
    good = {
        "name": "sw",
        "kind": "sweep",
        "sweep": {"size_ratios": [1.0, 0.8], "density_ratios": [1.0]},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 1.0},
    }
    name, sw, d = validate_sweep(good)
    assert sw["size_ratios"] == [0.8, 1.0] and d["end"] == 1.0
    bad = json.loads(json.dumps(good))
    bad["dpm"]["size_ratio"] = 1.2
    with pytest.raises(CaseError) as err:
        validate_sweep(bad)
    assert err.value.key == "dpm.size_ratio"
    bad = json.loads(json.dumps(good))
    bad["sweep"]["size_ratios"] = [1.0, 1.0]
    with pytest.raises(CaseError, match="repeat"):
        validate_sweep(bad)
    bad = json.loads(json.dumps(good))
    del bad["sweep"]["density_ratios"]
    with pytest.raises(CaseError) as err:
        validate_sweep(bad)
    assert err.value.key == "sweep.density_ratios"


# -- steady-state detector ---------------------------------------------------------------------


def test_steady_detector_finds_the_plateau():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 400.0, 1.0)
    y = 0.3 * (1 - np.exp(-t / 30.0)) + 0.01 * rng.normal(size=t.size)
    st = steady_average(t, y, window=100.0, tol=0.02)
    assert st.steady and 30.0 < st.start < 200.0
    assert st.mean == pytest.approx(0.3, abs=3 * st.error + 0.003)
    assert 0.0003 < st.error < 0.003  # about 0.01/sqrt(200)


def test_steady_detector_rejects_a_drift():
    t = np.arange(0.0, 200.0, 1.0)
    st = steady_average(t, 1e-3 * t, window=50.0, tol=0.02)
    assert not st.steady and st.drift == pytest.approx(0.05, rel=0.05)


def test_block_error_of_white_noise():
    y = np.random.default_rng(1).normal(size=10_000)
    assert block_error(y) == pytest.approx(0.01, rel=0.5)


# -- a tiny run: outputs and their formats ---------------------------------------------------


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("dpm")
    res = run_dpm_case(doc("tiny"), out, quiet=True)
    return out, res


def test_outputs(tiny):
    out, res = tiny
    assert sorted(p.name for p in out.iterdir()) == [
        "tiny.h5",
        "tiny.json",
        "tiny.png",
        "tiny.xdmf",
    ]
    with h5py.File(out / "tiny.h5") as f:
        n = f["time"].shape[0]
        assert n == 11  # t = 0, 0.05, ..., 0.5
        for k in ("com_1", "com_2", "com_bulk", "D_com"):
            assert f[k].ndim == 1 and f[k].shape[0] == n
        dc = (f["com_2"][()] - f["com_bulk"][()]) / f["com_bulk"][()]
        assert np.allclose(dc, f["D_com"][()])
        assert f["time"][-1] == pytest.approx(0.5)
    on_disk = json.loads((out / "tiny.json").read_text())
    assert on_disk == json.loads(json.dumps(res))
    for k in ("wall_time", "particle_steps_per_second", "D_com", "D_com_error", "steady"):
        assert k in on_disk
    assert on_disk["interrupted"] is False
    # the rate is flowing particles x steps / wall time of the stepping, from this same JSON
    # (a speed target belongs to benchmarks/dpm_throughput.py, not to a test)
    nflow = on_disk["n_particles"]["species_1"] + on_disk["n_particles"]["species_2"]
    assert on_disk["steps"] == 5000 and on_disk["wall_time"] > 0.0
    assert on_disk["particle_steps_per_second"] == pytest.approx(
        nflow * on_disk["steps"] / on_disk["wall_time"], rel=1e-12
    )
    assert on_disk["threads"] == 1 and on_disk["team_fraction"] == 0.0
    assert on_disk["status"] == "completed" and on_disk["final_time"] == pytest.approx(0.5)
    assert on_disk["case"]["dpm"]["dt"] == pytest.approx(1e-4)


def test_xdmf_reads_with_meshio(tiny):
    out, res = tiny
    n = sum(res["n_particles"].values())
    with meshio.xdmf.TimeSeriesReader(out / "tiny.xdmf") as reader:
        points, cells = reader.read_points_cells()
        assert points.shape == (n, 3) and cells[0].type == "vertex"
        times = []
        for k in range(reader.num_steps):
            t, pd, _ = reader.read_data(k)
            times.append(t)
            assert pd["radius"].shape == (n,) and pd["velocity"].shape == (n, 3)
            assert set(np.unique(pd["species"])) == {0, 1, 2}
    assert times == pytest.approx([0.0, 0.25, 0.5])
    # the particles move between snapshots: each step has its own geometry
    with h5py.File(out / "tiny.h5") as f:
        assert not np.array_equal(
            f["snapshots/00000/position"][()], f["snapshots/00002/position"][()]
        )


def test_figure3_panels_from_finished_runs(tiny, tmp_path):
    from dgseg.dpm import plots

    out, _ = tiny
    assert plots.main([str(tmp_path / "f3.png"), str(out / "tiny.json")]) == 0
    assert (tmp_path / "f3.png").stat().st_size > 1000
    assert plots.main([]) == 2


def test_refuses_to_overwrite(tiny):
    out, _ = tiny
    with pytest.raises(CaseError, match="--force") as err:
        run_dpm_case(doc("tiny"), out, quiet=True)
    assert err.value.key == "output"


def test_interrupt_keeps_partial_outputs(tmp_path, monkeypatch):
    """SIGTERM during the chute run (the CLI raises a KeyboardInterrupt subclass for it): the
    outputs are finished and the same exception comes back, so the CLI can tell it from Ctrl-C."""
    from dgseg.dpm.system import Simulation

    class Terminated(KeyboardInterrupt):
        pass

    calls = {"n": 0}
    orig = Simulation.advance

    def advance(self, n):
        if self.g[0] != 0.0:  # the inclined chute, not the base settling
            calls["n"] += 1
            if calls["n"] > 3:
                raise Terminated
        orig(self, n)

    monkeypatch.setattr(Simulation, "advance", advance)
    with pytest.raises(Terminated):
        run_dpm_case(doc("cut"), tmp_path, quiet=True)
    res = json.loads((tmp_path / "cut.json").read_text())
    assert res["interrupted"] is True and 0 < res["time_reached"] < 0.5
    assert res["status"] == "interrupted" and res["final_time"] == res["time_reached"]
    with h5py.File(tmp_path / "cut.h5") as f:
        assert f["time"].shape[0] == 4  # t = 0 and three measurements


def test_blow_up_keeps_outputs(tmp_path):
    with pytest.raises(BlowUp, match=r"blow-up at t = .*particle \d+") as err:
        run_dpm_case(doc("boom", overlap_limit=1e-5, end=3.0), tmp_path, quiet=True)
    res = json.loads((tmp_path / "boom.json").read_text())
    assert res["blowup"] == str(err.value) and res["time_reached"] < 3.0
    assert res["status"] == "diverged"
    assert (tmp_path / "boom.h5").exists() and (tmp_path / "boom.png").exists()


def test_same_seed_same_chute(tmp_path):
    a = run_dpm_case(doc("a", end=0.2), tmp_path / "a", quiet=True)
    b = run_dpm_case(doc("b", end=0.2), tmp_path / "b", quiet=True)
    c = run_dpm_case(doc("c", end=0.2, seed=2), tmp_path / "c", quiet=True)
    with (
        h5py.File(tmp_path / "a/a.h5") as fa,
        h5py.File(tmp_path / "b/b.h5") as fb,
        h5py.File(tmp_path / "c/c.h5") as fc,
    ):
        assert np.array_equal(fa["D_com"][()], fb["D_com"][()])
        assert not np.array_equal(fa["D_com"][()], fc["D_com"][()])
    assert a["D_com_final"] == b["D_com_final"] != c["D_com_final"]


# -- physics of the chute ------------------------------------------------------------------------


def test_large_particles_rise(tmp_path):
    """s = 1.4, r = 1: the large species 2 goes to the surface, D_com > 0. Measured on this box
    (8 x 4 x 6, seed 1): D_com grows from 0.03 at t = 5 to about 0.1 at t = 40."""
    res = run_dpm_case(
        doc("rise", box=[8.0, 4.0, 6.0], end=40.0, save_every=1.0, snapshot_every=40.0),
        tmp_path,
        quiet=True,
    )
    d = h5py.File(tmp_path / "rise.h5")["D_com"][()]
    assert res["D_com_final"] > 0.05
    assert np.mean(d[-10:]) > np.mean(d[5:15]) + 0.02  # still rising: segregation under way
    assert res["max_overlap"] < 0.05


def test_heavy_particles_sink(tmp_path):
    """s = 1, r = 2: the dense species 2 sinks, D_com < 0."""
    res = run_dpm_case(
        doc(
            "sink",
            size_ratio=1.0,
            density_ratio=2.0,
            box=[8.0, 4.0, 6.0],
            end=40.0,
            save_every=1.0,
            snapshot_every=40.0,
        ),
        tmp_path,
        quiet=True,
    )
    assert res["D_com_final"] < -0.02


@pytest.mark.slow
@pytest.mark.parametrize(("s", "r"), [(0.3, 0.3), (1.4, 1.4), (0.3, 1.4)])
def test_extreme_ratios_are_stable_at_the_default_dt(s, r, tmp_path):
    """The driver's range reaches mass ratios m1/m2 = 1/(r s^3) of 120 (s = r = 0.3): every pair
    has the same tc, so dt = tc/50 stays stable. Measured largest overlaps (fraction of the
    smaller diameter): 0.029, 0.005, 0.013. (Slow: s = 0.3 means 366 small particles here.)"""
    res = run_dpm_case(
        doc(
            "x",
            size_ratio=s,
            density_ratio=r,
            box=[6.0, 4.0, 3.0],
            end=5.0,
            save_every=0.5,
            snapshot_every=5.0,
        ),
        tmp_path,
        quiet=True,
    )
    assert res["blowup"] is None and res["time_reached"] == pytest.approx(5.0)
    assert res["max_overlap"] < 0.05
    with h5py.File(tmp_path / "x.h5") as f:
        assert np.all(np.isfinite(f["kinetic_energy"][()]))
        assert f["kinetic_energy"][-1] < 5.0  # settled into a flow, not heated up


def test_snapshot_rows_follow_particles(tiny):
    """List rebuilds renumber the particles in memory (cell order); the snapshots are written
    in input order, so row k is the same particle in every snapshot: same species and radius,
    and it moves by no more than free fall allows (g t^2 / 2 + skin, 0.25 time units apart)."""
    out, res = tiny
    assert res["neighbour_rebuilds"] >= 2  # renumbered after the first snapshot
    with h5py.File(out / "tiny.h5") as f:
        snaps = [f[f"snapshots/{k:05d}"] for k in range(3)]
        for a, b in zip(snaps[:-1], snaps[1:], strict=True):
            assert np.array_equal(a["species"][()], b["species"][()])
            assert np.array_equal(a["radius"][()], b["radius"][()])
            d = b["position"][()] - a["position"][()]
            for axis, length in ((0, SMALL["box"][0]), (1, SMALL["box"][1])):
                d[:, axis] -= length * np.rint(d[:, axis] / length)
            assert np.abs(d).max() < 0.5 * 0.25**2 + 0.2


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_team_fraction_reports_the_team_steps(tmp_path):
    """With 2 threads the first slice always runs as a team (nothing is measured yet), and the
    JSON's team_fraction is the share of the steps the team ran: a whole number of steps, at
    least that first slice (one save interval of 500 steps here), at most all of them."""
    res = run_dpm_case(doc("two", threads=2, end=0.5), tmp_path, quiet=True)
    assert res["threads"] == 2
    team_steps = res["team_fraction"] * res["steps"]
    assert team_steps == pytest.approx(round(team_steps), abs=1e-6)
    assert 500 <= round(team_steps) <= res["steps"]


def test_case_module_loads_no_particle_kernels():
    """``dgseg.case`` validates particle cases through ``dgseg.dpm.params`` alone: the package
    ``dgseg.dpm`` loads its run, kernels and writers only when they are asked for."""
    import subprocess
    import sys

    code = (
        "import sys, dgseg.case, dgseg.dpm\n"
        "assert 'dgseg.dpm.params' in sys.modules\n"
        "heavy = [m for m in ('dgseg.dpm.run', 'dgseg.dpm.stepping', 'dgseg.dpm.sweep') "
        "if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert dgseg.dpm.run_dpm_case.__module__ == 'dgseg.dpm.run'\n"
        "assert dgseg.dpm.BlowUp.__module__ == 'dgseg.dpm.system'\n"
        "assert dgseg.dpm.run_sweep_case.__module__ == 'dgseg.dpm.sweep'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_swallowed_stop_is_raised_at_the_next_slice(tmp_path, monkeypatch):
    """A SIGINT whose KeyboardInterrupt was lost inside a slice of steps (only the record of
    ``dgseg.interrupt`` is left) ends the run at the slice boundary, outputs finished."""
    import signal

    from dgseg import interrupt
    from dgseg.dpm.system import Simulation

    monkeypatch.setattr(interrupt, "_pending", [])
    calls = {"n": 0}
    orig = Simulation.advance

    def advance(self, n):
        orig(self, n)
        if self.g[0] != 0.0:  # the inclined chute, not the base settling
            calls["n"] += 1
            if calls["n"] == 2:
                interrupt._pending.append(signal.SIGINT)  # arrived, its raise swallowed

    monkeypatch.setattr(Simulation, "advance", advance)
    with pytest.raises(KeyboardInterrupt) as err:
        run_dpm_case(doc("lost"), tmp_path, quiet=True)
    assert type(err.value) is KeyboardInterrupt  # Ctrl-C, not SIGTERM
    assert calls["n"] == 2  # no slice ran after the one the signal came in
    res = json.loads((tmp_path / "lost.json").read_text())
    assert res["status"] == "interrupted" and 0 < res["time_reached"] < 0.5
    with h5py.File(tmp_path / "lost.h5") as f:
        assert f["time"].shape[0] == 3  # t = 0 and the two measured slices
        assert f.attrs["result"]
    with meshio.xdmf.TimeSeriesReader(tmp_path / "lost.xdmf") as reader:
        reader.read_points_cells()
        assert reader.num_steps == 1  # the snapshot at t = 0


def test_particle_writer_never_leaves_a_half_written_file(tmp_path):
    """A snapshot whose write fails half way (here: a bad array) leaves the previous complete
    file and index: the copy it was written to is dropped, nothing is changed in place."""
    from dgseg.io.xdmf import ParticleSeriesWriter

    series = ("time", "D_com")
    w = ParticleSeriesWriter(tmp_path / "p.h5", tmp_path / "p.xdmf", series, {"name": "p"})
    x = np.random.default_rng(1).random((5, 3))
    w.append({"time": 0.0, "D_com": 0.1})
    w.snapshot(0.0, x, np.full(5, 0.5), np.array([0, 1, 2, 1, 2]), np.zeros((5, 3)))
    w.append({"time": 1.0, "D_com": 0.2})
    with pytest.raises(AttributeError):
        w.snapshot(1.0, x, np.full(5, 0.5), None, np.zeros((5, 3)))  # species.astype fails
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5", "p.xdmf"]
    with h5py.File(tmp_path / "p.h5") as f:
        assert list(f["snapshots"]) == ["00000", "connectivity"]
        assert f["time"][()].tolist() == [0.0] and f.attrs["name"] == "p"
        assert np.array_equal(f["snapshots/00000/position"][()], x)
    with meshio.xdmf.TimeSeriesReader(tmp_path / "p.xdmf") as reader:
        reader.read_points_cells()
        assert reader.num_steps == 1
    w.close({"result": "{}"})  # the measured rows are kept for the end
    with h5py.File(tmp_path / "p.h5") as f:
        assert f["time"][()].tolist() == [0.0, 1.0] and f["D_com"][()].tolist() == [0.1, 0.2]
