"""Mesh sequencing of the adaptive section (``[adapt] sequence = true``, ``dg/sequencing.py``):
the step ladder, mass and bounds across the level ramp, the same steady state as the run without
sequencing, restart on the saved level, and the one-line errors of its keys."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from test_adaptive_section import slipping as adaptive_slipping

import dgseg
from dgseg.dg.adaptive_section import AdaptiveSection2D
from dgseg.dg.fields import mass, phi_range
from dgseg.dg.sequencing import SEQUENCED_BAND, step_ladder
from dgseg.errors import CaseError
from dgseg.problems import column_case


def slipping(**changes) -> dgseg.Case:
    """``tests/test_adaptive_section.py``'s problem (figure 2(a) with basal slip 0.5 on a 10 x 5
    coarse mesh, p = 1, to its steady state, L1 against ``dgseg.exact``) with two levels."""
    return adaptive_slipping(**({"mesh__levels": 2} | changes))


@pytest.mark.parametrize("every", [20.0, 0.25, 0.013])
def test_step_ladder_halves_per_level_and_divides_the_output_interval(every):
    dt_max = 0.0041
    ladder = step_ladder(dt_max, every, 5, 2)
    assert sorted(ladder) == [2, 3, 4, 5]
    assert ladder[5] <= dt_max
    for lv, dt in ladder.items():
        assert dt == ladder[5] * 2 ** (5 - lv)  # exactly: powers of two
        n = every / dt
        assert abs(n - round(n)) < 1e-9 * n  # whole steps per output interval
        assert dt <= dt_max * 2 ** (5 - lv)  # stable: the level's smallest elements
    # the coarsest level is the output-aligned step of its own limit
    assert ladder[2] == every / np.ceil(every / (8 * dt_max))


def test_mass_and_bounds_after_every_adaptation_across_the_ramp(monkeypatch):
    """Every adaptation of a sequenced run keeps the mass (relative 1e-13: the transfer's
    round-off; measured 2e-16) and the means and check points in [0, 1], and never refines
    beyond the level allowed at that moment; the run's species-1 balance closes to 1e-12."""
    seen = {"n": 0, "mass": 0.0, "lo": np.inf, "hi": -np.inf, "levels": set()}
    adapt = AdaptiveSection2D.adapt

    def checked(self, marks, U):
        m0 = mass(self, U)
        V = adapt(self, marks, U)
        seen["n"] += 1
        seen["mass"] = max(seen["mass"], abs(mass(self, V) - m0) / m0)
        lo, hi = phi_range(self, V)
        means = V @ self.tables.mean
        seen["lo"] = min(seen["lo"], lo, float(means.min()))
        seen["hi"] = max(seen["hi"], hi, float(means.max()))
        assert self.tree.level.max() <= self.levels
        seen["levels"].add(self.levels)
        return V

    monkeypatch.setattr(AdaptiveSection2D, "adapt", checked)
    s = dgseg.run(slipping(adapt__sequence=True, adapt__sequence_tol=1e-2), write=False).summary
    assert seen["levels"] == {0, 1, 2} and seen["n"] > 50
    assert seen["mass"] < 1e-13, seen["mass"]
    assert seen["lo"] >= -1e-13 and seen["hi"] <= 1.0 + 1e-13, (seen["lo"], seen["hi"])
    assert s["mass_balance"] < 1e-12
    assert [e["level"] for e in s["sequence"]] == [0, 1, 2]


def test_sequenced_run_reaches_the_steady_state_of_the_plain_run():
    """With the default tolerance the sequenced run stops at time.steady_tol on the finest level
    with the L1 error of the run without sequencing to 1e-3 relative (the steady states of the
    same scheme on meshes adapted along different paths, with the ladder's step instead of the
    output-aligned one; measured 2.3e-5 at levels 2, 5e-5 at 3 and 1.5e-4 at 4), on the same
    number of elements and never more than the run without it."""
    plain = dgseg.run(slipping(), write=False).summary
    seq = dgseg.run(slipping(adapt__sequence=True), write=False).summary
    assert seq["steady"] and seq["steady_rate"] < 1e-8
    assert [e["level"] for e in seq["sequence"]] == [0, 1, 2]
    assert abs(seq["l1_error"] - plain["l1_error"]) < 1e-3 * plain["l1_error"]
    assert seq["elements_final"] == plain["elements_final"]
    assert seq["elements_max"] <= plain["elements_max"]


def test_levels_above_the_start_keep_the_narrow_band(monkeypatch):
    """At p = 0 with ``ssprk10_2`` (a 9x step: ``band_for`` gives a band of several elements)
    the levels above the start refine ``SEQUENCED_BAND`` face neighbours around the marked
    elements only (``dg/sequencing.py``: they start at a steady state, the shocks stand still),
    and the steady state is still that of the run without sequencing: L1 to 1% relative
    (measured 0.09% at levels 4: the narrower strip of finest elements along the shocks; 0.26%
    at 6), on fewer than two thirds of its elements (measured 3248 against 6428)."""
    changes = dict(
        mesh__levels=4, solver__order=0, solver__limiter="bounds", solver__integrator="ssprk10_2"
    )
    bands = {}
    adapt = AdaptiveSection2D.adapt

    def seen(self, marks, U):
        bands.setdefault(self.levels, set()).add(self.band)
        return adapt(self, marks, U)

    plain = dgseg.run(slipping(**changes), write=False).summary
    monkeypatch.setattr(AdaptiveSection2D, "adapt", seen)
    seq = dgseg.run(slipping(adapt__sequence=True, **changes), write=False).summary
    assert seq["steady"] and plain["steady"]
    assert min(bands[0]) > 1  # the wave-speed band on the start level
    assert all(bands[lv] == {SEQUENCED_BAND} for lv in (1, 2, 3, 4)), bands
    assert abs(seq["l1_error"] - plain["l1_error"]) < 1e-2 * plain["l1_error"]
    assert seq["elements_final"] < 2 / 3 * plain["elements_final"]


def test_finest_level_stops_coarsening_once_its_transient_is_over():
    """On the finest level a rate below ``sqrt(sequence_tol * steady_tol)`` switches coarsening
    off (``dg/sequencing.py``: the tree can then only grow, so it cannot change back and forth
    for ever), and then ``marks_from_indicator_2d`` gives no -1; on a coarser level the same
    rate raises the level instead."""
    from types import SimpleNamespace

    from test_adaptive_section import FLUX, VEL, phi_in

    from dgseg.dg.adaptive_section import marks_from_indicator_2d
    from dgseg.dg.sequencing import LevelSequence
    from dgseg.dg.tables import tables_2d

    semi = AdaptiveSection2D(tables_2d(1), 5, 4, 1.4, 2, FLUX, VEL, phi_in, S=1.5)
    steady = SimpleNamespace(rate=1.0, tol=0.0)
    adapt = SimpleNamespace(dt=None)
    seq = LevelSequence(semi, 2, {0: 0.4, 1: 0.2, 2: 0.1}, 1e-2, steady, adapt, 1e-8)
    seq.set_level(1, 0.0)
    state = SimpleNamespace(t=1.0)
    steady.rate = 1e-6  # below the freeze tolerance 1e-5, but not on the finest level
    seq.after_step(state, None)
    assert semi.levels == 2 and semi.coarsen  # raised, still coarsening
    steady.rate = 2e-5  # finest level, above sqrt(1e-2 * 1e-8) = 1e-5
    seq.after_step(state, None)
    assert semi.coarsen
    values = np.zeros(semi.n)  # everything below the coarsen threshold
    assert (marks_from_indicator_2d(semi, values, 0.02, 0.005) == -1).all()
    steady.rate = 0.9e-5
    seq.after_step(state, None)
    assert not semi.coarsen
    assert (marks_from_indicator_2d(semi, values, 0.02, 0.005) == 0).all()


def test_restart_resumes_on_the_saved_level(tmp_path):
    """A sequenced run stopped at t = 1.75 (on level 1: raised at t ~ 1.55, level 2 comes at
    t ~ 1.92) and restarted gives the straight run's coefficients, mesh and level history."""
    case = slipping(adapt__sequence=True, adapt__sequence_tol=1e-2, output__every=0.25)
    first = dgseg.run(case.replace({"time.end": 1.75}), tmp_path / "a", quiet=True).summary
    assert first["sequence"][-1]["level"] == 1
    shutil.copytree(tmp_path / "a", tmp_path / "c")
    res = dgseg.run(case, tmp_path / "a", quiet=True, restart=True)
    straight = dgseg.run(case, tmp_path / "b", quiet=True)
    assert res.semi.tree.same_as(straight.semi.tree)
    assert res.U.shape == straight.U.shape and np.max(np.abs(res.U - straight.U)) < 1e-13
    assert res.summary["sequence"][-1] == straight.summary["sequence"][-1]
    assert res.summary["sequence"][0] == {"level": 1, "time": 1.75, "dt": first["dt"] * 2}
    assert res.summary["mass_balance"] < 1e-12
    # the level-1 step resumed without sequencing: refused (its tree's level is not mesh.levels)
    with pytest.raises(CaseError, match="--restart.*adapt.sequence = true") as e:
        dgseg.run(slipping(output__every=0.25), tmp_path / "c", quiet=True, restart=True)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "make, key",
    [
        (lambda: slipping(adapt__sequence=True, adapt__sequence_start=2), "adapt.sequence_start"),
        (lambda: slipping(adapt__sequence=True, adapt__sequence_tol=1e-9), "adapt.sequence_tol"),
        (lambda: slipping(adapt__sequence_tol=1e-3), "adapt.sequence_tol"),
        (lambda: slipping(adapt__sequence_start=0), "adapt.sequence_start"),
        (lambda: slipping(adapt__sequence="yes"), "adapt.sequence"),
        (
            lambda: column_case(mesh__levels=2, adapt__sequence=True),
            "adapt.sequence",
        ),
        (
            lambda: slipping(adapt__sequence=True, time__mode="steady"),
            "adapt.sequence",
        ),
    ],
)
def test_bad_sequence_keys_give_one_line(make, key):
    with pytest.raises(CaseError) as e:
        make()
    msg = str(e.value)
    assert msg.startswith(key) and "\n" not in msg, msg
