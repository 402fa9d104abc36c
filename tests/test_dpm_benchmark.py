"""The throughput benchmark runs (quick mode) and reports sane figures."""

from __future__ import annotations

import json
import math
import pathlib
import statistics
import subprocess
import sys

import pytest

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
        # the figures are consistent with what was measured (how fast is the benchmark's own
        # question, answered in benchmarks/results/, not a pass/fail of the suite): every
        # round a positive rate, the table's rate their median, the speed-up the median ratio
        for th, samples in row["samples"].items():
            assert len(samples) == data["rounds"] and all(0.0 < x < math.inf for x in samples)
            assert row["rates"][th] == statistics.median(samples)
        if "2" in row["samples"]:
            ratios = [b / a for a, b in zip(row["samples"]["1"], row["samples"]["2"], strict=True)]
            assert row["speedup"] == pytest.approx(statistics.median(ratios), rel=1e-12)
        assert row["rebuild_every_1"] > 5  # the skin keeps rebuilds rare
    assert (tmp_path / "dpm_throughput_quick.png").stat().st_size > 1000
    assert data["cpu"] and data["versions"]["numba"]
