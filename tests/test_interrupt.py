"""Nothing lost: SIGINT/SIGTERM keep every saved step readable, --restart continues to the same
answer, and kill -9 at random moments never leaves an unreadable HDF5 file (issue 7)."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.io.xdmf import read_series

CASE = """name = "long"
scene = "xz"
[mixture]
size_ratio = 1.26
density_ratio = 0.5
a = 3
[flow]
S = 1.5
[inflow]
phi0 = 0.6
[initial]
phi = 0.25
[mesh]
length = 2.0
nx = {nx}
nz = {nz}
[solver]
order = 1
[time]
end = {end}
[output]
every = {every}
"""


def start(tmp_path, nx=40, nz=20, end=50.0, every=0.05, extra=()):
    case = tmp_path / "long.toml"
    case.write_text(CASE.format(nx=nx, nz=nz, end=end, every=every))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "dgseg.cli", "run", str(case), "-o", str(out), "--quiet", *extra]
    return case, out, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_for_steps(out, n, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        try:
            info = json.loads((out / "long.json").read_text())
            if info.get("saved_steps", 0) >= n:
                return
        except (OSError, ValueError):
            pass
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("run did not save steps in time")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_keeps_saved_steps(tmp_path, sig, code):
    _, out, proc = start(tmp_path)
    wait_for_steps(out, 4, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert b"Traceback" not in err
    info = json.loads((out / "long.json").read_text())
    assert info["status"] == "interrupted"
    points, cells, times, data = read_series(out / "long.xdmf")
    assert len(times) == info["saved_steps"] >= 4
    assert info["stopped_at"] == pytest.approx(times[-1])
    with h5py.File(out / "long.h5") as f:
        assert f["time"].shape[0] == len(times)
        for i in range(len(times)):
            assert f[f"raw/{i:06d}/coefficients"].shape == (20, 40, 4)
    assert not (out / "long.h5.tmp").exists()


def test_restart_gives_the_uninterrupted_answer(tmp_path):
    end = 3.0  # long enough that the run cannot finish before the signal arrives
    case, out, proc = start(tmp_path, nx=20, nz=10, end=end, every=0.05)
    wait_for_steps(out, 5, proc)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    stopped = json.loads((out / "long.json").read_text())["stopped_at"]
    assert stopped < end
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "dgseg.cli",
            "run",
            str(case),
            "-o",
            str(out),
            "--quiet",
            "--restart",
        ],
        capture_output=True,
    )
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "long.json").read_text())
    assert info["status"] == "completed" and info["final_time"] == pytest.approx(end)
    # the same output times, so the same step sequence (steps land on output times)
    straight = dgseg.run(dgseg.Case.from_toml(case), tmp_path / "straight", quiet=True)
    with h5py.File(out / "long.h5") as f:
        U = f[f"raw/{f['time'].shape[0] - 1:06d}/coefficients"][()]
    assert np.max(np.abs(U - straight.U)) < 1e-13
    assert info["mass_balance"] < 1e-12
    _, _, times, _ = read_series(out / "long.xdmf")
    assert np.allclose(np.diff(times), 0.05)  # no step lost or repeated across the restart


def test_kill9_never_corrupts(tmp_path):
    """SIGKILL at random moments of a run that writes a step every few milliseconds: the HDF5
    file always opens, and every step the XDMF file lists is there and readable."""
    rng = np.random.default_rng(7)
    for trial in range(8):
        sub = tmp_path / f"t{trial}"
        sub.mkdir()
        _, out, proc = start(sub, nx=20, nz=10, end=50.0, every=0.002)
        wait_for_steps(out, 2, proc)
        time.sleep(rng.uniform(0.0, 1.0))
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
        points, cells, times, data = read_series(out / "long.xdmf")
        assert len(times) >= 2
        with h5py.File(out / "long.h5") as f:
            assert f["time"].shape[0] >= len(times)
            for i in range(len(times)):
                assert np.isfinite(f[f"steps/{i:06d}/phi"][()]).all()


class DiskFull:
    """An array-like whose conversion fails like a write to a full disk."""

    def __array__(self, dtype=None, copy=None):
        raise OSError(28, "No space left on device")


def test_disk_full_mid_write_keeps_the_file(tmp_path):
    from dgseg.io.xdmf import XdmfSeriesWriter

    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    w = XdmfSeriesWriter(tmp_path, "d", pts, np.array([[0, 1, 2, 3]]))
    w.write_step(0.0, {"phi": np.zeros(4)})
    w.write_step(1.0, {"phi": np.ones(4)}, {"coefficients": np.ones(3)})
    with pytest.raises(OSError):
        w.write_step(2.0, {"phi": np.full(4, 0.5), "bad": DiskFull()})
    assert not (tmp_path / "d.h5.tmp").exists()
    _, _, times, data = read_series(tmp_path / "d.xdmf")
    assert times == [0.0, 1.0] and np.array_equal(data[1]["phi"], np.ones(4))
    w.write_step(2.0, {"phi": np.full(4, 0.5)})  # and the run could go on
    assert read_series(tmp_path / "d.xdmf")[2] == [0.0, 1.0, 2.0]


def test_cli_reports_disk_full_in_one_line(tmp_path, monkeypatch, capsys):
    import shutil as _shutil

    from dgseg.cli import main
    from dgseg.io import xdmf

    calls = {"n": 0}
    real = _shutil.copyfile

    def copyfile(src, dst):
        calls["n"] += 1
        if calls["n"] > 3:
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst)

    monkeypatch.setattr(xdmf.shutil, "copyfile", copyfile)
    case = tmp_path / "c.toml"
    case.write_text(CASE.format(nx=8, nz=4, end=1.0, every=0.1))
    code = main(["run", str(case), "-o", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "No space left" in err[0]
    _, _, times, _ = read_series(tmp_path / "o" / "long.xdmf")
    assert len(times) == 3  # the three steps whose copies succeeded (t = 0, 0.1, 0.2)
    info = json.loads((tmp_path / "o" / "long.json").read_text())
    assert info["status"] == "failed" and "No space left" in info["message"]
    assert info["stopped_at"] == pytest.approx(0.2)
