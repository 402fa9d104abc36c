"""``benchmarks/column_speed.py --quick`` runs and writes what docs/performance.md reads.

As ``tests/test_benchmarks_quick.py``: a fresh interpreter, a temporary directory, assertions on
the JSON's structure and on answers (never timings): every curve present, the compiled and the
Python loop with the same errors on the same meshes, the adaptive error falling with the levels,
the local-time-stepping gain at least 1.
"""

import json
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_column_speed_quick(tmp_path):
    script = ROOT / "benchmarks" / "column_speed.py"
    res = subprocess.run(
        [sys.executable, str(script), "--quick", "--no-peer", "--outdir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    data = json.loads((tmp_path / "column_speed_quick.json").read_text())
    assert data["quick"] is True and "machine" in data and "provenance" in data
    curves = data["curves"]
    for label in ("uniform p=1", "uniform p=1 python-loop", "adaptive p=1 r=0.01"):
        assert curves[label], label
    for a, b in zip(curves["uniform p=1"], curves["uniform p=1 python-loop"], strict=True):
        assert a["nz"] == b["nz"] and a["error"] == b["error"]
    for label, runs in curves.items():
        if label.startswith("adaptive"):
            errs = [r["error"] for r in runs]
            assert all(e2 < e1 for e1, e2 in zip(errs[:-1], errs[1:], strict=True)), label
            assert all(r["lts_ideal_gain"] >= 1.0 for r in runs if "lts_ideal_gain" in r)
    assert set(data["crossings"]) == set(curves)
