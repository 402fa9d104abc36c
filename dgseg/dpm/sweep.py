"""``kind = "sweep"``: D_com over (s, r) points on dask.distributed, the fit of a, and figure 4.

The points are a grid of (s, r) or the bracket design ``r = s^e`` (``[sweep] design``); each
point is run with ``seeds`` seeds. Every run is one chute run (``run.simulate``) on a worker; the
worker sends its files back and the client stores them in ``outdir/NAME/`` as each run
completes, so the sweep works on a remote cluster too and an interrupted sweep loses only the
runs in flight. A rerun skips the runs whose JSON is there with the same per-run settings. The
steady test, the seed spread, the fit of ``a`` and ``a(t)`` are ``dgseg.dpm.linefit``'s.
"""

from __future__ import annotations

import json
import math
import pathlib
import shutil
import tempfile
import time
from typing import Any

import numpy as np

from .. import interrupt
from ..errors import CaseError
from ..io.outputs import new_summary, output_paths
from ..io.xdmf import atomic_write_bytes
from . import linefit, output, plots
from .params import DPM_KEYS, sweep_points, validate_sweep
from .run import FILES, simulate
from .system import BlowUp

# [dpm] keys added after sweeps were run: a stored run without them was computed at the default
KEYS_ADDED_LATER = ("base", "base_mass")

WAIT_POLL = 0.2  # seconds between looks at the sweep's futures


def _fmt(x, spec: str) -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


def point_name(s: float, r: float) -> str:
    return f"s{s:g}-r{r:g}"


def run_point(name: str, d: dict[str, Any]) -> dict[str, Any]:
    """Run one grid point in a scratch directory; return its JSON and the bytes of its files."""
    with tempfile.TemporaryDirectory(prefix="dgseg-sweep-") as tmp:
        paths = output_paths(name, pathlib.Path(tmp), FILES)
        try:
            result = simulate(name, d, paths, quiet=True)
        except BlowUp:
            result = json.loads(paths["json"].read_text())
        files = {ext: p.read_bytes() for ext, p in paths.items() if p.exists()}
    return {"result": result, "files": files}


def fit_exponent(s_vals, r_vals, dcom, derr=None, samples: int = 400, seed: int = 0):
    """Fit ``s^a = r`` to the zero-D_com contour.

    Zero crossings of D_com are located by linear interpolation (in ln r along each row of fixed
    s, in ln s along each column of fixed r); ``a`` minimises sum (ln r - a ln s)^2 over them.
    The uncertainty combines the residual standard error with the spread of ``a`` when D_com is
    perturbed by its standard errors (Monte Carlo).
    """
    ls, lr = np.log(np.asarray(s_vals, float)), np.log(np.asarray(r_vals, float))

    def crossings(D):
        pts = []
        for i in range(ls.size):
            for j in range(lr.size - 1):
                a, b = D[i, j], D[i, j + 1]
                if np.isfinite(a) and np.isfinite(b) and a * b < 0:
                    pts.append((lr[j] + (lr[j + 1] - lr[j]) * a / (a - b), ls[i]))
        for j in range(lr.size):
            for i in range(ls.size - 1):
                a, b = D[i, j], D[i + 1, j]
                if np.isfinite(a) and np.isfinite(b) and a * b < 0:
                    pts.append((lr[j], ls[i] + (ls[i + 1] - ls[i]) * a / (a - b)))
        return np.array(pts).reshape(-1, 2)

    def lsq(pts):
        x, y = pts[:, 1], pts[:, 0]
        sxx = float(np.sum(x * x))
        if sxx < 1e-12:
            return float("nan"), float("nan")
        a = float(np.sum(x * y) / sxx)
        n = pts.shape[0]
        se = math.sqrt(float(np.sum((y - a * x) ** 2)) / (n - 1) / sxx) if n > 1 else float("nan")
        return a, se

    dcom = np.asarray(dcom, float)
    pts = crossings(dcom)
    a, se = lsq(pts) if pts.size else (float("nan"), float("nan"))
    mc = float("nan")
    if derr is not None and np.isfinite(a):
        derr = np.where(np.isfinite(derr), derr, 0.0)
        rng = np.random.default_rng(seed)
        vals = []
        for _ in range(samples):
            p = crossings(dcom + derr * rng.normal(size=dcom.shape))
            if p.size:
                v, _ = lsq(p)
                if np.isfinite(v):
                    vals.append(v)
        if len(vals) > samples // 2:
            mc = float(np.std(vals))
    parts = [v for v in (se, mc) if np.isfinite(v)]
    err = math.sqrt(sum(v * v for v in parts)) if parts else float("nan")
    return {
        "a": a,
        "a_error": err,
        "a_residual_error": se,
        "a_mc_error": mc,
        "points": np.exp(pts).tolist(),
        "n_points": int(pts.shape[0]),
    }


def run_name(s: float, r: float, seed: int, seeds: int) -> str:
    """File stem of one run: ``point_name`` with one seed, ``...-seedK`` with several."""
    return point_name(s, r) if seeds == 1 else f"{point_name(s, r)}-seed{seed}"


def run_sweep_case(
    doc: dict, outdir, *, force: bool = False, quiet: bool = False, scheduler: str | None = None
) -> dict:
    """Run (or resume) a sweep; write ``outdir/NAME/`` (one run per point and seed),
    ``outdir/NAME.json`` and the figure-4 plot ``outdir/NAME.png``. Returns the summary JSON."""
    name, sw, d = validate_sweep(doc)
    if d["engine"] == "lammps":
        from . import lammps

        lammps.executable(d["mpi"])  # a missing LAMMPS is a CaseError before any point runs
    outdir = pathlib.Path(outdir)
    pdir = outdir / name
    summary_path, png_path = outdir / f"{name}.json", outdir / f"{name}.png"
    seeds = [d["seed"] + k for k in range(sw["seeds"])]
    points = sweep_points(sw)
    runs = [(s, r, k) for s, r in points for k in seeds]

    def stem(s, r, k):
        return run_name(s, r, k, sw["seeds"])

    done: dict[tuple[float, float, int], dict] = {}
    if not force and summary_path.exists():
        try:
            prev = json.loads(summary_path.read_text())
        except (OSError, ValueError):
            prev = {}
        if prev.get("complete"):
            raise CaseError(
                "output",
                str(summary_path),
                "exists already (sweep complete); use --force to run it again",
            )
    if force and pdir.exists():
        shutil.rmtree(pdir)
    for s, r, k in runs:
        p = pdir / f"{stem(s, r, k)}.json"
        if p.exists():
            res = json.loads(p.read_text())
            want = json.loads(
                json.dumps(output.jsonable({**d, "size_ratio": s, "density_ratio": r, "seed": k}))
            )
            stored = dict(res.get("case", {}).get("dpm") or {})
            for key in KEYS_ADDED_LATER:  # a run written before these keys existed had them
                stored.setdefault(key, DPM_KEYS[key].default)  # at their defaults
            if stored != want:
                raise CaseError(
                    "output",
                    str(p),
                    "was computed with other [dpm] settings; use --force to discard it",
                )
            if not res.get("interrupted"):
                done[(s, r, k)] = res
    todo = [key for key in runs if key not in done]
    pdir.mkdir(parents=True, exist_ok=True)
    if not quiet:
        shape = (
            f"{len(sw['size_ratios'])} s x {len(sw['density_ratios'])} r"
            if sw["design"] == "grid"
            else f"{len(sw['size_ratios'])} s x r = s^{sw['exponents']}"
        )
        print(
            f"{name}: {len(points)} points ({shape}) x {len(seeds)} seed(s) = {len(runs)} runs, "
            f"{len(done)} done, {len(todo)} to run",
            flush=True,
        )
    wall0 = time.perf_counter()
    interrupted: KeyboardInterrupt | None = None
    failed: dict[tuple[float, float, int], str] = {}
    cache: dict = {}
    summary: dict = {}

    def final(stop: KeyboardInterrupt | None) -> dict:
        """The summary of what is done (written at the end, also after a stop)."""
        return _final_summary(
            name, sw, d, done, pdir, summary_path, png_path, runs, failed, stop, wall0, cache, stem
        )

    if todo:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=min(sw["workers"], len(todo)),
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
            )
            client = Client(cluster)
        futures = {}
        try:
            for s, r, k in todo:
                dd = {**d, "size_ratio": s, "density_ratio": r, "seed": k}
                fut = client.submit(run_point, stem(s, r, k), dd, pure=False)
                futures[fut] = (s, r, k)
            pending = as_completed(list(futures))
            while not pending.is_empty():
                # poll rather than block in dask, so that a stop swallowed there (or in a
                # callback) is raised again here within WAIT_POLL seconds
                interrupt.check()
                if not pending.has_ready():
                    time.sleep(WAIT_POLL)
                    continue
                fut = pending.next()
                s, r, k = futures[fut]
                try:
                    out = fut.result()
                except Exception as e:  # a failed run stays undone; a rerun retries it
                    failed[(s, r, k)] = f"{type(e).__name__}: {e}"
                    if not quiet:
                        print(f"  {stem(s, r, k)} FAILED: {failed[(s, r, k)]}", flush=True)
                    continue
                with interrupt.deferred():  # a run's files are stored whole or not at all
                    for ext, data in out["files"].items():
                        atomic_write_bytes(pdir / f"{stem(s, r, k)}.{ext}", data)
                res = out["result"]
                done[(s, r, k)] = res
                write_summary(
                    name, sw, d, done, pdir, summary_path, png_path, complete=False, cache=cache
                )
                if not quiet:
                    print(
                        f"  [{len(done)}/{len(runs)}] s = {s:g}, r = {r:g}, seed {k}: D_com = "
                        f"{_fmt(res.get('D_com'), '+.4f')} ± {_fmt(res.get('D_com_error'), '.4f')}"
                        f"{' BLOW-UP' if res.get('blowup') else ''}; "
                        f"{_fmt(res.get('wall_time'), '.0f')} s; "
                        f"total {time.perf_counter() - wall0:.0f} s",
                        flush=True,
                    )
        except KeyboardInterrupt as e:
            interrupted = e
            for fut in futures:
                fut.cancel()
        finally:
            # the final summary first: closing a cluster can take longer than the grace a
            # stopped run gets before the watchdog ends it (dgseg.interrupt)
            summary = final(interrupted)
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        summary = final(None)
    if not quiet:
        f = summary["fit"]
        print(
            f"  fitted a = {_fmt(f['a'], '.3g')} ± {_fmt(f['a_error'], '.2g')} from "
            f"{f['n_points']} zero crossings (steady points, seed spread); a(t): "
            + ", ".join(f"{_fmt(x['a'], '.3g')} (t = {x['t_end']:g})" for x in summary["a_of_t"])
            + f"; wrote {summary_path} and {png_path}",
            flush=True,
        )
    if interrupted is not None:
        raise interrupted
    return summary


def _final_summary(
    name, sw, d, done, pdir, summary_path, png_path, runs, failed, interrupted, wall0, cache, stem
) -> dict:
    summary = write_summary(
        name,
        sw,
        d,
        done,
        pdir,
        summary_path,
        png_path,
        complete=len(done) == len(runs),
        cache=cache,
    )
    summary["interrupted"] = interrupted is not None
    summary["status"] = (
        "interrupted"
        if interrupted is not None
        else "completed"
        if summary["complete"]
        else "failed"
    )
    # failures by point (the first seed's message), as the one-seed sweep always named them
    summary["failed"] = {}
    for (s, r, k), msg in failed.items():
        summary["failed"].setdefault(point_name(s, r), msg)
        if sw["seeds"] > 1:
            summary["failed"][stem(s, r, k)] = msg
    summary["wall_time_this_run"] = time.perf_counter() - wall0
    output.write_json(summary_path, summary)
    return summary


def _series(pdir: pathlib.Path, stem: str, cache: dict):
    """(time, D_com) of a stored run, read once."""
    if stem not in cache:
        try:
            ser = output.read_series(pdir / f"{stem}.h5")
            cache[stem] = (np.asarray(ser["time"]), np.asarray(ser["D_com"]))
        except (OSError, KeyError):
            return None
    return cache[stem]


def write_summary(
    name, sw, d, done, pdir, summary_path, png_path, *, complete: bool, cache: dict | None = None
) -> dict:
    """Analyse the finished runs (``dgseg.dpm.linefit``) and write the summary and figure 4."""
    cache = {} if cache is None else cache
    points = sweep_points(sw)
    seeds = [d["seed"] + k for k in range(sw["seeds"])]
    series: dict[tuple[float, float], list] = {}
    for s, r in points:
        got = []
        for k in seeds:
            res = done.get((s, r, k))
            if res is None or res.get("blowup"):
                continue
            ser = _series(pdir, run_name(s, r, k, sw["seeds"]), cache)
            if ser is not None:
                got.append(ser)
        if got:
            series[(s, r)] = got
    opts = {"window": sw["window"], "rel": sw["steady_rel"], "z": sw["steady_z"]}
    pts, fit = linefit.analyse(series, t_end=None, **opts)
    a_t = linefit.a_of_t(series, sw["a_times"], **opts)
    by_point = {(p["s"], p["r"]): p for p in pts}
    extra: dict[str, Any] = {}
    contour = None
    if sw["design"] == "grid":
        s_vals, r_vals = sw["size_ratios"], sw["density_ratios"]
        D = np.full((len(s_vals), len(r_vals)), np.nan)
        E = np.full_like(D, np.nan)
        steady = np.zeros(D.shape, dtype=bool)
        for i, s in enumerate(s_vals):
            for j, r in enumerate(r_vals):
                p = by_point.get((s, r))
                if p is not None:
                    D[i, j], E[i, j], steady[i, j] = p["D_com"], p["D_com_error"], p["steady"]
        contour = fit_exponent(s_vals, r_vals, D, E)
        extra = {
            "size_ratios": s_vals,
            "density_ratios": r_vals,
            "D_com": D.tolist(),
            "D_com_error": E.tolist(),
            "steady": steady.tolist(),
            "fit_contour": contour,
        }
    L, W, H = d["box"]
    nrun = sum(1 for res in done.values() if not res.get("blowup"))
    plots.figure4(
        pts,
        fit,
        a_t,
        png_path,
        title=f"{name}: box {L:g}x{W:g}x{H:g}, t = {d['end']:g}, window {sw['window']:g}, "
        f"{len(series)}/{len(points)} points, {nrun} runs",
        grid=(sw["size_ratios"], sw["density_ratios"], np.array(extra["D_com"]))
        if contour is not None
        else None,
    )
    point_out = {}
    for s, r in points:
        p = by_point.get((s, r))
        runs_here = {}
        for k in seeds:
            res = done.get((s, r, k))
            if res is not None:
                runs_here[str(k)] = {
                    "D_com": res.get("D_com"),
                    "D_com_error": res.get("D_com_error"),
                    "steady": res.get("steady"),
                    "blowup": res.get("blowup"),
                    "wall_time": res.get("wall_time"),
                    "particle_steps_per_second": res.get("particle_steps_per_second"),
                }
        if not runs_here:
            continue
        entry = {"s": s, "r": r, "runs": runs_here}
        if p is not None:
            entry.update({k: v for k, v in p.items() if k not in ("s", "r")})
            first = runs_here.get(str(d["seed"]), next(iter(runs_here.values())))
            entry["wall_time"] = first.get("wall_time")
            entry["particle_steps_per_second"] = first.get("particle_steps_per_second")
            entry["blowup"] = None
        else:
            entry.update({"D_com": None, "D_com_error": None, "steady": False, "blowup": True})
        point_out[point_name(s, r)] = entry
    summary = new_summary(
        {"name": name, "kind": "sweep", "sweep": sw, "dpm": d},
        name=name,
        kind="sweep",
        complete=complete,
        design=sw["design"],
        seeds=seeds,
        window=sw["window"],
        steady_test={
            "rule": "|drift| <= max(steady_rel |D_com|, steady_z drift_error) over the window",
            "steady_rel": sw["steady_rel"],
            "steady_z": sw["steady_z"],
        },
        fit=fit,
        a_of_t=a_t,
        points=point_out,
        **extra,
    )
    output.write_json(summary_path, summary)
    return summary
