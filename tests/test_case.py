"""The case schema: documented keys, validation corner cases, the Python API."""

from pathlib import Path

import pytest

import dgseg
from dgseg.case import Case
from dgseg.problems import SECTION, section_case

DOC = (Path(__file__).parents[1] / "docs" / "case-format.md").read_text()


def test_every_key_is_documented_with_its_default():
    """docs/case-format.md carries the key tables generated from the schema, unchanged."""
    from dgseg.case import schema_markdown

    assert schema_markdown() in DOC


def test_shipped_cases_validate():
    for path in sorted((Path(__file__).parents[1] / "cases").glob("*.toml")):
        Case.from_toml(path)


def test_S0_resolves_through_size_and_density_ratio():
    case = section_case(flow__S=None, flow__S0=2.0)
    assert case.S == pytest.approx(2.0 * (1.26**3 - 0.5))


def test_replace_revalidates():
    case = section_case()
    assert case.replace({"mesh.nx": 80}).mesh.nx == 80
    with pytest.raises(dgseg.CaseError, match="mesh.nx"):
        case.replace({"mesh.nx": 0})


def test_resolved_case_fills_defaults():
    d = Case.from_dict({k: v for k, v in SECTION.items() if k != "solver"}).to_dict()
    assert d["solver"] == {
        "order": 1,
        "limiter": "venkat",
        "tvb_M": 0.0,
        "venkat_K": 5.0,
        "cfl": 0.9,
        "integrator": "ssprk3",
    }
