"""Particle-steps per second of dgseg.dpm for the dense chute flow (paper box, 26 degrees).

    python benchmarks/dpm_throughput.py            # paper box 20 x 10 x 10, s = 1 and 1.4
    python benchmarks/dpm_throughput.py --quick    # small box, a few seconds (used by the tests)

For each size ratio the chute is built (rough base, fill), run until the flow has developed
(``--develop`` time units), then timed for ``--steps`` steps on 1 thread and on 2 threads (numba
``prange`` over force chunks). Writes benchmarks/results/dpm_throughput{,_quick}.{json,png}.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import time

import numba
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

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


def measure(s: float, box, develop: float, steps: int, threads_list, seed: int = 1) -> dict:
    L, W, H = box
    contact = Contact()
    base = make_base(L, W, seed, contact=contact)
    mix = Mixture.paper(s, 1.0, 0.5, L * W * H)
    sim = build_chute(mix, (L, W), 26.0, seed, contact=contact, base=base)
    t0 = time.perf_counter()
    sim.advance(int(round(develop / sim.dt)))
    dev_wall = time.perf_counter() - t0
    row = {
        "size_ratio": s,
        "box": list(box),
        "n_flowing": sim.nflow,
        "n_base": sim.n - sim.nflow,
        "develop_time": develop,
        "develop_wall": dev_wall,
        "pairs_in_list": int(sim.nb_start[-1]),
        "mean_velocity_x": float(sim.v[: sim.nflow, 0].mean()),
        "rates": {},
    }
    for th in threads_list:
        sim.set_threads(th)
        sim._rebuild()  # rebalance the force chunks for this thread count
        sim.advance(200)  # warm-up
        reb0 = sim.rebuilds
        t0 = time.perf_counter()
        sim.advance(steps)
        wall = time.perf_counter() - t0
        row["rates"][str(th)] = sim.nflow * steps / wall
        row[f"rebuild_every_{th}"] = steps / max(1, sim.rebuilds - reb0)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small box, seconds (for the tests)")
    ap.add_argument("--develop", type=float, default=None, help="time units before timing")
    ap.add_argument("--steps", type=int, default=None, help="timed steps per thread count")
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "results")
    args = ap.parse_args(argv)
    if args.quick:
        box, develop, steps, ratios = (8.0, 4.0, 6.0), 1.0, 2000, (1.0, 1.4)
    else:
        box, develop, steps, ratios = (20.0, 10.0, 10.0), 20.0, 20000, (1.0, 1.4)
    develop = args.develop if args.develop is not None else develop
    steps = args.steps if args.steps is not None else steps
    threads_list = [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]
    rows = [measure(s, box, develop, steps, threads_list) for s in ratios]
    print(
        f"dgseg.dpm throughput, chute {box[0]:g} x {box[1]:g} x {box[2]:g} at 26 deg, "
        f"after t = {develop:g}; CPU {cpu_model()}, load {os.getloadavg()[0]:.2f}"
    )
    print(
        f"{'s':>5} {'flowing':>8} {'base':>6} "
        + " ".join(f"{th:>2} thr M ps/s" for th in threads_list)
        + "   speed-up"
    )
    for r in rows:
        rates = [r["rates"][str(th)] / 1e6 for th in threads_list]
        sp = rates[-1] / rates[0] if len(rates) > 1 else 1.0
        print(
            f"{r['size_ratio']:5.2f} {r['n_flowing']:8d} {r['n_base']:6d} "
            + " ".join(f"{x:14.2f}" for x in rates)
            + f"   {sp:8.2f}"
        )
    result = {
        "benchmark": "dgseg.dpm particle-steps per second (flowing particles x steps / wall)",
        "quick": args.quick,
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
        "reference": "LAMMPS granular hooke + linear_history, same box: about 8.5-10 M "
        "particle-steps/s on one core (issue 6); not run here",
    }
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "dpm_throughput_quick" if args.quick else "dpm_throughput"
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
            label=f"{th} thread{'s' if th > 1 else ''}",
        )
    ax.axhspan(8.5, 10.0, color="0.85", label="LAMMPS 1 core (issue 6)")
    ax.set_xticks(np.arange(len(rows)) + 0.4 - wbar / 2, [f"s = {r['size_ratio']:g}" for r in rows])
    ax.set_ylabel("M particle-steps / s")
    ax.set_title(f"dgseg.dpm chute {box[0]:g}x{box[1]:g}x{box[2]:g}", fontsize=9)
    ax.legend(fontsize=7)
    fig.savefig(args.out / f"{stem}.png", dpi=130)
    print(f"wrote {args.out / (stem + '.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
