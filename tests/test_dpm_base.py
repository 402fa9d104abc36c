"""The two base set-ups of "What moves the line" (docs/dpm.md): ``[dpm] base`` (the settled
slice or a sparse unsettled monolayer) and ``[dpm] base_mass`` (the base particles' mass in the
reduced mass of the base contacts: infinite, or 1 as MercuryDPM's driver for TBT14), on both
engines; and the sweep's default worker count with MPI ranks."""

from __future__ import annotations

import math
import pathlib
import re
import shutil

import h5py
import numpy as np
import pytest

from dgseg.cli import main
from dgseg.dpm import lammps, run_dpm_case
from dgseg.dpm.chute import (
    BASE_RADIUS,
    MONOLAYER_COVERAGE,
    MONOLAYER_THICKNESS,
    make_base,
    make_monolayer,
)
from dgseg.dpm.from_case import chute, mixture
from dgseg.dpm.params import default_workers, validate_dpm, validate_sweep
from dgseg.errors import CaseError

# 84 flowing particles; s = 1.4 gives two species masses that differ from each other and from 1
SMALL = {
    "size_ratio": 1.4,
    "density_ratio": 1.0,
    "box": [6.0, 4.0, 3.0],
    "end": 0.5,
    "save_every": 0.05,
    "snapshot_every": 0.25,
}
needs_lmp = pytest.mark.skipif(
    shutil.which("lmp") is None, reason="LAMMPS (lmp) is not installed: apt-get install lammps"
)


def resolved(**dpm):
    return validate_dpm({"name": "t", "kind": "dpm", "dpm": {**SMALL, **dpm}})[1]


def native(**dpm):
    d = resolved(**dpm)
    mix = mixture(d)
    return d, mix, chute(d, mix, threads=1)


# -- the monolayer base ---------------------------------------------------------------------------


def _min_gap(x, L, W):
    """Smallest surface gap between two base spheres (periodic in x and y)."""
    d = x[:, None, :] - x[None, :, :]
    d[..., 0] -= L * np.rint(d[..., 0] / L)
    d[..., 1] -= W * np.rint(d[..., 1] / W)
    r = np.sqrt((d**2).sum(-1))
    r[np.diag_indices(len(x))] = np.inf
    return r.min() - 2 * BASE_RADIUS


@pytest.mark.parametrize(("L", "W", "seed"), [(10.0, 5.0, 1), (20.0, 10.0, 3)])
def test_the_monolayer_has_its_coverage_and_thickness(L, W, seed):
    x, zwall = make_monolayer(L, W, seed)
    area = math.pi * BASE_RADIUS**2
    n = len(x)
    assert n == round(MONOLAYER_COVERAGE * L * W / area)
    # projected coverage 0.5 to within one sphere's share of the area
    assert abs(n * area / (L * W) - MONOLAYER_COVERAGE) <= area / (L * W)
    # centres in [-thickness, 0], spread over it (unsettled: not one plane), inside the box
    z = x[:, 2]
    assert z.min() >= -MONOLAYER_THICKNESS - 1e-12 and z.max() <= 1e-12
    assert np.ptp(z) > 0.8 * MONOLAYER_THICKNESS
    assert abs(z.mean() + MONOLAYER_THICKNESS / 2) < 0.1  # uniform heights: mean -thickness/2
    assert ((x[:, 0] >= 0) & (x[:, 0] < L) & (x[:, 1] >= 0) & (x[:, 1] < W)).all()
    assert _min_gap(x, L, W) >= 0.0  # no overlaps, across the periodic faces too
    assert zwall == pytest.approx(z.min() - BASE_RADIUS, abs=0)
    # sparser than the settled slice of the same box
    slice_x, _ = make_base(L, W, seed)
    assert n < 0.6 * len(slice_x)
    # seeded
    x2, _ = make_monolayer(L, W, seed)
    x3, _ = make_monolayer(L, W, seed + 1)
    assert np.array_equal(x, x2) and not np.array_equal(x, x3)


def test_the_case_key_chooses_the_base_and_the_default_is_the_slice():
    d, mix, sim = native()
    assert d["base"] == "slice" and d["base_mass"] == "flowing"
    L, W, _ = d["box"]
    bx, zwall = make_base(L, W, d["seed"])
    assert np.array_equal(sim.x[sim.nflow :], bx) and sim.zwall == zwall
    _, _, mono = native(base="monolayer")
    mx, mzwall = make_monolayer(L, W, d["seed"])
    assert np.array_equal(mono.x[mono.nflow :], mx) and mono.zwall == mzwall
    # the fill is the same (in input order: the list builds renumber by cell): only the base
    # changed
    a = mono.x[mono.input_order()][: mono.nflow]
    assert np.array_equal(a, sim.x[sim.input_order()][: sim.nflow])


def test_a_native_run_on_the_monolayer_with_unit_base_mass(tmp_path):
    res = run_dpm_case(
        {
            "name": "m",
            "kind": "dpm",
            "dpm": {**SMALL, "end": 1.5, "base": "monolayer", "base_mass": "unit"},
        },
        tmp_path,
        quiet=True,
    )
    assert res["status"] == "completed" and res["n_particles"]["base"] == round(
        MONOLAYER_COVERAGE * 24.0 / (math.pi / 4)
    )
    with h5py.File(tmp_path / "m.h5") as f:
        ke, ov = f["kinetic_energy"][()], f["max_overlap"][()]
    assert np.isfinite(ke).all() and ke[-1] > 0  # landed and moving, no blow-up
    assert np.nanmax(ov) < 0.05


# -- the base mass in the reduced mass ------------------------------------------------------------


def closed_form(m: float, tc: float, e: float) -> tuple[float, float]:
    """``(k_n, gamma_n)`` of a contact of reduced mass ``m`` with duration tc, restitution e
    (docs/equations.md section 4)."""
    gn = -2.0 * m * math.log(e) / tc
    return m * ((math.pi / tc) ** 2 + (gn / (2 * m)) ** 2), gn


def test_unit_base_mass_changes_exactly_the_base_contacts_as_the_closed_form_says():
    kw = {"tc": 0.004, "restitution": 0.8}
    _, mix, flow = native(**kw)
    _, _, unit = native(base_mass="unit", **kw)
    masses = {1: mix.m1, 2: mix.m2}
    assert mix.m1 != mix.m2 and 1.0 not in masses.values()
    for a in (1, 2):
        for T in ("KN", "GN", "KT", "GT"):
            # pairs of flowing particles: bit for bit the same
            for b in (1, 2):
                assert getattr(unit, T)[a, b] == getattr(flow, T)[a, b]
        for tab in (flow, unit):  # the tables are symmetric
            assert tab.KN[a, 0] == tab.KN[0, a] and tab.GN[a, 0] == tab.GN[0, a]
        m = masses[a]
        # flowing: m = m_i; unit: the base particle of mass 1, m = m_i/(m_i + 1)
        for sim, mr in ((flow, m), (unit, m / (m + 1.0))):
            kn, gn = closed_form(mr, 0.004, 0.8)
            assert sim.KN[a, 0] == pytest.approx(kn, rel=1e-14)
            assert sim.GN[a, 0] == pytest.approx(gn, rel=1e-14)
            assert sim.KT[a, 0] == pytest.approx(2 / 7 * kn, rel=1e-14)
            assert sim.GT[a, 0] == sim.GN[a, 0]
            # what the constants mean: duration tc and restitution e for that reduced mass
            omega = math.sqrt(sim.KN[a, 0] / mr - (sim.GN[a, 0] / (2 * mr)) ** 2)
            assert math.pi / omega == pytest.approx(0.004, rel=1e-12)
            assert math.exp(-sim.GN[a, 0] / (2 * mr) * 0.004) == pytest.approx(0.8, rel=1e-12)
        # both constants scale with the reduced mass: 1/(1 + m_i) of the flowing-mass ones
        assert unit.KN[a, 0] / flow.KN[a, 0] == pytest.approx(1 / (1 + m), rel=1e-14)
        assert unit.GN[a, 0] / flow.GN[a, 0] == pytest.approx(1 / (1 + m), rel=1e-14)


MODEL = re.compile(
    r"hooke (\S+) (\S+) tangential linear_history (\S+) (\S+) (\S+) damping velocity"
)


def deck_constants(tmp_path: pathlib.Path, **dpm) -> tuple[dict, str]:
    """The LAMMPS deck of the case: ``{(i, j): (kn, gn, kt, gt)}`` for the pair_coeff lines and
    ``("wall", i)`` for the walls, and the deck text."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    name, d = validate_dpm(
        {"name": "t", "kind": "dpm", "dpm": {**SMALL, "engine": "lammps", **dpm}}
    )
    files = lammps.files_for({"h5": tmp_path / f"{name}.h5"})
    lammps.prepare(name, d, files)
    text = files["lammps"].read_text()
    out = {}
    for m in re.finditer(r"^pair_coeff (\d) (\d) (.*)$", text, re.M):
        kn, gn, kt, xt, _ = (float(v) for v in MODEL.fullmatch(m[3]).groups())
        out[(int(m[1]), int(m[2]))] = (kn, gn, kt, xt * gn)
    for m in re.finditer(r"^fix wall(\d) species\d wall/gran granular (.*) zplane", text, re.M):
        kn, gn, kt, xt, _ = (float(v) for v in MODEL.fullmatch(m[2]).groups())
        out[("wall", int(m[1]))] = (kn, gn, kt, xt * gn)
    return out, text


def test_the_lammps_deck_takes_the_unit_base_mass_from_the_native_tables(tmp_path):
    flow, text_flow = deck_constants(tmp_path / "f")
    unit, _ = deck_constants(tmp_path / "u", base_mass="unit")
    _, mix, sim = native(base_mass="unit")
    masses = {1: mix.m1, 2: mix.m2}
    for pair in ((1, 1), (1, 2), (2, 2)):
        assert unit[pair] == flow[pair]  # flowing pairs unchanged
    for i in (1, 2):
        m = masses[i]
        kn, gn = closed_form(m / (m + 1.0), 0.005, 0.88)
        for key in ((i, 3), ("wall", i)):  # the base type and the wall beneath it
            assert unit[key] == (sim.KN[i, 0], sim.GN[i, 0], sim.KT[i, 0], sim.GT[i, 0])
            assert unit[key][0] == pytest.approx(kn, rel=1e-14)
            assert unit[key][1] == pytest.approx(gn, rel=1e-14)
            fkn, fgn = closed_form(m, 0.005, 0.88)
            assert flow[key][0] == pytest.approx(fkn, rel=1e-14)
            assert flow[key][1] == pytest.approx(fgn, rel=1e-14)
    # ``damping velocity``: LAMMPS uses gamma_n as given, so the base atoms' own mass in the
    # data file (whatever it is) does not enter; the default damping model would rescale it
    assert text_flow.count("damping velocity") == 8
    # the defaults spelled out give the same deck as the defaults left out
    explicit, text_explicit = deck_constants(tmp_path / "e", base="slice", base_mass="flowing")
    assert text_explicit == text_flow


@pytest.mark.parametrize("base", ["slice", "monolayer"])
def test_same_seed_same_particles_on_both_engines(tmp_path, base):
    """The LAMMPS data file holds the native engine's initial state (its first snapshot) bit for
    bit, for either base."""
    dpm = {**SMALL, "seed": 5, "base": base}
    _, text = deck_constants(tmp_path, **{k: v for k, v in dpm.items() if k not in SMALL})
    lines = (tmp_path / "t.data").read_text().splitlines()
    n = int(lines[2].split()[0])
    start = lines.index("Atoms # sphere") + 2
    tab = np.array([[float(v) for v in ln.split()] for ln in lines[start : start + n]])
    run_dpm_case(
        {"name": "nat", "kind": "dpm", "dpm": {**dpm, "end": 0.001, "save_every": 0.001}},
        tmp_path,
        quiet=True,
    )
    with h5py.File(tmp_path / "nat.h5") as f:
        x = f["snapshots/00000/position"][()]
        sp = f["snapshots/00000/species"][()]
    assert n == len(x)
    assert np.array_equal(tab[:, 4:7], x)
    assert np.array_equal(np.where(tab[:, 1] == 3, 0, tab[:, 1]).astype(int), sp)
    nbase = int((sp == 0).sum())
    if base == "monolayer":
        assert nbase == round(MONOLAYER_COVERAGE * 24.0 / (math.pi / 4))
    zwall = float(re.search(r"zplane (\S+) NULL", text)[1])
    assert zwall == pytest.approx(x[sp == 0, 2].min() - BASE_RADIUS, abs=1e-15)


@needs_lmp
def test_both_engines_agree_over_the_first_landing_on_the_unit_mass_monolayer(tmp_path):
    """As tests/test_dpm_lammps.py checks for the defaults: over the first landing (t <= 1.2),
    where the falling particles hit the base (and, through its gaps, the wall), D_com of the two
    engines agrees to 1e-4 on the monolayer with base mass 1: the same sparse base, placed from
    the same seed, on both. This window does not tell the base mass apart (LAMMPS with
    m = m_i against native with base mass 1 differs by 6e-5 here, the matched pair by 2.6e-5):
    that both engines use the unit-mass constants is checked on the deck's numbers above."""
    out = {}
    for eng in ("native", "lammps"):
        dpm = {
            **SMALL,
            "engine": eng,
            "end": 1.2,
            "snapshot_every": 0.6,
            "base": "monolayer",
            "base_mass": "unit",
        }
        run_dpm_case({"name": eng, "kind": "dpm", "dpm": dpm}, tmp_path, quiet=True)
        with h5py.File(tmp_path / f"{eng}.h5") as f:
            out[eng] = (f["time"][()], f["D_com"][()])
    (t, a), (t2, b) = out["native"], out["lammps"]
    assert np.allclose(t, t2, atol=1e-12)
    assert np.abs(a - b).max() < 1e-4
    assert np.ptp(a) > 40 * 1e-4


# -- refused values -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value"), [("base", "flat"), ("base", 1), ("base_mass", "heavy"), ("base_mass", 1.0)]
)
def test_bad_base_values_are_one_line_case_errors(key, value):
    with pytest.raises(CaseError) as err:
        validate_dpm({"name": "t", "kind": "dpm", "dpm": {**SMALL, key: value}})
    msg = str(err.value)
    assert err.value.key == f"dpm.{key}" and "\n" not in msg
    assert ("slice" in msg and "monolayer" in msg) or ("flowing" in msg and "unit" in msg)


def test_bad_base_value_exits_2_with_one_line(tmp_path, capsys):
    case = tmp_path / "bad.toml"
    case.write_text(
        'name = "bad"\nkind = "dpm"\n[dpm]\nsize_ratio = 1.4\nbox = [6.0, 4.0, 3.0]\n'
        'end = 0.5\nbase_mass = "one"\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(case), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dgseg: error: dpm.base_mass = ")
    assert not out.exists() or not any(out.iterdir())


# -- the sweep's default workers ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("threads", "mpi", "cores", "workers"),
    [(1, 1, 2, 2), (2, 1, 2, 1), (1, 2, 2, 1), (1, 2, 8, 4), (1, 3, 8, 2), (1, 4, 2, 1)],
)
def test_default_sweep_workers_times_threads_and_ranks_fit_the_cores(threads, mpi, cores, workers):
    w = default_workers(threads, mpi, cores)
    assert w == workers
    assert w * threads * mpi <= cores or w == 1  # one worker at least, even if it oversubscribes


def test_a_lammps_sweep_on_all_cores_of_ranks_gets_one_worker():
    import os

    cores = os.cpu_count() or 1
    doc = {
        "name": "sw",
        "kind": "sweep",
        "dpm": {"engine": "lammps", "mpi": cores, "box": [6.0, 4.0, 3.0], "end": 2.0},
        "sweep": {"size_ratios": [1.0, 1.2], "density_ratios": [1.0]},
    }
    _, sw, d = validate_sweep(doc)
    assert sw["workers"] == 1 and sw["workers"] * d["mpi"] <= cores
    doc["dpm"]["mpi"] = 1
    assert validate_sweep(doc)[1]["workers"] == cores


# -- sweeps stored before these keys ---------------------------------------------------------


def test_a_sweep_resumes_points_stored_before_the_base_keys_existed(tmp_path, capsys):
    """A point's JSON written before ``base`` and ``base_mass`` existed (its case has neither)
    was computed at their defaults: a resumed sweep keeps it; one asking for another base does
    not mix it in."""
    import json

    from dgseg.dpm import run_sweep_case

    doc = {
        "name": "sw",
        "kind": "sweep",
        "sweep": {"size_ratios": [1.25], "density_ratios": [1.0], "workers": 1},
        "dpm": {"box": [6.0, 4.0, 3.0], "end": 0.5, "save_every": 0.1, "snapshot_every": 0.5},
    }
    run_sweep_case(doc, tmp_path, quiet=True)
    point = tmp_path / "sw" / "s1.25-r1.json"
    old = json.loads(point.read_text())
    del old["case"]["dpm"]["base"], old["case"]["dpm"]["base_mass"]
    point.write_text(json.dumps(old))
    summary = json.loads((tmp_path / "sw.json").read_text())
    summary["complete"] = False
    (tmp_path / "sw.json").write_text(json.dumps(summary))
    capsys.readouterr()
    run_sweep_case(doc, tmp_path, quiet=False)
    assert "1 done, 0 to run" in capsys.readouterr().out
    (tmp_path / "sw.json").write_text(json.dumps(summary))
    doc["dpm"]["base_mass"] = "unit"
    with pytest.raises(CaseError, match="other"):
        run_sweep_case(doc, tmp_path, quiet=True)


# -- the study script -------------------------------------------------------------------------


@pytest.mark.slow
def test_the_line_study_runs_and_resumes(tmp_path):
    """benchmarks/dpm_line_study.py --quick on two variants: a complete results file with one
    run per (variant, point), the difference from the defaults, the run-length windows; a
    --resume with the same settings runs nothing again."""
    import json
    import subprocess
    import sys

    script = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "dpm_line_study.py"
    cmd = [sys.executable, str(script), "--quick", "--outdir", str(tmp_path), "--variants"]
    cmd += ["slice-flowing-H10", "slice-unit-H10"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    data = json.loads((tmp_path / "dpm_line_study_quick.json").read_text())
    assert data["complete"] and data["quick"] and len(data["runs"]) == 4
    assert {(x["variant"], x["base_mass"]) for x in data["runs"]} == {
        ("slice-flowing-H10", "flowing"),
        ("slice-unit-H10", "unit"),
    }
    for x in data["runs"]:
        assert x["status"] == "completed" and len(x["by_length"]) == 3
        assert x["by_length"][-1]["D_com"] == x["late"]["D_com"]
        assert math.isfinite(x["late"]["D_com"]) and "saturated" in x["late"]["saturation"]
    rows = {(r["variant"], tuple(r["case"])): r for r in data["table"]}
    for (v, case), r in rows.items():
        if v == "slice-unit-H10":
            ref = rows[("slice-flowing-H10", case)]
            assert r["minus_reference"] == pytest.approx(r["mean"] - ref["mean"], abs=1e-15)
    p = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "4 done before" in p.stdout, p.stdout + p.stderr
    again = json.loads((tmp_path / "dpm_line_study_quick.json").read_text())
    assert again["runs"] == data["runs"] and again["resumed_runs"] == 4
