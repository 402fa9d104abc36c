"""Time to the steady state of the slipping figure-2 section by time stepping, and its L1 error.

The section of ``dgseg.problems.section_error`` (figure 2(a) parameters, basal slip alpha =
0.5, fill to the steady state, ``steady_tol = 1e-8``), p = 0 and 1, on nx x nz = 2 nz meshes,
for several (limiter, integrator) configurations: the default (``venkat``, ``ssprk3``) and the
cheaper ones (``venkat_fused``: the two limiters in one pass; ``ssprk3_2`` etc.: more step per
right-hand side).  Process CPU time (``time.process_time``, one thread), the configurations
alternating within every round so that all are measured under the same load; medians over the
rounds.  L1 is :func:`dgseg.problems.l1_error_section` (pointwise, against the exact steady
solution), as in ``work_precision.py``.

    python benchmarks/section_speed.py [--rounds 3] [--quick] [--outdir DIR]
    python benchmarks/section_speed.py --limiters [--repeats 300]
    python benchmarks/section_speed.py --stepper [--rounds 3]
    python benchmarks/section_speed.py --report   # summary and crossings again, from the JSON

Writes benchmarks/results/section_speed.json.  ``--limiters`` times one stage limiter call
instead (``venkat`` = the smooth limiter then the bounds limiter, against ``venkat_fused``,
alternating call by call on copies of the same state: the section at t = 1, 80 x 40 and
160 x 80, p = 1 and 2) beside one RHS, and one p = 0 RHS with two face points against one
(``dgseg.dg.section_lean``), and writes section_speed_limiters.json.  ``--stepper`` runs the
cheapest configuration of each p with the Python loop and with ``solver.stepper = "compiled"``
(``dgseg.dg.section_stepper``), alternating, and writes section_speed_stepper.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)

#: (p, configurations (limiter, integrator), meshes nz); p = 0 has no limiter (a constant is its
#: mean), so only the integrator matters there.
PLAN = (
    (
        0,
        (("venkat", "ssprk3"), ("venkat", "ssprk5_2"), ("venkat", "ssprk10_2")),
        (40, 80, 160),
    ),
    (
        1,
        (
            ("venkat", "ssprk3"),
            ("venkat", "ssprk3_2"),
            ("venkat_fused", "ssprk3"),
            ("venkat_fused", "ssprk3_2"),
        ),
        (40, 80),
    ),
)
QUICK_PLAN = ((0, PLAN[0][1], (10,)), (1, PLAN[1][1], (10,)))
DEFAULT = ("venkat", "ssprk3")


def run_once(
    p: int, nz: int, limiter: str, integrator: str, stepper: str = "python", keep: bool = False
) -> dict:
    """One run to the steady state: CPU and wall seconds, steps, RHS, L1 (and the solution
    if ``keep``)."""
    import dgseg
    from dgseg.problems import l1_error_section, section_case

    case = section_case(
        flow__alpha=0.5,
        mesh__nx=2 * nz,
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=limiter,
        solver__integrator=integrator,
        solver__stepper=stepper,
        time__mode="transient",
        time__end=20.0,
        time__steady_tol=1e-8,
        output__every=20.0,
    )
    w0, c0 = time.perf_counter(), time.process_time()
    res = dgseg.run(case, write=False, quiet=True)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    s = res.summary
    return {
        "cpu": cpu,
        "wall": wall,
        "steps": s["steps"],
        "rhs": s["rhs_evaluations"],
        "final_time": s["final_time"],
        "steady": bool(s["steady"]),
        "l1": l1_error_section(case, res),
        "dofs": s["dofs"],
        "mass_balance": float(s["mass_balance"]),
        **({"U": res.U} if keep else {}),
    }


#: ``--stepper``: the cheapest configuration of each p (above), the Python loop against the
#: compiled one (``solver.stepper``), meshes nz.
STEPPER_PLAN = (
    (0, ("venkat", "ssprk10_2"), (40, 80, 160)),
    (1, ("venkat_fused", "ssprk3_2"), (40, 80)),
)


def measure_stepper(plan, rounds: int) -> list[dict]:
    """Per (p, mesh): the Python and the compiled loop, alternating within every round; CPU
    medians, their ratio, and the largest difference of the two final solutions."""
    import numpy as np

    C.set_threads(1)
    for p, cfg, _ in plan:  # warm-up: compile (or load) every kernel the runs use
        for stepper in ("python", "compiled"):
            run_once(p, 10, *cfg, stepper)
    rows = []
    for p, (lim, integ), meshes in plan:
        for nz in meshes:
            runs = {"python": [], "compiled": []}
            for _ in range(rounds):
                for stepper in runs:
                    runs[stepper].append(run_once(p, nz, lim, integ, stepper, keep=True))
            a, b = runs["python"][0], runs["compiled"][0]
            cpu = {k: statistics.median(r["cpu"] for r in v) for k, v in runs.items()}
            rows.append(
                {
                    "p": p,
                    "mesh": f"{2 * nz}x{nz}",
                    "nx": 2 * nz,
                    "nz": nz,
                    "limiter": lim,
                    "integrator": integ,
                    "python_cpu": cpu["python"],
                    "compiled_cpu": cpu["compiled"],
                    "python_cpus": [r["cpu"] for r in runs["python"]],
                    "compiled_cpus": [r["cpu"] for r in runs["compiled"]],
                    "speedup": cpu["python"] / cpu["compiled"],
                    "steps": a["steps"],
                    "same_steps": a["steps"] == b["steps"],
                    "final_time": a["final_time"],
                    "python_l1": a["l1"],
                    "compiled_l1": b["l1"],
                    "max_difference": float(np.max(np.abs(a["U"] - b["U"]))),
                    "mass_balance": max(r["mass_balance"] for v in runs.values() for r in v),
                }
            )
    return rows


def stepper_crossings(rows: list[dict], target: float = 1e-2) -> list[dict]:
    """Per p and loop: CPU seconds at L1 = ``target``, log-log between the bracketing meshes."""
    out = []
    for p in sorted({r["p"] for r in rows}):
        for loop in ("python", "compiled"):
            rs = [
                {
                    "p": p,
                    "limiter": r["limiter"],
                    "integrator": loop,
                    "nz": r["nz"],
                    "cpu_median": r[f"{loop}_cpu"],
                    "l1": r[f"{loop}_l1"],
                }
                for r in rows
                if r["p"] == p
            ]
            c = crossings(rs, target)[0]
            out.append({"p": p, "stepper": loop, "cpu": c["cpu"]})
    for c in out:
        py = next(d["cpu"] for d in out if d["p"] == c["p"] and d["stepper"] == "python")
        c["speedup"] = py / c["cpu"] if (py and c["cpu"]) else None
    return out


SCOLS = [
    ("p", "p", "{}"),
    ("mesh", "mesh", ""),
    ("limiter", "limiter", ""),
    ("integrator", "integrator", ""),
    ("python_cpu", "Python loop CPU s", "{:.3g}"),
    ("compiled_cpu", "compiled CPU s", "{:.3g}"),
    ("speedup", "speed-up", "{:.2f}x"),
    ("steps", "steps", "{}"),
    ("final_time", "t steady", "{:.2f}"),
    ("python_l1", "L1", "{:.3e}"),
    ("compiled_l1", "L1 compiled", "{:.3e}"),
    ("max_difference", "max |difference|", "{:.1e}"),
]
SXCOLS = [
    ("p", "p", "{}"),
    ("stepper", "stepper", ""),
    ("cpu", "CPU s at L1 = 1e-2", "{:.3g}"),
    ("speedup", "speed-up", "{:.2f}x"),
]


def measure(plan, rounds: int) -> list[dict]:
    C.set_threads(1)
    for p, configs, _ in plan:  # warm-up: compile every kernel the runs use
        for lim, integ in configs:
            run_once(p, 10, lim, integ)
    rows = []
    for p, configs, meshes in plan:
        for nz in meshes:
            runs = {cfg: [] for cfg in configs}
            for _ in range(rounds):
                for cfg in configs:  # alternating: every configuration once per round
                    runs[cfg].append(run_once(p, nz, *cfg))
            for (lim, integ), rs in runs.items():
                first = rs[0]
                cpu = statistics.median(r["cpu"] for r in rs)
                rows.append(
                    {
                        "p": p,
                        "mesh": f"{2 * nz}x{nz}",
                        "nx": 2 * nz,
                        "nz": nz,
                        "limiter": lim,
                        "integrator": integ,
                        "cpu_median": cpu,
                        "cpu": [r["cpu"] for r in rs],
                        "wall_median": statistics.median(r["wall"] for r in rs),
                        "steps": first["steps"],
                        "rhs": first["rhs"],
                        "final_time": first["final_time"],
                        "steady": first["steady"],
                        "l1": first["l1"],
                        "mass_balance": max(r["mass_balance"] for r in rs),
                        "same_answer": all(r["l1"] == first["l1"] for r in rs),
                        "cpu_per_rhs_dof": cpu / (first["rhs"] * first["dofs"]),
                    }
                )
            base = next(
                r for r in rows[-len(configs) :] if (r["limiter"], r["integrator"]) == DEFAULT
            )
            for r in rows[-len(configs) :]:
                r["speedup"] = base["cpu_median"] / r["cpu_median"]
                r["rhs_ratio"] = r["rhs"] / base["rhs"]
    return rows


def measure_limiters(repeats: int) -> list[dict]:
    """CPU seconds per call of the two stage limiters and of the RHS on the section at t = 1."""
    import numpy as np

    import dgseg
    from dgseg.dg.limiters import stage_limiter, venkat_limiter_2d
    from dgseg.problems import section_case

    C.set_threads(1)
    rows = []
    for p, nz in ((1, 40), (1, 80), (2, 40)):
        case = section_case(
            flow__alpha=0.5,
            mesh__nx=2 * nz,
            mesh__nz=nz,
            solver__order=p,
            time__end=1.0,
            time__steady_tol=0.0,
            output__every=20.0,
        )
        res = dgseg.run(case, write=False, quiet=True)
        semi, t = res.semi, res.semi.tables
        im = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)
        U0 = res.U.copy()
        lims = {
            kind: stage_limiter(kind, t, (semi.hx, semi.hz), venkat_K=5.0, inflow_means=im)
            for kind in ("venkat", "venkat_fused")
        }
        times = {kind: [] for kind in lims}
        times["rhs"] = []
        out = {}
        for kind, f in lims.items():  # warm-up, and the answers
            out[kind] = U0.copy()
            f(out[kind])
        for _ in range(repeats):
            for kind, f in lims.items():
                U = U0.copy()
                c0 = time.process_time()
                f(U)
                times[kind].append(time.process_time() - c0)
            c0 = time.process_time()
            semi.rhs(U0)
            times["rhs"].append(time.process_time() - c0)
        med = {k: statistics.median(v) for k, v in times.items()}
        # the elements the bounds step has to scale: after the smooth limiter, outside [0, 1]
        # at a check point
        smooth = U0.copy()
        venkat_limiter_2d(smooth, t, semi.hx, semi.hz, 5.0, im)
        vals = smooth @ t.Vc.T
        outside = (vals.min(axis=-1) < 0.0) | (vals.max(axis=-1) > 1.0)
        # the cheap bound of bounds_kernel: inside with its margin 1e-14 (what lets it skip)
        E = smooth.reshape(-1, t.nb)
        mm = E @ t.mean
        dev = (np.abs(E - mm[:, None] * t.one) * np.abs(t.Vc).max(axis=0)).sum(axis=1)
        cheap = (mm - dev > 1e-14) & (mm + dev < 1.0 - 1e-14)
        nblk = -(-cheap.size // 128)
        skipped = sum(bool(cheap[128 * b : 128 * (b + 1)].all()) for b in range(nblk))
        rows.append(
            {
                "p": p,
                "mesh": f"{2 * nz}x{nz}",
                "elements": 2 * nz * nz,
                "venkat_us": 1e6 * med["venkat"],
                "fused_us": 1e6 * med["venkat_fused"],
                "rhs_us": 1e6 * med["rhs"],
                "speedup": med["venkat"] / med["venkat_fused"],
                "max_difference": float(np.max(np.abs(out["venkat"] - out["venkat_fused"]))),
                "bit_identical": bool(np.array_equal(out["venkat"], out["venkat_fused"])),
                "outside_fraction": float(outside.mean()),
                "cheap_inside_fraction": float(cheap.mean()),
                "blocks_skipped": skipped,
                "blocks": nblk,
                "check_points": int(t.Vc.shape[0]),
            }
        )
    return rows


def measure_lean_rhs(repeats: int) -> list[dict]:
    """CPU seconds per p = 0 RHS with two face points (the default) and one
    (``dg.section_lean``), alternating, on the section at t = 1; and their largest difference."""
    import numpy as np

    import dgseg
    from dgseg.dg.section_lean import lean_section
    from dgseg.problems import section_case

    rows = []
    for nz in (80, 160):
        case = section_case(
            flow__alpha=0.5,
            mesh__nx=2 * nz,
            mesh__nz=nz,
            solver__order=0,
            time__end=1.0,
            time__steady_tol=0.0,
            output__every=20.0,
        )
        res = dgseg.run(case, write=False, quiet=True)
        semi, U = res.semi, res.U.copy()
        lean = lean_section(semi)
        (a, ra), (b, rb) = semi.rhs(U), lean.rhs(U)
        times = {"two": [], "one": []}
        for _ in range(repeats):
            for key, s in (("two", semi), ("one", lean)):
                c0 = time.process_time()
                s.rhs(U)
                times[key].append(time.process_time() - c0)
        two, one = (statistics.median(times[k]) for k in ("two", "one"))
        rows.append(
            {
                "mesh": f"{2 * nz}x{nz}",
                "two_points_us": 1e6 * two,
                "one_point_us": 1e6 * one,
                "speedup": two / one,
                "max_relative_difference": float(np.max(np.abs(a - b)) / np.max(np.abs(a))),
                "inflow_relative_difference": abs(ra - rb) / abs(ra),
            }
        )
    return rows


def crossings(rows: list[dict], target: float = 1e-2) -> list[dict]:
    """Per (p, limiter, integrator): the CPU time at which L1 crosses ``target``, log-log
    interpolated between the two bracketing meshes (as ``work_precision.py`` does), or None."""
    import math

    out = []
    keys = sorted({(r["p"], r["limiter"], r["integrator"]) for r in rows})
    for key in keys:
        rs = sorted(
            (r for r in rows if (r["p"], r["limiter"], r["integrator"]) == key),
            key=lambda r: r["nz"],
        )
        cpu = None
        for a, b in zip(rs, rs[1:], strict=False):
            if a["l1"] > target >= b["l1"]:
                s = math.log(b["cpu_median"] / a["cpu_median"]) / math.log(b["l1"] / a["l1"])
                cpu = a["cpu_median"] * (target / a["l1"]) ** s
                break
        if cpu is None and rs and rs[0]["l1"] <= target:
            cpu = rs[0]["cpu_median"]
        out.append({"p": key[0], "limiter": key[1], "integrator": key[2], "cpu": cpu})
    default = {c["p"]: c["cpu"] for c in out if (c["limiter"], c["integrator"]) == DEFAULT}
    for c in out:
        d = default.get(c["p"])
        c["speedup"] = d / c["cpu"] if (d and c["cpu"]) else None
    return out


LCOLS = [
    ("p", "p", "{}"),
    ("mesh", "mesh", ""),
    ("venkat_us", "venkat + bounds us", "{:.0f}"),
    ("fused_us", "venkat_fused us", "{:.0f}"),
    ("speedup", "speed-up", "{:.2f}x"),
    ("rhs_us", "RHS us", "{:.0f}"),
    ("max_difference", "max |difference|", "{:.1e}"),
    ("outside_fraction", "outside [0, 1]", "{:.2f}"),
    ("cheap_inside_fraction", "proven inside", "{:.2f}"),
    ("blocks_skipped", "blocks skipped", "{}"),
    ("blocks", "of", "{}"),
]


def summary(rows: list[dict]) -> dict:
    """Per (p, mesh): the default and the fastest configuration, CPU and L1 of both."""
    out = {}
    for r in rows:
        key = f"p{r['p']}/{r['mesh']}"
        best = out.get(key, {}).get("best")
        if best is None or r["cpu_median"] < best["cpu_median"]:
            out.setdefault(key, {})["best"] = r
        if (r["limiter"], r["integrator"]) == DEFAULT:
            out.setdefault(key, {})["default"] = r
    return {
        k: {
            "default_cpu": v["default"]["cpu_median"],
            "default_l1": v["default"]["l1"],
            "best": f"{v['best']['limiter']}/{v['best']['integrator']}",
            "best_cpu": v["best"]["cpu_median"],
            "best_l1": v["best"]["l1"],
            "speedup": v["default"]["cpu_median"] / v["best"]["cpu_median"],
        }
        for k, v in out.items()
    }


COLS = [
    ("p", "p", "{}"),
    ("mesh", "mesh", ""),
    ("limiter", "limiter", ""),
    ("integrator", "integrator", ""),
    ("cpu_median", "CPU s", "{:.3g}"),
    ("wall_median", "wall s", "{:.3g}"),
    ("steps", "steps", "{}"),
    ("rhs", "RHS", "{}"),
    ("rhs_ratio", "RHS / default", "{:.2f}"),
    ("cpu_per_rhs_dof", "CPU / RHS / DOF", "{:.2e}"),
    ("final_time", "t steady", "{:.2f}"),
    ("l1", "L1", "{:.3e}"),
    ("speedup", "speed-up", "{:.2f}x"),
]


XCOLS = [
    ("p", "p", "{}"),
    ("limiter", "limiter", ""),
    ("integrator", "integrator", ""),
    ("cpu", "CPU s at L1 = 1e-2", "{:.3g}"),
    ("speedup", "speed-up", "{:.2f}x"),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="20 x 10 only, one round")
    ap.add_argument("--outdir", default=None)
    ap.add_argument("--limiters", action="store_true", help="time the stage limiters alone")
    ap.add_argument("--report", action="store_true", help="summary from the JSON, no runs")
    ap.add_argument("--repeats", type=int, default=300)
    ap.add_argument(
        "--stepper", action="store_true", help="the Python loop against solver.stepper = compiled"
    )
    args = ap.parse_args()
    if args.stepper:
        rows = measure_stepper(STEPPER_PLAN, args.rounds)
        print(C.table(rows, SCOLS))
        xs = stepper_crossings(rows)
        print(C.table(xs, SXCOLS))
        data = {**C.record(), "rounds": args.rounds, "rows": rows, "crossings_1e-2": xs}
        print(f"wrote {C.write_json('section_speed_stepper', data, args.outdir, False)}")
        return
    if args.limiters:
        rows = measure_limiters(args.repeats)
        print(C.table(rows, LCOLS))
        lean = measure_lean_rhs(args.repeats)
        print(C.table(lean, [(k, k, "" if k == "mesh" else "{:.3g}") for k in lean[0]]))
        data = {**C.record(), "repeats": args.repeats, "rows": rows, "lean_p0_rhs": lean}
        print(f"wrote {C.write_json('section_speed_limiters', data, args.outdir, False)}")
        return
    if args.report:  # recompute the summary and the crossings from the JSON, no runs
        path = (C.RESULTS if args.outdir is None else C.pathlib.Path(args.outdir)) / (
            "section_speed.json"
        )
        data = json.loads(path.read_text())
        data["summary"] = summary(data["rows"])
        data["crossings_1e-2"] = crossings(data["rows"])
        path.write_text(json.dumps(data, indent=2) + "\n")
        print(C.table(data["crossings_1e-2"], XCOLS))
        print(f"updated {path}")
        return
    plan = QUICK_PLAN if args.quick else PLAN
    rows = measure(plan, 1 if args.quick else args.rounds)
    print(C.table(rows, COLS))
    data = {**C.record(), "rounds": args.rounds, "rows": rows, "summary": summary(rows)}
    data["crossings_1e-2"] = crossings(rows)
    print(C.table(data["crossings_1e-2"], XCOLS))
    path = C.write_json("section_speed", data, args.outdir, args.quick)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
