"""A run made to diverge stops with the message, JSON status and exit code the README promises
(exit 1, ``status = "diverged"``, one line naming solver.cfl), and keeps what it saved."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import h5py
import numpy as np
import pytest

import dgseg
from dgseg.dg.callbacks import BalanceCallback
from dgseg.dg.fields import mass, project_initial
from dgseg.dg.timestepping import SolverDiverged, integrate
from dgseg.errors import RunStopped
from dgseg.runs.compose import build_semidiscretisation, initial_profile

# p = 1 without a limiter at ten times the stable step: linear instability, |U| grows ~4x a step
UNSTABLE = """name = "unstable"
scene = "z"
[mixture]
size_ratio = 2.0
a = 1.0
[flow]
S = 1.0
[initial]
kind = "normally-graded"
phi = 0.5
[mesh]
nz = 40
[solver]
order = 1
limiter = "none"
cfl = 10.0
[time]
end = 2.0
[output]
every = 0.05
"""


def test_unstable_run_stops_through_the_cli(tmp_path):
    case = tmp_path / "unstable.toml"
    case.write_text(UNSTABLE)
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "dgseg.cli", "run", str(case), "-o", str(out), "--quiet"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert "solver stopped" in lines[0] and "reduce solver.cfl" in lines[0]
    info = json.loads((out / "unstable.json").read_text())
    assert info["status"] == "diverged"
    assert "reduce solver.cfl" in info["message"]
    with h5py.File(out / "unstable.h5") as f:  # the saved steps are finite and complete
        n = f["time"].shape[0]
        assert n == info["saved_steps"] >= 1
        assert info["stopped_at"] == f["time"][n - 1] < 2.0
        assert all(np.isfinite(f[f"raw/{i:06d}/coefficients"][()]).all() for i in range(n))


def test_unstable_run_raises_through_the_api(tmp_path):
    case = dgseg.Case.from_dict(tomllib.loads(UNSTABLE))
    with pytest.raises(SolverDiverged, match="reduce solver.cfl"):
        dgseg.run(case, tmp_path, quiet=True)
    info = json.loads((tmp_path / "unstable.json").read_text())
    assert info["status"] == "diverged" and info["message"]


def test_balance_callback_stops_a_run_that_creates_mass():
    """A right-hand side that adds species 1 (a planted conservation bug) opens the balance."""
    case = dgseg.Case.from_dict(
        {
            "name": "leak",
            "scene": "z",
            "mixture": {"size_ratio": 2.0, "a": 1.0},
            "flow": {"S": 1.0},
            "initial": {"phi": 0.5},
            "mesh": {"nz": 20},
            "solver": {"order": 1, "limiter": "bounds"},
            "time": {"end": 0.5},
        }
    )
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, initial_profile(case))

    def leaky(U):
        L, rate = semi.rhs(U)
        L[0, 0] += 1e-4  # a source in the first element's mean
        return L, rate

    cb = BalanceCallback(semi, mass(semi, U0), 0.0)
    with pytest.raises(SolverDiverged, match="species-1 balance is off"):
        integrate(U0, 0.0, 0.5, 0.2 * semi.stable_dt(), leaky, lambda U: 0, "ssprk3", [cb])
    assert issubclass(SolverDiverged, RunStopped)
