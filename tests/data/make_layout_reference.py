"""Write ``layout_reference.h5``: the outputs of four small runs, kept to check that a
restructuring of the code changes no bit of what a run computes.

Run it from the repository root (``python tests/data/make_layout_reference.py``) only when a
change is *meant* to alter the numbers; the file records the commit it was made on.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent.parent))

import dgseg  # noqa: E402

CASES = HERE.parent.parent / "cases"

# figure 2(a) on a coarse mesh, transient (numba and numpy backends) and steady; figure 2(e)
# (Bagnold shear rate) transient; a graded column
RUNS = {
    "fig2a": (
        "fig2a-homogeneous-simple-shear.toml",
        {"mesh.nx": 32, "mesh.nz": 12, "time.end": 2.0, "output.every": 0.5},
    ),
    "fig2a_steady": ("fig2a-steady.toml", {"mesh.nx": 32, "mesh.nz": 12}),
    "fig2e": (
        "fig2e-homogeneous-bagnold.toml",
        {"mesh.nx": 24, "mesh.nz": 10, "time.end": 1.0, "output.every": 0.5, "solver.order": 2},
    ),
}


def column_case() -> dgseg.Case:
    return dgseg.Case.from_dict(
        {
            "name": "column",
            "scene": "z",
            "mixture": {"size_ratio": 2.0, "a": 1.0},
            "flow": {"S": 1.0},
            "initial": {"kind": "normally-graded", "phi": 0.4},
            "mesh": {"nz": 40},
            "solver": {"order": 3, "limiter": "tvb", "tvb_M": 10.0},
            "time": {"end": 0.8},
            "output": {"every": 0.2},
        }
    )


def runs():
    for key, (fname, changes) in RUNS.items():
        yield key, dgseg.Case.from_toml(CASES / fname).replace(changes)
    yield "column", column_case()


def compute(outdir: Path) -> dict[str, dict[str, np.ndarray]]:
    """Run every case into ``outdir``; the datasets to compare, by run."""
    out = {}
    for key, case in runs():
        res = dgseg.run(case, outdir / key, quiet=True)
        with h5py.File(res.paths["h5"], "r") as f:
            n = len(f["time"])
            out[key] = {"time": f["time"][()]}
            for i in range(n):
                out[key][f"coefficients/{i:06d}"] = f[f"raw/{i:06d}/coefficients"][()]
                out[key][f"phi/{i:06d}"] = f[f"steps/{i:06d}/phi"][()]
    return out


if __name__ == "__main__":
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        data = compute(Path(tmp))
    with h5py.File(HERE / "layout_reference.h5", "w") as f:
        f.attrs["commit"] = commit
        for key, sets in data.items():
            for name, arr in sets.items():
                f.create_dataset(f"{key}/{name}", data=arr, compression="gzip")
    print(f"wrote {HERE / 'layout_reference.h5'} at {commit}")
