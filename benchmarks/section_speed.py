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

Writes benchmarks/results/section_speed.json.
"""

from __future__ import annotations

import argparse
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


def run_once(p: int, nz: int, limiter: str, integrator: str) -> dict:
    """One run to the steady state: CPU and wall seconds, steps, RHS, L1."""
    import dgseg
    from dgseg.problems import l1_error_section, section_case

    case = section_case(
        flow__alpha=0.5,
        mesh__nx=2 * nz,
        mesh__nz=nz,
        solver__order=p,
        solver__limiter=limiter,
        solver__integrator=integrator,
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
    }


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="20 x 10 only, one round")
    ap.add_argument("--outdir", default=None)
    args = ap.parse_args()
    plan = QUICK_PLAN if args.quick else PLAN
    rows = measure(plan, 1 if args.quick else args.rounds)
    print(C.table(rows, COLS))
    data = {**C.record(), "rounds": args.rounds, "rows": rows, "summary": summary(rows)}
    path = C.write_json("section_speed", data, args.outdir, args.quick)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
