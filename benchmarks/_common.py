"""Helpers shared by the DG benchmarks: threads, timing by medians, machine record, output.

Import this module before numpy: it pins the BLAS thread pools to one thread (so that the numpy
reference backend is measured on one core, like the numba kernels with one thread) unless the
caller set them already.
"""

from __future__ import annotations

import json
import os
import pathlib
import resource
import statistics
import sys
import time
from collections.abc import Callable

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
# the benchmarks measure this checkout (its commit goes into the JSON), even where another copy
# of dgseg is installed
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402

MIN_REPEATS = 3
# when the benchmark started (this module is imported first): record() gives the run's wall time
_STARTED = time.perf_counter()


def set_threads(n: int) -> int:
    """Run the DG kernels on ``n`` threads (``dgseg.dg.kernels.set_threads``); the number set."""
    from dgseg.dg import kernels

    kernels.set_threads(n)
    return kernels.threads()


def median_times(
    f: Callable[..., object],
    setup: Callable[[], object] | None = None,
    min_repeats: int | None = None,
    max_repeats: int = 50,
    budget: float = 0.3,
) -> tuple[float, float]:
    """Median wall and CPU seconds of ``f(setup())`` (or ``f()``) over repeats in ``budget``.

    Medians, not means: the machine is shared and a slow outlier says nothing about the code.
    The CPU time (``time.process_time``, this process) is what a single-threaded call costs when
    other jobs take turns on the cores; the wall time is what the definition of PID asks for.
    ``min_repeats`` defaults to ``MIN_REPEATS`` (quick modes set it to 1).
    """
    if min_repeats is None:
        min_repeats = MIN_REPEATS
    walls: list[float] = []
    cpus: list[float] = []
    spent = 0.0
    while len(walls) < max_repeats and (len(walls) < min_repeats or spent < budget):
        arg = setup() if setup is not None else None
        c0 = time.process_time()
        t0 = time.perf_counter()
        f(arg) if setup is not None else f()
        dt = time.perf_counter() - t0
        cpus.append(time.process_time() - c0)
        walls.append(dt)
        spent += dt
    return statistics.median(walls), statistics.median(cpus)


def median_time(f, setup=None, min_repeats=None, max_repeats=50, budget=0.3) -> float:
    """Median wall seconds (see :func:`median_times`)."""
    return median_times(f, setup, min_repeats, max_repeats, budget)[0]


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MB.

    ``VmHWM`` of /proc/self/status where it exists: unlike ``ru_maxrss`` (which Linux keeps
    across ``execve``, so a child started by a big parent reports the parent's peak) it belongs
    to this process image only.
    """
    try:
        for line in pathlib.Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine(threads: int | None = None) -> dict:
    """``dgseg.io.outputs.machine_info()``, numba, the threads used and the load at the start."""
    from dgseg.io.outputs import machine_info

    info = machine_info()
    info.update(
        numba=numba.__version__,
        logical_cpus=os.cpu_count(),
        numba_threads_available=numba.config.NUMBA_NUM_THREADS,
        blas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
        load_average=list(os.getloadavg()),
        date_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    )
    if threads is not None:
        info["cores_used"] = threads
    return info


def record(argv: list[str] | None = None, threads: int | None = None) -> dict:
    """``{"provenance": ..., "machine": ...}`` to merge into a benchmark's JSON (every one does).

    What a results file needs to be checked against the code: commit, command, date, machine.

    ``commit`` is ``git rev-parse HEAD`` of this checkout; ``dirty`` says whether ``dgseg/`` or
    ``benchmarks/`` had uncommitted changes (then the numbers belong to no commit exactly);
    ``command`` is the command line that reruns the benchmark from the repository root (``argv``
    defaults to ``sys.argv[1:]``); ``wall_s`` the seconds since the benchmark started (since this
    module was imported); ``machine`` is :func:`machine`.
    """
    import shlex

    script = pathlib.Path(sys.argv[0]).resolve()
    try:
        script_s = str(script.relative_to(ROOT))
    except ValueError:
        script_s = sys.argv[0]
    args = sys.argv[1:] if argv is None else list(argv)
    commit, dirty = _git_state()
    return {
        "provenance": {
            "commit": commit,
            "dirty": dirty,
            "command": shlex.join(["python", script_s, *args]),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "wall_s": time.perf_counter() - _STARTED,
        },
        "machine": machine(threads),
    }


def _git_state() -> tuple[str | None, bool | None]:
    """(``git rev-parse HEAD``, uncommitted changes to dgseg/ or benchmarks/), None if unknown."""
    import subprocess

    def git(*a: str) -> str:
        return subprocess.run(
            ["git", "-C", str(ROOT), *a], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        rev = git("rev-parse", "HEAD")
        # tracked files only, and not the results files the benchmarks write themselves
        changed = git(
            "status",
            "--porcelain",
            "--untracked-files=no",
            "--",
            "dgseg",
            "benchmarks",
            ":!benchmarks/results",
        )
    except (OSError, subprocess.SubprocessError):
        return None, None
    return rev or None, bool(changed)


def write_json(
    name: str, data: dict, outdir: pathlib.Path | str | None, quick: bool
) -> pathlib.Path:
    """Write ``NAME.json`` (``NAME_quick.json`` in quick mode) and return its path."""
    out = pathlib.Path(outdir) if outdir is not None else RESULTS
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}{'_quick' if quick else ''}.json"
    path.write_text(json.dumps(data, indent=2, default=_default) + "\n")
    return path


def png_path(name: str, outdir: pathlib.Path | str | None, quick: bool) -> pathlib.Path:
    out = pathlib.Path(outdir) if outdir is not None else RESULTS
    out.mkdir(parents=True, exist_ok=True)
    return out / f"{name}{'_quick' if quick else ''}.png"


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    """Plain-text table: ``cols`` are (key, header, format) triples."""
    head = [h for _, h, _ in cols]
    body = []
    for r in rows:
        line = []
        for key, _, fmt in cols:
            v = r.get(key)
            line.append("-" if v is None else (fmt.format(v) if fmt else str(v)))
        body.append(line)
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)
    ]
    out = ["  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True))]
    out.append("  ".join("-" * w for w in widths))
    out += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(out)


def matplotlib_agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
