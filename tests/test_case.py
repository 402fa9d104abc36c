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
    """Every shipped case validates completely: named after its file, every key of every table
    it uses resolved (defaults filled in, the [dpm]/[sweep] tables of particle cases too), and
    validation is a fixed point (the resolved case validates to itself)."""
    from dgseg.case import ABSENT, TABLES
    from dgseg.dpm.params import DPM_KEYS, SWEEP_KEYS

    paths = sorted((Path(__file__).parents[1] / "cases").glob("*.toml"))
    kinds = set()
    for path in paths:
        case = Case.from_toml(path)
        kinds.add(case.kind)
        assert case.name == path.stem
        if case.kind in ("dpm", "sweep"):
            skip = {"size_ratio", "density_ratio"} if case.kind == "sweep" else set()
            assert set(case.data["dpm"]) >= set(DPM_KEYS) - skip, path.name
            assert all(case.data["dpm"][k] is not None for k in set(DPM_KEYS) - skip), path.name
            if case.kind == "sweep":
                assert set(case.data["sweep"]) == set(SWEEP_KEYS), path.name
        else:
            for table, keys in TABLES.items():
                if table not in case.data:
                    continue
                need = {k for k, key in keys.items() if key.default is not ABSENT}
                if table == "mesh" and case.scene == "z":
                    need -= {"length", "nx"}
                if table == "flow" and case.scene == "z":
                    need -= {"velocity", "alpha"}  # no transport in the column
                assert need <= set(case.data[table]), (
                    path.name,
                    table,
                    need - set(case.data[table]),
                )
        again = Case.from_dict(case.data["_input"])
        assert again.to_dict() == case.to_dict(), path.name
    assert kinds == {"dg", "exact", "dpm", "sweep"} and len(paths) == 24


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
        "subcell_alpha_max": 1.0,
        "cfl": 0.9,
        "integrator": "ssprk3",
        "dt": "global",
        "stepper": "python",
    }


# -- particle cases on the same engine ---------------------------------------------------------

DPM_DOC = (Path(__file__).parents[1] / "docs" / "case-format-dpm.md").read_text()


def test_dpm_case_tables_are_validated_and_resolved():
    case = Case.from_dict({"name": "p", "kind": "dpm", "dpm": {"size_ratio": 1.4, "tc": 0.01}})
    assert case.dpm.size_ratio == 1.4 and case.dpm.dt == pytest.approx(0.01 / 50)
    assert case.data["dpm"]["box"] == [20.0, 10.0, 10.0]
    assert case.replace({"dpm.end": 100.0}).dpm.snapshot_every == pytest.approx(5.0)
    for change, key in [
        ({"size_ratio": 0.1}, "dpm.size_ratio"),  # a plain range
        ({"box": [20.0, 10.0]}, "dpm.box"),  # a custom key
        ({"tc": 0.005, "dt": 0.001}, "dpm.dt"),  # a check across keys
        ({"sise_ratio": 1.0}, "dpm.sise_ratio"),  # unknown
    ]:
        with pytest.raises(dgseg.CaseError) as err:
            Case.from_dict({"name": "p", "kind": "dpm", "dpm": change})
        assert err.value.key == key and "\n" not in str(err.value)


def test_sweep_case_tables_are_validated_and_resolved():
    doc = {
        "name": "sw",
        "kind": "sweep",
        "sweep": {"size_ratios": [1.2, 0.8], "density_ratios": [1.0]},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 1.0},
    }
    case = Case.from_dict(doc)
    assert case.sweep.size_ratios == [0.8, 1.2] and case.dpm.end == 1.0
    assert case.data["dpm"]["size_ratio"] is None  # set per point
    with pytest.raises(dgseg.CaseError) as err:
        Case.from_dict({**doc, "sweep": {"size_ratios": [1.0]}})
    assert err.value.key == "sweep.density_ratios"
    with pytest.raises(dgseg.CaseError) as err:
        Case.from_dict({**doc, "dpm": {"density_ratio": 2.0}})
    assert err.value.key == "dpm.density_ratio"


def test_every_dpm_key_is_documented():
    from dgseg.dpm.params import DPM_KEYS, SWEEP_KEYS

    for key in DPM_KEYS:
        assert f"| `{key}` |" in DPM_DOC, key
    for key in SWEEP_KEYS:
        assert f"| `sweep.{key}` |" in DPM_DOC, key


def test_engine_messages_name_key_value_and_range():
    from dgseg.schema import Key, check_table

    keys = {"n": Key("int", 1, lo=0, hi=2**31 - 1), "x": Key("float", 0.5, lo=0.0, lo_open=True)}
    assert check_table("t", {"n": 3}, keys) == {"n": 3, "x": 0.5}
    with pytest.raises(dgseg.CaseError, match=r"t.n = 1.5: an integer with 0 <= value <= 2147"):
        check_table("t", {"n": 1.5}, keys)
    with pytest.raises(dgseg.CaseError, match=r"t.x = 0.0: a number with 0 < value$"):
        check_table("t", {"x": 0.0}, keys)
