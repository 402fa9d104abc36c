"""Stiff and extreme cases (issue 7): a fixed sample of the stability matrix of
benchmarks/stability.py must be all green (the full matrix is the benchmark)."""

import importlib.util
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location(
    "stability", Path(__file__).parents[1] / "benchmarks" / "stability.py"
)
stability = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stability)

ENTRIES = stability.matrix(quick=True)


@pytest.mark.parametrize("entry", ENTRIES, ids=[stability.describe(e[0]) for e in ENTRIES])
def test_matrix_entry_is_green(entry):
    doc, compare, above = entry
    row = stability.check(doc, compare, above)
    assert row["ok"], row


def test_above_the_cfl_limit_stops_with_a_message_or_stays_stable():
    """cfl = 3 on a Bagnold section with p = 3: a clear stop naming the time and the remedy."""
    doc = stability.section_doc(3, "bagnold", 3.0, 1.0)
    row = stability.check(doc, False, True)
    assert row["ok"]
    if row["outcome"] == "stopped":
        assert "at t = " in row["message"] and "reduce solver.cfl" in row["message"]
