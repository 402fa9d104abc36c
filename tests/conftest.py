"""pytest fixtures for the DG tests; the shared problems live in ``dgseg.problems``."""

from __future__ import annotations

import pytest

# re-exported for the test modules that still import the case builders from here
from dgseg.problems import (  # noqa: F401
    COLUMN,
    SECTION,
    column_case,
    l1_error_column,
    observed_orders,
    section_case,
)


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path / "out"
