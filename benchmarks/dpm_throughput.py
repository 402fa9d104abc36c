"""Particle-steps per second of dgseg.dpm for the dense chute flow (paper box, 26 degrees).

    python benchmarks/dpm_throughput.py            # paper box 20 x 10 x 10, s = 1 and 1.4
    python benchmarks/dpm_throughput.py --scaling  # s = 1 on boxes of 2000, 8000, 32000 particles
    python benchmarks/dpm_throughput.py --no-sort  # as the first, particles never renumbered
    python benchmarks/dpm_throughput.py --quick    # small box, a few seconds (used by the tests)

For each row the chute is built (rough base, fill) and run until the flow has developed
(``--develop`` time units); then ``--reps`` rounds each time ``--steps`` steps on 1 thread and
on 2 threads (a team of threads, ``stepping.advance_team``), interleaved so that both see the
same machine. The table gives the median rate per thread count and the median over rounds of
the 2-thread / 1-thread ratio of one round (the host is shared: single runs vary by 1.5x).
Writes benchmarks/results/dpm_throughput{,_scaling,_nosort,_busy,_quick}.{json,png} (``--name`` sets
another stem, for a second run).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

import _common as C  # noqa: I001  (puts this checkout first on sys.path)
import numba
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent

from dgseg.dpm.chute import Mixture, build_chute, make_base  # noqa: E402
from dgseg.dpm.system import Contact  # noqa: E402


def cpu_model() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def label(mode) -> str:
    """Table label of a thread mode: 1, 2 (the team every slice), "2-auto" (the default)."""
    return {"1": "1 thread", "2": "2 thr team", "2-auto": "2 thr auto"}[str(mode)]


def measure(
    s: float, box, develop: float, steps: int, threads_list, seed: int = 1, reps: int = 1,
    sort: bool = True,
) -> dict:  # fmt: skip
    """Develop the flow, then ``reps`` interleaved rounds of ``steps`` timed steps per thread
    count; rates in flowing particles x steps / wall second."""
    L, W, H = box
    contact = Contact()
    base = make_base(L, W, seed, contact=contact)
    mix = Mixture.paper(s, 1.0, 0.5, L * W * H)
    sim = build_chute(mix, (L, W), 26.0, seed, contact=contact, base=base)
    sim.sort_by_cell = sort  # (the constructor's first list build has sorted them once)
    t0 = time.perf_counter()
    sim.advance(int(round(develop / sim.dt)))
    dev_wall = time.perf_counter() - t0
    row = {
        "size_ratio": s,
        "box": list(box),
        "sort_by_cell": sort,
        "n_flowing": sim.nflow,
        "n_base": sim.n - sim.nflow,
        "develop_time": develop,
        "develop_wall": dev_wall,
        "pairs_in_list": int(sim.nb_start[-1]),
        "mean_velocity_x": float(sim.v[: sim.nflow, 0].mean()),
        "steps_per_round": steps,
        "samples": {str(th): [] for th in threads_list},
    }
    rebuilds = {th: 0 for th in threads_list}
    choices: dict[str, object] = {}
    for _ in range(reps):
        for th in threads_list:
            # "2": the team of 2 threads every slice; "2-auto": the default, team or one
            # thread by measured rate (system.TeamChoice)
            sim.set_threads(int(str(th).split("-")[0]))
            # one TeamChoice per mode for the whole measurement, as in a run (set_threads
            # would start it afresh each round)
            sim.choice = choices.setdefault(str(th), sim.choice)
            sim.choice.forced = None if "auto" in str(th) else sim.threads > 1
            sim._rebuild()  # rebalance the force chunks for this thread count
            sim.advance(100)  # warm-up
            reb0, team0 = sim.rebuilds, sim.team_steps
            t0 = time.perf_counter()
            sim.advance(steps)
            wall = time.perf_counter() - t0
            row["samples"][str(th)].append(sim.nflow * steps / wall)
            row.setdefault(f"team_fraction_{th}", []).append((sim.team_steps - team0) / steps)
            rebuilds[th] += sim.rebuilds - reb0
    row["rates"] = {k: float(np.median(v)) for k, v in row["samples"].items()}
    for th in threads_list:
        row[f"rebuild_every_{th}"] = reps * steps / max(1, rebuilds[th])
    if len(threads_list) > 1:
        ratios = np.array(row["samples"][str(threads_list[-1])]) / np.array(row["samples"]["1"])
        row["speedup_rounds"] = ratios.tolist()
        row["speedup"] = float(np.median(ratios))
    row["team_aborts"] = sim.team_aborts
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small box, seconds (for the tests)")
    ap.add_argument("--develop", type=float, default=None, help="time units before timing")
    ap.add_argument("--steps", type=int, default=None, help="timed steps per thread count")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "results")
    ap.add_argument("--reps", type=int, default=None, help="interleaved rounds")
    ap.add_argument("--scaling", action="store_true", help="s = 1 on three box sizes")
    ap.add_argument("--no-sort", action="store_true", help="never renumber the particles")
    ap.add_argument(
        "--busy", action="store_true", help="paper box, s = 1, with a busy process beside it"
    )
    ap.add_argument(
        "--name", default=None, help="file stem in OUT (default dpm_throughput[_VARIANT])"
    )
    args = ap.parse_args(argv)
    if args.quick:
        boxes, develop, steps, ratios, reps = [(8.0, 4.0, 6.0)], 1.0, 2000, (1.0, 1.4), 1
    elif args.busy:
        boxes, develop, steps, ratios, reps = [(20.0, 10.0, 10.0)], 20.0, 20000, (1.0,), 5
    elif args.scaling:
        boxes = [(20.0, 10.0, 10.0), (40.0, 20.0, 10.0), (80.0, 40.0, 10.0)]
        develop, steps, ratios, reps = 5.0, 1000, (1.0,), 5
    else:
        boxes, develop, steps, ratios, reps = [(20.0, 10.0, 10.0)], 20.0, 2000, (1.0, 1.4), 15
    develop = args.develop if args.develop is not None else develop
    steps = args.steps if args.steps is not None else steps
    reps = args.reps if args.reps is not None else reps
    threads_list = [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]
    if args.busy and len(threads_list) > 1:
        threads_list = [1, 2, "2-auto"]
    sort = not args.no_sort
    busy = (
        subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
    )  # one job competing for a core, as on a shared machine
    try:
        rows = [
            measure(s, box, develop, steps, threads_list, reps=reps, sort=sort)
            for box in boxes
            for s in ratios
        ]
    finally:
        if busy is not None:
            busy.kill()
    print(
        f"dgseg.dpm throughput, chute at 26 deg after t = {develop:g}, {reps} rounds of "
        f"{steps} steps, particles {'renumbered in cell order' if sort else 'never renumbered'}"
        f"{', one busy process beside it' if args.busy else ''}"
        f"; CPU {cpu_model()}, load {os.getloadavg()[0]:.2f}"
    )
    print(
        f"{'box':>12} {'s':>5} {'flowing':>8} {'base':>6} "
        + " ".join(f"{label(th) + ' M ps/s':>18}" for th in threads_list)
        + "   speed-up (median of rounds)"
    )
    for r in rows:
        rates = [r["rates"][str(th)] / 1e6 for th in threads_list]
        sp = r.get("speedup", 1.0)
        box_s = "x".join(f"{v:g}" for v in r["box"])
        print(
            f"{box_s:>12} {r['size_ratio']:5.2f} {r['n_flowing']:8d} {r['n_base']:6d} "
            + " ".join(f"{x:18.2f}" for x in rates)
            + f"   {sp:8.2f}"
        )
    result = {
        "benchmark": "dgseg.dpm particle-steps per second (flowing particles x steps / wall)",
        "quick": args.quick,
        "busy_process_beside": args.busy,
        "rounds": reps,
        "rows": rows,
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
        },
        "numba_threading_layer": numba.threading_layer(),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
        **C.record(argv),
        "reference": "LAMMPS granular hooke + linear_history, same box: about 8.5-10 M "
        "particle-steps/s on one core (issue 6); not run here",
    }
    args.out.mkdir(parents=True, exist_ok=True)
    variant = next((k for k in ("quick", "busy", "scaling", "no_sort") if getattr(args, k)), None)
    stem = args.name or "dpm_throughput" + (f"_{variant.replace('_', '')}" if variant else "")
    (args.out / f"{stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4), constrained_layout=True)
    wbar = 0.8 / len(threads_list)
    for k, th in enumerate(threads_list):
        ax.bar(
            np.arange(len(rows)) + k * wbar,
            [r["rates"][str(th)] / 1e6 for r in rows],
            wbar,
            label=label(th),
        )
    ax.axhspan(8.5, 10.0, color="0.85", label="LAMMPS 1 core (issue 6)")
    labels = [f"s = {r['size_ratio']:g}\n{r['n_flowing']} particles" for r in rows]
    ax.set_xticks(np.arange(len(rows)) + 0.4 - wbar / 2, labels)
    ax.set_ylabel("M particle-steps / s (median)")
    ax.set_title("dgseg.dpm chute flow at 26 deg", fontsize=9)
    ax.legend(fontsize=7)
    fig.savefig(args.out / f"{stem}.png", dpi=130)
    print(f"wrote {args.out / (stem + '.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
