"""The throughput benchmark runs (quick mode) and reports sane figures."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_quick_benchmark(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks/dpm_throughput.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "M ps/s" in proc.stdout
    data = json.loads((tmp_path / "dpm_throughput_quick.json").read_text())
    assert [r["size_ratio"] for r in data["rows"]] == [1.0, 1.4]
    for row in data["rows"]:
        # measured 15-25 M particle-steps/s on one core here; 1 M would mean a broken kernel
        # (e.g. a fallback to object mode or an O(N^2) neighbour search)
        assert row["rates"]["1"] > 1e6
        assert row["rebuild_every_1"] > 5  # the skin keeps rebuilds rare
    assert (tmp_path / "dpm_throughput_quick.png").stat().st_size > 1000
    assert data["cpu"] and data["versions"]["numba"]
