"""Stiff and extreme cases (issue 7): a fixed sample of the stability matrix of
benchmarks/stability.py must be all green (the full matrix is the benchmark)."""

import importlib.util
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"
spec = importlib.util.spec_from_file_location("stability", BENCHMARKS / "stability.py")
stability = importlib.util.module_from_spec(spec)
sys.path.insert(0, str(BENCHMARKS))  # the script imports its sibling _common, as when it runs
try:
    spec.loader.exec_module(stability)
finally:
    sys.path.remove(str(BENCHMARKS))

ENTRIES = stability.matrix(quick=True)


@pytest.mark.parametrize("entry", ENTRIES, ids=[stability.describe(e[0]) for e in ENTRIES])
def test_matrix_entry_is_green(entry):
    doc, compare, above = entry
    row = stability.check(doc, compare, above)
    assert row["ok"], row


@pytest.mark.parametrize("profile", ["linear", "bagnold"])
def test_above_the_cfl_limit_a_p0_section_stops_with_a_message(profile):
    """cfl = 3 on a p = 0 section: the means leave [0, 1] (no limiter can help p = 0) and the
    run stops with a message naming the time and the remedy, which the matrix counts as green
    above the limit only."""
    doc = stability.section_doc(0, profile, 3.0, 0.6)
    row = stability.check(doc, False, True)
    assert row["outcome"] == "stopped", row
    assert row["ok"] and not stability.check(doc, False, False)["ok"]
    assert "at t = " in row["message"] and "reduce solver.cfl" in row["message"]
