"""Stability matrix: dgseg on stiff and extreme cases (issue 7).

Every combination of
  k = s^a from 0.027 to 8 (s = 0.3..2, a = 1..3) and s^a = r exactly (S = 0, nothing moves),
  S = +-1e-3, +-1, +-1e3 (the wave speed, hence the step, is set by S),
  initial fill phi in {0, 1e-12, 0.5, 1 - 1e-12, 1},
  p = 0..3, coarse and fine meshes,
for the column (scene z, against the exact solution), plus chute sections (scene xz) with
alpha = 0 (u = 0 at the base) and with the Bagnold velocity and shear rate (sqrt(1 - z) has an
infinite slope at the surface), and CFL numbers up to the documented limit (1) and above it.

Each row checks: no NaN/Inf; 0 <= phi <= 1 to round-off (1e-13) at every check point; the
species-1 balance closed to 1e-12 relative; for the column, the L1 error against the exact
solution at t = 0.6 x (time to full segregation: both shocks in flight) below 1.5 h (each
shock smeared over about one element costs about h x jump); above the stable CFL: stable as
above, or stopped with a clear message.

    python benchmarks/stability.py            # the full matrix (about 1500 runs)
    python benchmarks/stability.py --quick    # a sample, in seconds

Writes benchmarks/results/stability.json and prints a summary table.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import _common as C  # noqa: I001  (puts this checkout first on sys.path)
import numpy as np

import dgseg
from dgseg.dg.timestepping import SolverDiverged
from dgseg.runs.exact import errors_against_exact

RESULTS = Path(__file__).parent / "results"
KS = [(0.3, 3.0), (0.3, 1.0), (1.0, 1.0), (1.26, 3.0), (2.0, 2.0), (2.0, 3.0)]  # (s, a)
SS = [1e-3, -1e-3, 1.0, -1.0, 1e3, -1e3]
PHIS = [0.0, 1e-12, 0.5, 1.0 - 1e-12, 1.0]
ORDERS = [0, 1, 2, 3]
MESHES = [10, 40]
# the column's L1 error against the exact solution (two shocks in flight), in element heights:
# the worst entry of the full matrix measured 1.32 h (p = 0, nz = 40, k = 0.027, S = 1e3)
L1_BOUND = 1.5


def column_doc(s, a, S, phi, p, nz, cfl=0.9, zero_S=False):
    k = s**a
    D = phi + (1 - phi) * k
    flow = {"S0": 1.0} if zero_S else {"S": S}
    return {
        "name": "stab",
        "scene": "z",
        "mixture": {"size_ratio": s, "a": a, "density_ratio": k if zero_S else 1.0},
        "flow": flow,
        "initial": {"phi": phi},
        "mesh": {"nz": nz},
        "solver": {"order": p, "cfl": cfl},
        "time": {"end": 1.0 if zero_S else 0.6 * D / abs(S)},
        "output": {"every": 1e9},
    }


def section_doc(p, profile, cfl, phi, S=1.5):
    flow = (
        {"velocity": "bagnold", "shear_rate": "bagnold", "M": 0.1 * S}
        if profile == "bagnold"
        else {"velocity": "linear", "alpha": 0.0, "S": S}
    )
    return {
        "name": "stab",
        "scene": "xz",
        "mixture": {"size_ratio": 1.26, "a": 3, "density_ratio": 0.5},
        "flow": flow,
        "inflow": {"phi0": phi},
        "initial": {"phi": 1.0 - phi},
        "mesh": {"length": 2.0, "nx": 16, "nz": 8},
        "solver": {"order": p, "cfl": cfl},
        "time": {"end": 1.0},
        "output": {"every": 1e9},
    }


def check(doc: dict, compare: bool, above_limit: bool) -> dict:
    case = dgseg.Case.from_dict(doc)
    row = {"case": doc}
    t0 = time.perf_counter()
    try:
        res = dgseg.run(case, write=False, quiet=True)
    except SolverDiverged as e:
        row.update(outcome="stopped", message=str(e), wall=time.perf_counter() - t0)
        row["ok"] = above_limit  # a clear stop is fine above the limit only
        return row
    s = res.summary
    row.update(
        outcome="stable",
        wall=time.perf_counter() - t0,
        steps=s["steps"],
        phi_min=s["phi_min"],
        phi_max=s["phi_max"],
        mass_balance=s["mass_balance"],
    )
    ok = bool(np.all(np.isfinite(res.U)))
    ok &= s["phi_min"] >= -1e-13 and s["phi_max"] <= 1 + 1e-13
    ok &= s["mass_balance"] <= 1e-12
    if compare:
        h = 1.0 / doc["mesh"]["nz"]
        err = errors_against_exact(case, res.semi, res.U, s["final_time"])["l1_error"]
        row["l1_error"] = err
        row["l1_bound"] = L1_BOUND * h
        ok &= err <= L1_BOUND * h
    row["ok"] = bool(ok)
    return row


def matrix(quick: bool) -> list[tuple[dict, bool, bool]]:
    """(case dict, compare with exact, above the CFL limit) for every entry."""
    entries = []
    for (s, a), S, phi, p, nz in itertools.product(KS, SS, PHIS, ORDERS, MESHES):
        entries.append((column_doc(s, a, S, phi, p, nz), True, False))
    for phi, p, nz in itertools.product(PHIS, ORDERS, MESHES):
        entries.append((column_doc(1.26, 3.0, 0.0, phi, p, nz, zero_S=True), False, False))
    for p, profile, cfl, phi in itertools.product(
        ORDERS, ("linear", "bagnold"), (0.5, 1.0, 1.5, 3.0), (0.0, 0.6, 1.0)
    ):
        entries.append((section_doc(p, profile, cfl, phi), False, cfl > 1.0))
    for (s, a), p in itertools.product(KS, ORDERS):
        entries.append((column_doc(s, a, 1e3, 0.3, p, 20, cfl=1.5), False, True))
    if quick:  # a fixed sample of the coarse-mesh entries
        coarse = [e for e in entries if e[0]["mesh"]["nz"] <= 20]
        # 30 whose exact solution is not constant (a fill of 0.5 with S != 0: two shocks in
        # flight, so the L1 check can fail) and 10 of the others
        shocked = [e for e in coarse if e[1] and e[0]["initial"]["phi"] == 0.5]
        rest = [e for e in coarse if e not in shocked]
        rng = np.random.default_rng(2026)
        pick = rng.choice(len(shocked), size=30, replace=False)
        other = rng.choice(len(rest), size=10, replace=False)
        entries = [shocked[i] for i in sorted(pick)] + [rest[i] for i in sorted(other)]
    return entries


def describe(doc: dict) -> str:
    m, f = doc["mixture"], doc["flow"]
    k = m["size_ratio"] ** m["a"]
    phi = doc["initial"]["phi"] if doc["scene"] == "z" else doc["inflow"]["phi0"]
    S = f.get("S", "0" if "S0" in f else "bagnold")
    return (
        f"{doc['scene']:>2} k={k:<7.3g} S={S!s:<7} phi={phi:<8.3g} p={doc['solver']['order']} "
        f"n={doc['mesh']['nz']:<3} cfl={doc['solver']['cfl']}"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a sample of 40 entries")
    ap.add_argument("--out", default=str(RESULTS / "stability.json"))
    args = ap.parse_args(argv)
    rows = []
    t0 = time.perf_counter()
    for doc, compare, above in matrix(args.quick):
        rows.append(check(doc, compare, above))
        rows[-1]["label"] = describe(doc)
    bad = [r for r in rows if not r["ok"]]
    stopped = [r for r in rows if r["outcome"] == "stopped"]
    print(
        f"{len(rows)} entries, {len(rows) - len(bad)} green, {len(bad)} red, "
        f"{len(stopped)} stopped with a message (all above the CFL limit), "
        f"{time.perf_counter() - t0:.0f} s"
    )
    worst = {
        "phi_min": min(r.get("phi_min", 0.0) for r in rows),
        "phi_max": max(r.get("phi_max", 0.0) for r in rows),
        "mass_balance": max(r.get("mass_balance", 0.0) for r in rows),
        "l1_over_bound": max(r.get("l1_error", 0.0) / r.get("l1_bound", 1.0) for r in rows),
    }
    print("worst: " + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    for r in bad:
        print(
            "RED  "
            + r["label"]
            + "  "
            + json.dumps(
                {
                    k: r.get(k)
                    for k in (
                        "outcome",
                        "message",
                        "phi_min",
                        "phi_max",
                        "mass_balance",
                        "l1_error",
                    )
                }
            )
        )
    for r in stopped[:5]:
        print("stop " + r["label"] + "  " + r["message"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                **C.record(argv),
                "quick": args.quick,
                "worst": worst,
                "green": len(rows) - len(bad),
                "red": len(bad),
                "rows": rows,
            },
            indent=1,
            default=float,
        )
    )
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
