"""Fuzz the case parser with hypothesis: any document either validates or raises CaseError
(never another exception), and CaseError messages are one line naming a key."""

import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dgseg
from dgseg.case import TABLES
from dgseg.dpm.params import DPM_KEYS, SWEEP_KEYS
from dgseg.problems import SECTION

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.floats(-2, 2), max_size=3),
)
keys = st.sampled_from(
    ["name", "scene", "kind", "compare"]
    + [f"{t}.{k}" for t, ks in TABLES.items() for k in ks]
    + ["mixture.sizeratio", "flow.s", "bogus", "mesh.nx.extra"]
)


def apply(doc, dotted, value):
    node = doc
    parts = dotted.split(".")
    for part in parts[:-1]:
        nxt = node.get(part)
        if not isinstance(nxt, dict):
            nxt = {}
            node[part] = nxt
        node = nxt
    if value is None:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value


def validate_or_one_line_error(base: dict, changes) -> dgseg.Case | None:
    """The case ``base`` with ``changes`` applied, validated; None after checking that the
    refusal is one CaseError line naming a key (``key = value: ...``)."""
    import copy

    doc = copy.deepcopy(base)
    for k, v in changes:
        apply(doc, k, v)
    try:
        return dgseg.Case.from_dict(doc)
    except dgseg.CaseError as e:
        msg = str(e)
        assert "\n" not in msg and " = " in msg
        return None


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(keys, scalars), min_size=1, max_size=4))
def test_parser_never_crashes(changes):
    case = validate_or_one_line_error(SECTION, changes)
    if case is None:
        return
    assert case.name and case.to_dict()["kind"] in ("dg", "exact", "dpm", "sweep")


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_is_refused_cleanly(text):
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return
    try:
        dgseg.Case.from_dict(doc)
    except dgseg.CaseError as e:
        assert "\n" not in str(e)


DPM_BASE = {
    "name": "p",
    "kind": "dpm",
    "dpm": {"size_ratio": 1.4, "box": [6.0, 4.0, 3.0], "end": 1.0, "save_every": 0.1},
}
particle_keys = st.sampled_from(
    ["name", "kind", "bogus", "dpm.bogus", "sweep.bogus"]
    + [f"dpm.{k}" for k in DPM_KEYS]
    + [f"sweep.{k}" for k in SWEEP_KEYS]
)
particle_values = st.one_of(
    scalars,
    st.sampled_from(["dpm", "sweep"]),
    st.lists(st.floats(0.1, 6.0), min_size=1, max_size=4),
    st.lists(st.integers(0, 600), min_size=3, max_size=3),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(particle_keys, particle_values), min_size=1, max_size=4))
def test_particle_cases_validate_or_name_a_key(changes):
    """``kind = "dpm"`` / ``"sweep"`` documents go through the same engine: a valid case has
    every [dpm] key resolved, anything else is one CaseError line."""
    case = validate_or_one_line_error(DPM_BASE, changes)
    if case is None:
        return
    assert case.kind in ("dpm", "sweep")
    assert set(case.data["dpm"]) >= set(DPM_KEYS) - {"size_ratio", "density_ratio"}
    assert case.data["dpm"]["dt"] <= case.data["dpm"]["tc"] / 10
    if case.kind == "sweep":
        assert case.sweep.size_ratios == sorted(set(case.sweep.size_ratios))
