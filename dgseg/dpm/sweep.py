"""``kind = "sweep"``: D_com over a grid of (s, r) on dask.distributed, and figure 4.

Each grid point is one chute run (``run.simulate``) on a worker; the worker sends its files back
and the client stores them in ``outdir/NAME/`` as each point completes, so the sweep works on a
remote cluster too and an interrupted sweep loses only the points in flight. A rerun skips the
points whose JSON is there with the same per-run settings.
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
from . import output, plots
from .params import validate_sweep
from .run import FILES, simulate
from .system import BlowUp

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


def run_sweep_case(
    doc: dict, outdir, *, force: bool = False, quiet: bool = False, scheduler: str | None = None
) -> dict:
    """Run (or resume) a sweep; write ``outdir/NAME/`` (one run per point), ``outdir/NAME.json``
    and the figure-4 plot ``outdir/NAME.png``. Returns the summary JSON."""
    name, sw, d = validate_sweep(doc)
    outdir = pathlib.Path(outdir)
    pdir = outdir / name
    summary_path, png_path = outdir / f"{name}.json", outdir / f"{name}.png"
    s_vals, r_vals = sw["size_ratios"], sw["density_ratios"]
    points = [(s, r) for s in s_vals for r in r_vals]
    done: dict[tuple[float, float], dict] = {}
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
    for s, r in points:
        p = pdir / f"{point_name(s, r)}.json"
        if p.exists():
            res = json.loads(p.read_text())
            want = json.loads(
                json.dumps(output.jsonable({**d, "size_ratio": s, "density_ratio": r}))
            )
            if res.get("case", {}).get("dpm") != want:
                raise CaseError(
                    "output",
                    str(p),
                    "was computed with other [dpm] settings; use --force to discard it",
                )
            if not res.get("interrupted"):
                done[(s, r)] = res
    todo = [(s, r) for s, r in points if (s, r) not in done]
    pdir.mkdir(parents=True, exist_ok=True)
    if not quiet:
        print(
            f"{name}: {len(points)} points ({len(s_vals)} s x {len(r_vals)} r), "
            f"{len(done)} done, {len(todo)} to run",
            flush=True,
        )
    wall0 = time.perf_counter()
    interrupted: KeyboardInterrupt | None = None
    failed: dict[tuple[float, float], str] = {}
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
            for s, r in todo:
                dd = {**d, "size_ratio": s, "density_ratio": r}
                fut = client.submit(run_point, point_name(s, r), dd, pure=False)
                futures[fut] = (s, r)
            pending = as_completed(list(futures))
            while not pending.is_empty():
                # poll rather than block in dask, so that a stop swallowed there (or in a
                # callback) is raised again here within WAIT_POLL seconds
                interrupt.check()
                if not pending.has_ready():
                    time.sleep(WAIT_POLL)
                    continue
                fut = pending.next()
                s, r = futures[fut]
                try:
                    out = fut.result()
                except Exception as e:  # a failed point stays undone; a rerun retries it
                    failed[(s, r)] = f"{type(e).__name__}: {e}"
                    if not quiet:
                        print(f"  s = {s:g}, r = {r:g} FAILED: {failed[(s, r)]}", flush=True)
                    continue
                with interrupt.deferred():  # a point's files are stored whole or not at all
                    for ext, data in out["files"].items():
                        atomic_write_bytes(pdir / f"{point_name(s, r)}.{ext}", data)
                res = out["result"]
                done[(s, r)] = res
                write_summary(name, sw, d, done, summary_path, png_path, complete=False)
                if not quiet:
                    print(
                        f"  [{len(done)}/{len(points)}] s = {s:g}, r = {r:g}: D_com = "
                        f"{_fmt(res.get('D_com'), '+.4f')} ± {_fmt(res.get('D_com_error'), '.4f')}"
                        f"{'' if res.get('steady') else ' (not steady)'}"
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
            summary = write_summary(
                name, sw, d, done, summary_path, png_path, complete=len(done) == len(points)
            )
            summary["interrupted"] = interrupted is not None
            summary["status"] = (
                "interrupted"
                if interrupted is not None
                else "completed"
                if summary["complete"]
                else "failed"
            )
            summary["failed"] = {point_name(s, r): msg for (s, r), msg in failed.items()}
            summary["wall_time_this_run"] = time.perf_counter() - wall0
            output.write_json(summary_path, summary)
            client.close()
            if cluster is not None:
                cluster.close()
    if not quiet:
        f = summary["fit"]
        print(
            f"  fitted a = {_fmt(f['a'], '.3g')} ± {_fmt(f['a_error'], '.2g')} from "
            f"{f['n_points']} zero "
            f"crossings; wrote {summary_path} and {png_path}",
            flush=True,
        )
    if interrupted is not None:
        raise interrupted
    return summary


def write_summary(name, sw, d, done, summary_path, png_path, *, complete: bool) -> dict:
    s_vals, r_vals = sw["size_ratios"], sw["density_ratios"]
    D = np.full((len(s_vals), len(r_vals)), np.nan)
    E = np.full_like(D, np.nan)
    steady = np.zeros(D.shape, dtype=bool)
    for (s, r), res in done.items():
        i, j = s_vals.index(s), r_vals.index(r)
        if res.get("D_com") is not None and not res.get("blowup"):
            D[i, j] = res["D_com"]
            E[i, j] = res["D_com_error"] if res.get("D_com_error") is not None else np.nan
            steady[i, j] = bool(res.get("steady"))
    fit = fit_exponent(s_vals, r_vals, D, E)
    L, W, H = d["box"]
    plots.figure4(
        s_vals,
        r_vals,
        D,
        fit,
        png_path,
        title=f"{name}: box {L:g}x{W:g}x{H:g}, t = {d['end']:g}, "
        f"{int(np.isfinite(D).sum())}/{D.size} points",
    )
    summary = new_summary(
        {"name": name, "kind": "sweep", "sweep": sw, "dpm": d},
        name=name,
        kind="sweep",
        complete=complete,
        size_ratios=s_vals,
        density_ratios=r_vals,
        D_com=D.tolist(),
        D_com_error=E.tolist(),
        steady=steady.tolist(),
        fit=fit,
        points={
            point_name(s, r): {
                "D_com": res.get("D_com"),
                "D_com_error": res.get("D_com_error"),
                "steady": res.get("steady"),
                "blowup": res.get("blowup"),
                "wall_time": res.get("wall_time"),
                "particle_steps_per_second": res.get("particle_steps_per_second"),
            }
            for (s, r), res in sorted(done.items())
        },
    )
    output.write_json(summary_path, summary)
    return summary
