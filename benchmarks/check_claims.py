"""Every number the README and docs/ quote, checked against the results file behind it.

    python benchmarks/check_claims.py            # exit 1 and one line per claim that fails
    python benchmarks/check_claims.py --tables   # print the tables the docs quote, from the JSON

A claim is a piece of text as it is printed in a document, with ``{}`` where each number goes,
and for each number the results file in ``benchmarks/results/``, the place in its JSON and the
format. The claim holds when the text, with the numbers formatted from the JSON, appears in the
document (runs of white space count as one space, so line breaks do not matter). Whole table
rows are claims too (``TABLES``): the row is rebuilt from the JSON and must appear as printed.
Every timing in the README outside its Layout section (a number followed by s, ms, min, ...)
must lie inside a claim that holds, so a new timing cannot be added without a results file.

JSON paths: keys separated by dots, ``[3]`` an index, ``[key=value,key2=value2]`` the first
element of a list whose keys print as those values; or a function of the loaded JSON for
derived numbers (a range over rows, a sum).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


@dataclass(frozen=True)
class Value:
    """One number of a claim: ``fmt.format(value at path in results)`` (or ``fmt(value)``).

    ``results`` is a file name in ``benchmarks/results/``, or ``git:COMMIT:PATH`` for a results
    file as it was at an earlier commit (a measurement the docs quote as history), or a tuple of
    them; then ``path`` is a function of the list of their JSON.
    """

    results: str | tuple[str, ...]
    path: str | Callable[[dict], object]
    fmt: str | Callable[[object], str]


@dataclass(frozen=True)
class Claim:
    """``text`` with ``{}`` per value; ``quoted``: someone else's figure, no results file."""

    doc: str
    text: str
    values: tuple[Value, ...] = ()
    quoted: bool = False


def C(doc: str, text: str, *values: Value) -> Claim:
    return Claim(doc, text, values)


def Q(doc: str, text: str) -> Claim:
    """A figure quoted from elsewhere (a reference code, the issue): it must be printed as such."""
    return Claim(doc, text, (), quoted=True)


def V(
    results: str | tuple[str, ...], path: str | Callable[[dict], object], fmt: str | Callable
) -> Value:
    return Value(results, path, fmt)


def e1(x: float) -> str:
    """``4.6e-8`` (one decimal, no zero-padded exponent), as the README prints it."""
    m, e = f"{x:.1e}".split("e")
    return f"{m}e{int(e)}"


def e0(x: float) -> str:
    """``5e-8``."""
    m, e = f"{x:.0e}".split("e")
    return f"{m}e{int(e)}"


_TOKEN = re.compile(r"([^.\[\]]+)|\[([^\]]+)\]")


def lookup(data: object, path: str | Callable[[dict], object]) -> object:
    """The value at ``path`` (see the module docstring) in ``data``."""
    if callable(path):
        return path(data)
    for key, sel in _TOKEN.findall(path):
        if key:
            data = data[key]
        elif "=" in sel:
            want = dict(kv.split("=", 1) for kv in sel.split(","))
            data = next(e for e in data if all(str(e.get(k)) == v for k, v in want.items()))
        else:
            data = data[int(sel)]
    return data


# ---- derived numbers -----------------------------------------------------------------------


def tta(label: str, key: str) -> Callable[[dict], object]:
    """A row of time_to_answer.json by its label."""
    return lambda d: next(r for r in d["rows"] if r["label"] == label)[key]


def pid_range(lo: bool, dofs=(1e4, 1e5)) -> Callable[[dict], float]:
    """Min (max) wall PID of the numba RHS on one thread, p = 1..3, both scenes, at ``dofs``."""

    def f(d: dict) -> float:
        vals = [
            r["pid"]
            for r in d["rows"]
            if r["backend"] == "numba"
            and r["threads"] == 1
            and r["p"] >= 1
            and any(abs(r["ndofs"] / n - 1) < 0.1 for n in dofs)
        ]
        return min(vals) if lo else max(vals)

    return f


def rss(lo: bool) -> Callable[[dict], float]:
    return lambda d: (min if lo else max)(r["peak_rss_mb"] for r in d["peak_rss"])


def dpm_rate(s: float, th: str, box: float = 20.0) -> Callable[[dict], float]:
    """Median M particle-steps/s of the row with size ratio s (box length ``box``)."""
    return lambda d: (
        next(r for r in d["rows"] if r["size_ratio"] == s and r["box"][0] == box)["rates"][th] / 1e6
    )


def dpm_speedup(s: float, box: float = 20.0) -> Callable[[dict], float]:
    return lambda d: next(r for r in d["rows"] if r["size_ratio"] == s and r["box"][0] == box)[
        "speedup"
    ]


def pid_range_text(d: dict) -> str:
    """``0.7-1.9e-8``: both ends in the upper end's power of ten."""
    dofs = (1e4, 1e5, 1e6)
    lo, hi = pid_range(True, dofs)(d), pid_range(False, dofs)(d)
    e = int(f"{hi:.1e}".split("e")[1])
    return f"{lo / 10**e:.1f}-{hi / 10**e:.1f}e{e}"


def min_of(f: Callable[[dict], float]) -> Callable[[list[dict]], float]:
    """The smallest ``f`` over several results files (``Value.results`` a tuple)."""
    return lambda ds: min(f(d) for d in ds)


def max_of(f: Callable[[dict], float]) -> Callable[[list[dict]], float]:
    return lambda ds: max(f(d) for d in ds)


def _parts(d: dict, p_min: int = 0) -> list[tuple[dict, dict]]:
    """(numba, numpy) rows at about 1e5 DOFs, one thread, every scene and order >= p_min."""
    out = []
    for scene in ("z", "xz"):
        for p in range(p_min, 4):
            out.append((_thr_row(d, scene, p, 1e5, "numba"), _thr_row(d, scene, p, 1e5, "numpy")))
    return out


def step_speedups(d: dict) -> list[float]:
    return [q["pid_step_cpu"] / r["pid_step_cpu"] for r, q in _parts(d)]


def venkat_speedups(d: dict) -> list[float]:
    return [q["pid_venkat_cpu"] / r["pid_venkat_cpu"] for r, q in _parts(d, 1)]


def stability_total_wall(d: dict) -> float:
    return sum(r["wall"] for r in d["rows"])


def stability_stopped(d: dict) -> int:
    return sum(r["outcome"] == "stopped" for r in d["rows"])


def max_section_psi_error(d: dict) -> float:
    return max(r[f"psi{i}_error_h"] for r in d["section"] for i in (1, 2, 3))


def max_section_xs_error(d: dict) -> float:
    return max(r["x_s_error_hx"] for r in d["section"])


def max_column_shock_error(d: dict) -> float:
    return max(r["max_shock_error_h"] for r in d["column_shocks"])


def smooth_last_order(p: int) -> Callable[[dict], float]:
    return lambda d: next(r for r in d["smooth"] if r["p"] == p)["orders"][-1]


# ---- tables --------------------------------------------------------------------------------


def stability_table(d: dict) -> list[str]:
    """README's stability table: one row per scene, flux, order and CFL class."""

    def group(r: dict) -> tuple:
        c = r["case"]
        flow = c["flow"]
        flux = "S=0" if "S0" in flow else ("bagnold" if flow.get("shear_rate") else "const")
        return (c["scene"], flux, c["solver"]["order"], c["solver"]["cfl"] > 1)

    groups: dict[tuple, list[dict]] = {}
    for r in d["rows"]:
        groups.setdefault(group(r), []).append(r)
    rows = []
    for key in sorted(groups, key=lambda k: (k[0], k[1], k[2], k[3])):
        g = groups[key]
        scene, flux, p, above = key
        rows.append(
            f"| {scene} | {flux} | {p} | {'above' if above else '<=1'} | {len(g)} "
            f"| {sum(r['ok'] for r in g)} | {sum(r['outcome'] == 'stopped' for r in g)} "
            f"| {max(r.get('mass_balance', 0.0) for r in g):.1e} "
            f"| {max(r.get('l1_error', 0.0) / r.get('l1_bound', 1.0) for r in g):.2f} |"
        )
    return rows


def time_to_answer_table(d: dict) -> list[str]:
    """docs/performance.md's time-to-answer table."""
    names = {
        "numpy": "numpy backend",
        "numba": "numba kernels",
        "tvb/numpy": "numpy backend",
        "tvb/numba": "numba kernels",
        "steady-mode/numpy": "steady mode (x-marching), numpy",
        "steady-mode/numba": "steady mode (x-marching), numba limiters",
    }
    out = []
    for r in d["rows"]:
        steady = r["mode"] == "steady"
        rhs = f"{r['rhs_evaluations']} (x-step RHS)" if steady else f"{r['rhs_evaluations']}"
        t = "-" if steady else f"{r['final_time']:.2f}"
        out.append(
            f"| {names.get(r['label'], r['label'])} | {r['limiter']} "
            f"| {r['cpu_with_setup']:.1f} ({r['wall']:.1f}) | {rhs} | {r['steps']} | {t} "
            f"| {r['l1_error']:.2e} | {r['cpu_speedup_vs_numpy']:.1f}x |"
        )
    return out


def throughput_table(d: dict) -> list[str]:
    """docs/performance.md's PID table: wall (CPU) per scene and order, numba, one thread."""
    out = []
    for scene in ("z", "xz"):
        for p in range(4):
            cells = []
            for n in (1e3, 1e4, 1e5, 1e6):
                r = next(
                    r
                    for r in d["rows"]
                    if r["scene"] == scene
                    and r["p"] == p
                    and r["backend"] == "numba"
                    and r["threads"] == 1
                    and abs(r["ndofs"] / n - 1) < 0.1
                )
                cells.append(f"{r['pid']:.1e} ({r['pid_cpu']:.1e})")
            ref = [
                r
                for r in d["rows"]
                if r["scene"] == scene
                and r["p"] == p
                and r["backend"] == "numpy"
                and abs(r["ndofs"] / 1e5 - 1) < 0.1
            ]
            cells.append(f"{ref[0]['pid']:.1e} ({ref[0]['pid_cpu']:.1e})" if ref else "-")
            out.append(f"| {scene} | {p} | " + " | ".join(cells) + " |")
    return out


def _thr_row(d: dict, scene: str, p: int, n: float, backend: str, threads: int = 1) -> dict | None:
    return next(
        (
            r
            for r in d["rows"]
            if r["scene"] == scene
            and r["p"] == p
            and r["backend"] == backend
            and r["threads"] == threads
            and abs(r["ndofs"] / n - 1) < 0.1
        ),
        None,
    )


def parts_table(d: dict) -> list[str]:
    """docs/performance.md's time per part at about 1e5 DOFs, CPU s per DOF per call."""
    out = []
    for scene in ("z", "xz"):
        for p in range(4):
            r, q = _thr_row(d, scene, p, 1e5, "numba"), _thr_row(d, scene, p, 1e5, "numpy")
            venkat = (
                f"{r['pid_venkat_cpu']:.1e} ({q['pid_venkat_cpu']:.1e})"
                if "pid_venkat_cpu" in r
                else "-"
            )
            out.append(
                f"| {scene} | {p} | {r['ndofs']} | {r['pid_volume_cpu']:.1e} "
                f"| {r['pid_faces_cpu']:.1e} | {r['pid_cpu']:.1e} "
                f"| {r['pid_limiter_cpu']:.1e} ({q['pid_limiter_cpu']:.1e}) | {venkat} "
                f"| {r['pid_stage_cpu']:.1e} | {r['pid_step_cpu']:.1e} | {q['pid_step_cpu']:.1e} "
                f"| {q['pid_step_cpu'] / r['pid_step_cpu']:.1f}x |"
            )
    return out


def threads_table(d: dict) -> list[str]:
    """docs/performance.md's PID of the RHS, wall, one thread / two threads."""
    out = []
    for scene in ("z", "xz"):
        for p in range(4):
            cells = [
                f"{_thr_row(d, scene, p, n, 'numba', 1)['pid']:.1e} / "
                f"{_thr_row(d, scene, p, n, 'numba', 2)['pid']:.1e}"
                for n in (1e4, 1e5, 1e6)
            ]
            out.append(f"| {scene} | {p} | " + " | ".join(cells) + " |")
    return out


def orders_table(d: dict) -> list[str]:
    """docs/performance.md's observed orders: min .. max over successive meshes (fitted)."""
    out = []
    for prob in ("smooth", "shocks", "graded", "xz"):
        res = d["results"][prob]
        nz = [run["nz"] for runs in res["runs"].values() for run in runs]
        cells = []
        for p in ("0", "1", "2", "3"):
            o = [x for x in res["observed_orders"][p] if x is not None]
            cells.append(f"{min(o):.2f} .. {max(o):.2f} ({res['fitted_orders'][p]:.2f})")
        out.append(f"| {prob}, nz {min(nz)}..{max(nz)} | " + " | ".join(cells) + " |")
    return out


def _wall(x: float) -> str:
    return f"{x * 1e3:.2g} ms" if x < 0.1 else f"{x:.2g} s"


def cheapest_table(d: dict) -> list[str]:
    """docs/performance.md's cheapest measured dgseg (p, h) per error level (CPU time)."""
    out = []
    for prob in ("smooth", "shocks", "graded", "xz"):
        cells = []
        for lvl in ("1e-02", "1e-03", "1e-04"):
            c = d["results"][prob]["cheapest"][lvl]
            mesh = (
                "" if c is None else (f"{c['nx']} x {c['nz']}" if "nx" in c else f"nz = {c['nz']}")
            )
            cells.append(
                "not reached"
                if c is None
                else f"p = {c['p']}, {mesh} ({e1(c['error'])}, {_wall(c['cpu'])})"
            )
        out.append(f"| {prob} | " + " | ".join(cells) + " |")
    return out


def crossover_table(d: dict) -> list[str]:
    """docs/performance.md's crossovers: per problem, measure and curve, the first mesh at or
    below each target with its CPU time (the log-log interpolated CPU time to the target; the
    wall time)."""
    out = []
    for prob, res in d["results"].items():
        for measure in ("pointwise", "means"):
            for label, cx in res["crossovers"][measure].items():
                cells = []
                for c in cx.values():
                    cells.append(
                        "not reached"
                        if c is None
                        else f"{c['mesh']}: {e1(c['error'])}, {_wall(c['cpu'])} "
                        f"(~{_wall(c['cpu_interpolated'])}; wall {_wall(c['wall'])})"
                    )
                out.append(f"| {prob} | {measure} | {label} | " + " | ".join(cells) + " |")
    return out


def wp_time_table(d: dict) -> list[str]:
    """docs/performance.md's time to each target per curve (graded column and section,
    pointwise measure): the interpolated CPU time, and in brackets the peer's over it."""
    out = []
    for prob in ("graded", "xz"):
        res = d["results"][prob]
        ratios = res["peer_over_curve"]["pointwise"]
        for label, cx in res["crossovers"]["pointwise"].items():
            cells = []
            for t, c in cx.items():
                r = ratios.get(label, {}).get(t)
                cells.append(
                    "not reached"
                    if c is None
                    else _wall(c["cpu_interpolated"]) + ("" if r is None else f" ({r:.2f})")
                )
            out.append(f"| {prob} | {label} | " + " | ".join(cells) + " |")
    return out


def wp_best_table(d: dict) -> list[str]:
    """docs/performance.md's fastest dgseg curve per problem, route and target against the
    peer (pointwise measure, interpolated CPU times)."""
    out = []
    for prob, res in d["results"].items():
        for route, best in res["best"]["pointwise"].items():
            peer = res["crossovers"]["pointwise"].get("peer", {})
            for t, b in best.items():
                if b is None:
                    p = peer.get(t)
                    peer_s = "not reached" if p is None else _wall(p["cpu_interpolated"])
                    out.append(f"| {prob} | {route} | {t} | not reached | - | {peer_s} | - |")
                    continue
                ps = b["peer_cpu_interpolated"]
                r = b["peer_over_dgseg"]
                out.append(
                    f"| {prob} | {route} | {t} | {b['curve']} ({b['mesh']}) "
                    f"| {_wall(b['cpu_interpolated'])} "
                    f"| {'not reached' if ps is None else _wall(ps)} "
                    f"| {'-' if r is None else f'{r:.2f}'} |"
                )
    return out


def routes_table(d: dict) -> list[str]:
    """docs/steady.md's table of the two routes to a steady state."""
    out = []
    for name, label in (
        ("fig2a-homogeneous-simple-shear", "2(a)"),
        ("fig2e-homogeneous-bagnold", "2(e)"),
    ):
        e = d[name]
        t = e["transient"]
        g, m, u = e["steady_graded"], e["steady_mapped"], e["steady_uniform"]
        dg, dm, du = (r["l1_difference_to_transient"] for r in (g, m, u))
        out.append(
            f"| {label} | {t['wall_time']:.1f} s, {t['steps']}, t = {t['final_time']:.2f} "
            f"| {g['wall_time']:.2f} s, {g['steps']} x-steps, L1 {dg:.2g} "
            f"| {m['wall_time']:.1f} s, {m['steps']}, {dm:.2g} "
            f"| {u['wall_time']:.2f} s, {u['steps']}, {du:.2g} |"
        )
    return out


def dpm_table(files: dict[str, dict]) -> list[str]:
    """docs/dpm.md's throughput table, from the two runs of the paper box and the variants."""
    out = []
    for name, label in (
        ("dpm_throughput.json", "run 1"),
        ("dpm_throughput_run2.json", "run 2"),
        ("dpm_throughput_nosort.json", "never renumbered"),
        ("dpm_throughput_scaling.json", "`--scaling`"),
    ):
        for r in files[name]["rows"]:
            sp = r["speedup_rounds"]
            box = " x ".join(f"{v:g}" for v in r["box"])
            out.append(
                f"| {box} ({label}) | {r['size_ratio']:.1f} | {r['n_flowing']} "
                f"| {r['rates']['1'] / 1e6:.1f} | {r['rates']['2'] / 1e6:.1f} "
                f"| {r['speedup']:.2f} ({min(sp):.2f}-{max(sp):.2f}) |"
            )
    return out


def _cx(prob: str, measure: str, curve: str, target: str, field: str = "cpu_interpolated"):
    """A crossover of work_precision.json (``results.PROB.crossovers.MEASURE.CURVE.TARGET``)."""
    return lambda d: d["results"][prob]["crossovers"][measure][curve][target][field]


def _best_dg(prob: str, measure: str, target: str):
    """The smallest interpolated CPU time of dgseg's time-stepping curves to a target."""

    def f(d):
        cx = d["results"][prob]["crossovers"][measure]
        return min(
            c[target]["cpu_interpolated"]
            for k, c in cx.items()
            if k.startswith("dgseg p=") and c[target] is not None
        )

    return f


def _wp_run(prob: str, curve: str, mesh: str, field: str):
    """A run of work_precision.json: curve 'runs.P', 'steady_mode.P', 'fast.LABEL' or 'peer',
    mesh 'NXxNZ'."""

    def f(d):
        res = d["results"][prob]
        group, _, key = curve.partition(".")
        runs = res["peer"] if curve == "peer" else res[group][key]
        return next(r for r in runs if f"{r['nx']}x{r['nz']}" == mesh)[field]

    return f


def _wp_col_peer(prob: str, nz: int, field: str):
    """A peer run of a column problem of work_precision.json."""
    return lambda d: next(r for r in d["results"][prob]["peer"] if r["nz"] == nz)[field]


def _wp_ada(prob: str, curve: str, levels: int, field: str):
    """A run of an adaptive curve of work_precision.json at ``levels``."""
    return lambda d: next(
        r for r in d["results"][prob]["adaptive"][curve] if r["levels"] == levels
    )[field]


def _ratio_wp(prob: str, curve: str, target: str):
    """The peer's interpolated CPU time to a target over a curve's (work_precision.json)."""
    return lambda d: d["results"][prob]["peer_over_curve"]["pointwise"][curve][target]


#: the adaptive and cheaper-step curves of work_precision.json the docs quote
GR_ADA = "adaptive p=1 local kink"
XZ_ADA1 = "adaptive p=1 venkat_fused ssprk3_2"
XZ_ADA0 = "adaptive p=0 ssprk10_2"
XZ_ADAS = "adaptive steady p=1"
XZ_SEQ0 = "adaptive p=0 ssprk10_2 sequenced"
XZ_SEQ1 = "adaptive p=1 venkat_fused ssprk3_2 sequenced"
XZ_FAST1 = "dgseg p=1 venkat_fused ssprk3_2"


def adaptive_column_table(d: dict) -> list[str]:
    """docs/numerics.md's table of the adaptive column against uniform meshes, per level."""
    out = []
    for r in d["rows"]:
        a, u = r["adaptive"], r["uniform"]
        out.append(
            f"| {r['levels']} | {a['l1_error']:.2e} | {a['wall_time']:.2f} s "
            f"| {a['elements_final']} ({a['elements_max']}) | {r['uniform_nz']} "
            f"| {u['l1_error']:.2e} | {u['wall_time']:.2f} s |"
        )
    return out


def calibration_table(d: dict) -> list[str]:
    """docs/dpm.md's table of the fitted S, D and S/D of the four figure-3 pairs."""
    out = []
    for x in d["pairs"]:
        dem = x["D_com_dem"]
        out.append(
            f"| ({x['size_ratio']:.1f}, {x['density_ratio']:.1f}) | {x['model_S']:+.2f} "
            f"| {x['S']:.2e} +- {x['S_error']:.1e} | {x['D']:.2e} +- {x['D_error']:.1e} "
            f"| {x['peclet']:.1f} +- {x['peclet_error']:.1f} | {x['S'] / x['model_S']:.2e} "
            f"| {min(dem):+.3f} ... {max(dem):+.3f} | {x['D_com_steady_model']:+.3f} |"
        )
    return out


def engines_table(d: dict) -> list[str]:
    """docs/dpm.md's cross-check of the two particle engines (benchmarks/dpm_engines.py)."""
    out = []
    for row in d["table"]:
        s, r = row["case"]
        n, lm = row["native"], row["lammps"]
        sat = "/".join("yes" if e["all_saturated"] else "no" for e in (n, lm))
        out.append(
            f"| {s:g} | {r:.4g} | {n['mean']:+.3f} ± {n['spread']:.3f} "
            f"| {lm['mean']:+.3f} ± {lm['spread']:.3f} | {row['difference']:+.3f} | {sat} |"
        )
    return out


def _pm(e: dict) -> str:
    return f"{e['mean']:+.3f} ± {e['spread']:.3f} ({e['seeds']})"


def engines_partial_table(d: dict) -> list[str]:
    """docs/dpm.md's cross-check at full size as far as it has run (``dpm_engines.py --table``):
    per case and engine the mean over the seeds done ± their spread (seeds in brackets)."""
    out = []
    for row in d["table"]:
        s, r = row["case"]
        cells = [_pm(row[e]) if e in row else "not run yet" for e in ("native", "lammps")]
        diff = f"{row['difference']:+.3f}" if "difference" in row else "-"
        sat = "/".join(
            ("yes" if row[e]["all_saturated"] else "no") if e in row else "-"
            for e in ("native", "lammps")
        )
        out.append(f"| {s:g} | {r:.4g} | {cells[0]} | {cells[1]} | {diff} | {sat} |")
    return out


def line_study_table(d: dict) -> list[str]:
    """docs/dpm.md's "What moves the line" table as far as the study has run
    (``dpm_line_study.py --table``)."""
    out = []
    for row in d["table"]:
        s, r = row["case"]
        name = row["variant"] + (" (default)" if row["variant"] == "slice-flowing-H10" else "")
        diff = (
            f"{row['minus_reference']:+.3f} ± {row['minus_reference_error']:.3f}"
            if "minus_reference" in row
            else ""
        )
        by = {x["share_of_end"]: x for x in row["by_length"]}
        early = [f"{by[k]['mean']:+.3f}" for k in sorted(by)[:2]]
        out.append(
            f"| {name} | ({s:g}, {r:.4g}) | {row['seeds']} | {row['mean']:+.3f} ± "
            f"{row['spread']:.3f} | {diff} | {'yes' if row['all_saturated'] else 'no'} "
            f"| {early[0]} | {early[1]} |"
        )
    return out


def _fast(name: str, key: str, fmt: str) -> Value:
    """A number of the finest row of ``fast[name]`` of ``adaptive_section.json``."""
    return V("adaptive_section.json", lambda d: d["fast"][name]["rows"][-1][key], fmt)


def adaptive_section_table(d: dict) -> list[str]:
    """docs/numerics.md's table of the adaptive section against uniform meshes, per level."""
    out = []
    for r in d["rows"]:
        a, e, u = r["adaptive"], r["adaptive_every"], r["uniform"]
        nx, nz = r["uniform_mesh"]
        out.append(
            f"| {r['levels']} | {a['l1_error']:.3e} | {a['cpu_seconds']:.2f} s "
            f"| {e['cpu_seconds']:.2f} s | {a['elements_final']} ({a['elements_max']}) "
            f"| {nx} x {nz} | {u['l1_error']:.3e} | {u['cpu_seconds']:.2f} s |"
        )
    return out


def adaptive_section_fast_table(d: dict) -> list[str]:
    """docs/numerics.md's table of the cheaper adaptive-section configurations and the peer."""
    label = {
        "p1_fast": "p = 1, venkat_fused, ssprk3_2",
        "p0": "p = 0, ssprk10_2",
        "p1_fast_seq": "p = 1, venkat_fused, ssprk3_2, sequenced",
        "p0_seq": "p = 0, ssprk10_2, sequenced",
        "p0_seq_20x10": "p = 0, ssprk10_2, sequenced, 20 x 10",
    }
    out = []
    for name, f in d["fast"].items():
        for r in f["rows"]:
            pe = r.get("peer_same_error")
            peer = (
                f"{pe['mesh'][0]} x {pe['mesh'][1]}: {pe['cpu_seconds']:.2f} s "
                f"| {r['speedup_vs_peer']:.2f}x"
                if pe
                else "none | -"
            )
            pi = r.get("peer_interpolated")
            peer += (
                f" | {pi:.2f} s | {r['speedup_vs_peer_interpolated']:.2f}x"
                if pi is not None
                else " | - | -"
            )
            out.append(
                f"| {label[name]}, every {f['every']} | {r['levels']} | {r['l1_error']:.3e} "
                f"| {r['cpu_seconds']:.2f} s | {r['steps']} "
                f"| {r['elements_final']} ({r['elements_max']}) | {peer} |"
            )
    return out


def adaptive_section_peer_table(d: dict) -> list[str]:
    """docs/numerics.md's table of the FV peer on the section of the adaptive benchmark."""
    return [
        f"| {r['mesh'][0]} x {r['mesh'][1]} | {r['l1_error']:.3e} | {r['cpu_seconds']:.2f} s "
        f"| {r['steps']} |"
        for r in d["peer"]
    ]


def subcell_table(d: dict) -> list[str]:
    """docs/numerics.md, "Sub-cell shock capturing": venkat against subcell, per problem and p."""
    out = []
    picks = [
        ("uniform column, k = 0.1", "column_small_k", None),
        ("uniform column, k = 10", "column_large_k", None),
        ("graded column", "graded", 200),
        ("graded column", "graded", 800),
        ("section, time stepping", "section", None),
        ("section, x-marching", "march", None),
    ]
    for label, key, nz in picks:
        runs = d["problems"][key]["runs"]
        for p in range(4):
            by = {r["limiter"]: r for r in runs if r["p"] == p and (nz is None or r["nz"] == nz)}
            v, sc = by["venkat"], by["subcell"]
            mesh = f"{v['nx']} x {v['nz']}" if "nx" in v else f"{v['nz']}"
            star = lambda r: "" if r.get("steady", True) else " (not steady)"  # noqa: E731
            errs = f"{v['error']:.2e}{star(v)} | {sc['error']:.2e}{star(sc)}"
            out.append(f"| {label} | {mesh} | {p} | {errs} | {v['wall']:.2f} | {sc['wall']:.2f} |")
    return out


def section_limiters_table(d: dict) -> list[str]:
    """docs/performance.md, Section speed: one stage limiter call against one RHS."""
    return [
        f"| {r['p']} | {r['mesh']} | {r['venkat_us']:.0f} | {r['fused_us']:.0f} | "
        f"{r['speedup']:.2f}x | {r['rhs_us']:.0f} | {r['max_difference']:.1e} | "
        f"{r['cheap_inside_fraction']:.2f} | {r['blocks_skipped']} of {r['blocks']} |"
        for r in d["rows"]
    ]


def section_lean_table(d: dict) -> list[str]:
    """docs/performance.md, Section speed: a p = 0 RHS with two face points against one."""
    return [
        f"| {r['mesh']} | {r['two_points_us']:.0f} | {r['one_point_us']:.0f} | "
        f"{r['speedup']:.2f}x | {r['max_relative_difference']:.1e} |"
        for r in d["lean_p0_rhs"]
    ]


def section_speed_table(d: dict) -> list[str]:
    """docs/performance.md, Section speed: the section to its steady state per configuration."""
    return [
        f"| {r['p']} | {r['mesh']} | {r['limiter']} | {r['integrator']} | {r['cpu_median']:.3g} | "
        f"{r['steps']} | {r['rhs']} | {r['rhs_ratio']:.2f} | {r['cpu_per_rhs_dof']:.2e} | "
        f"{r['final_time']:.2f} | {r['l1']:.3e} | {r['speedup']:.2f}x |"
        for r in d["rows"]
    ]


def _cs_cell(d: dict, curve: str, target: str) -> str:
    """One cell of the column-speed table: first run at or below the target, its L1 and CPU
    time, in brackets the CPU time interpolated at the crossing (and the adaptive elements)."""
    c = d["crossings"][curve].get(target)
    if c is None:
        return "not reached"
    run = next(
        r
        for r in d["curves"][curve]
        if (f"L={r['levels']}" if "levels" in r else f"nz={r['nz']}") == _cs_mesh(c, d, curve)
    )
    extra = f"; {run['elements_max']} elements" if "elements_max" in run else ""
    mesh = f"L={run['levels']}" if "levels" in run else f"nz={run['nz']}"
    return f"{mesh}: {c['error']:.1e}, {c['cpu']:.3g} s (~{c['cpu_interpolated']:.3g} s{extra})"


def _cs_mesh(c: dict, d: dict, curve: str) -> str:
    """The mesh label of a crossing: ``nz=N`` (uniform, peer) or ``L=l`` (adaptive, whose
    crossing names its coarse mesh ``nz=50``: the first run of the curve at that error)."""
    if not curve.startswith("adaptive"):
        return c["mesh"]
    run = next(r for r in d["curves"][curve] if r["error"] == c["error"])
    return f"L={run['levels']}"


CSPEED = "column_speed.json"
AD1 = "adaptive p=1 r=0.01"  # the adaptive curve docs/performance.md quotes
LTS1 = "adaptive-lts p=1 r=0.01 K=4"  # and its local-time-stepping twin
LTS2 = "adaptive-lts p=1 r=0.005 K=5"
LTS3 = "adaptive-lts p=1 r=0.015 K=6 kink=0.0003"  # the kink indicator, directed buffer
LTS4 = "adaptive-lts p=1 r=0.01 K=5 kink=0.0003"


def _cs_run(d: dict, curve: str, levels: int) -> dict:
    """The run of an adaptive curve of column_speed.json at ``levels``."""
    return next(r for r in d["curves"][curve] if r["levels"] == levels)


def column_speed_table(d: dict) -> list[str]:
    """docs/performance.md, "Column speed": time to L1 <= 1e-3 .. 1e-5 per curve."""
    out = []
    for curve in d["curves"]:
        cells = " | ".join(_cs_cell(d, curve, t) for t in ("1e-03", "1e-04", "1e-05"))
        out.append(f"| {curve} | {cells} |")
    return out


def column_loop_table(d: dict) -> list[str]:
    """docs/performance.md, "Column speed": compiled loop against the Python loop, p = 1."""
    return [
        f"| {s['nz']} | {s['python_cpu']:.3f} | {s['compiled_cpu']:.3f} | {s['ratio']:.1f}x |"
        for s in d["compiled_speedup_uniform_p1"]
    ]


def column_adaptive_table(d: dict) -> list[str]:
    """docs/performance.md, "Column speed": the adaptive runs of one curve, per level."""
    out = []
    for r in d["curves"]["adaptive p=1 r=0.01"]:
        out.append(
            f"| {r['levels']} | {r['error']:.2e} | {r['cpu']:.3g} | {r['steps']} "
            f"| {r['elements_final']} ({r['elements_max']}) | {r['lts_ideal_gain']:.1f} |"
        )
    return out


def column_lts_table(d: dict) -> list[str]:
    """docs/performance.md, "Column speed": the runs with local time stepping, per level, and
    the element-stage evaluations of the global step's run of the same level beside them."""
    glob = {r["levels"]: r for r in d["curves"][AD1]}
    out = []
    for r in d["curves"][LTS1]:
        g = glob.get(r["levels"])
        ratio = (
            f"{3 * g['steps'] * g['elements_final'] / r['element_stage_evaluations']:.1f}"
            if g
            else "-"
        )
        out.append(
            f"| {r['levels']} | {r['K']} | {r['error']:.2e} | {r['cpu']:.3g} | {r['macro_steps']} "
            f"| {r['elements_final']} ({r['elements_max']}) | {ratio} |"
        )
    return out


def column_error_sites_table(d: dict) -> list[str]:
    """docs/performance.md, "Column speed": the graded column's L1 error by region."""
    out = []
    for r in d["rows"]:
        s = r["sites"]
        out.append(
            f"| {r['levels']} | {r['refine']:g} | {r['K']} | {r['buffer']} | {r['kink']:g} "
            f"| {r['error']:.2e} | {s['wall']:.2e} | {s['fan']:.2e} | {s['shock']:.2e} "
            f"| {r['cpu_one_run']:.2f} |"
        )
    return out


def subcell_bounds_table(default: dict, bounds: dict) -> list[str]:
    """docs/numerics.md, "Sub-cell shock capturing": subcell without and with the bounds part."""
    out = []
    picks = [
        ("uniform column, k = 0.1", "column_small_k", None),
        ("uniform column, k = 10", "column_large_k", None),
        ("graded column", "graded", 200),
        ("section, time stepping", "section", None),
        ("section, x-marching", "march", None),
    ]

    def pick(d: dict, key: str, p: int, nz: int | None) -> dict:
        runs = d["problems"][key]["runs"]
        return next(
            r
            for r in runs
            if r["limiter"] == "subcell" and r["p"] == p and (nz is None or r["nz"] == nz)
        )

    for label, key, nz in picks:
        for p in range(1, 4):
            a, b = pick(default, key, p, nz), pick(bounds, key, p, nz)
            mesh = f"{a['nx']} x {a['nz']}" if "nx" in a else f"{a['nz']}"

            def cell(r: dict) -> str:
                if "steady" not in r:
                    return f"{r['error']:.2e}"
                if not r["steady"]:
                    return f"{r['error']:.2e} (not steady)"
                return f"{r['error']:.2e} (t = {r['final_time']:.2f})"

            out.append(f"| {label} | {mesh} | {p} | {cell(a)} | {cell(b)} |")
    return out


def section_stepper_table(d: dict) -> list[str]:
    """docs/performance.md, Section speed: the Python loop against the compiled one."""
    return [
        f"| {r['p']} | {r['mesh']} | {r['limiter']} | {r['integrator']} | "
        f"{r['python_cpu']:.3g} | {r['compiled_cpu']:.3g} | {r['speedup']:.2f}x | {r['steps']} | "
        f"{r['final_time']:.2f} | {r['python_l1']:.3e} | {r['compiled_l1']:.3e} | "
        f"{r['max_difference']:.1e} |"
        for r in d["rows"]
    ]


def section_stepper_crossings_table(d: dict) -> list[str]:
    """docs/performance.md, Section speed: CPU s at L1 = 1e-2 of both loops."""
    return [
        f"| {c['p']} | {c['stepper']} | {c['cpu']:.3g} | {c['speedup']:.2f}x |"
        for c in d["crossings_1e-2"]
    ]


# (document, results files, row builder): every row the builder makes must be in the document
def adaptive_march_table(d: dict) -> list[str]:
    """docs/steady.md's table of the adapted psi march against uniform and graded psi meshes."""
    out = []
    for r in d["rows"]:
        a, u, g = r["adaptive"], r["uniform"], r["graded"]
        graded = f"{g['l1_error']:.2e} | {g['cpu']:.3f}" if g else "- | -"
        out.append(
            f"| {r['levels']} | {a['l1_error']:.2e} | {a['cpu']:.3f} "
            f"| {a['elements_final']} ({a['elements_max']}) | {r['finest_elements']} "
            f"| {u['l1_error']:.2e} | {u['cpu']:.3f} | {graded} |"
        )
    return out


def adaptive_march_bagnold_table(d: dict) -> list[str]:
    """docs/steady.md's table of the adapted march on the Bagnold section."""
    out = []
    for r in d["bagnold"]["rows"]:
        a, u, g, t = r["adaptive"], r["uniform"], r["graded"], r["adaptive_tight"]
        out.append(
            f"| {r['levels']} | {a['l1_difference']:.2e} | {a['cpu']:.3f} "
            f"| {a['elements']} ({a['elements_max']}) "
            f"| {t['l1_difference']:.2e} | {t['cpu']:.3f} | {t['elements']} ({t['elements_max']}) "
            f"| {r['finest_elements']} "
            f"| {u['l1_difference']:.2e} | {u['cpu']:.3f} "
            f"| {g['l1_difference']:.2e} | {g['cpu']:.3f} |"
        )
    return out


def adaptive_march_peer_table(d: dict) -> list[str]:
    """docs/steady.md's table of the adapted march against the FV peer."""
    return [
        f"| {c['peer'].replace('x', ' x ')} | {c['peer_l1']:.2e} | {c['peer_cpu']:.2f} "
        f"| {c['levels']} | {c['march_l1']:.2e} | {c['march_cpu']:.3f} | {c['speedup']:.1f} "
        f"| {c['run_cpu']:.3f} | {c['speedup_run']:.1f} |"
        for c in d["against_peer"]
    ]


def _am_row(levels: int) -> Callable[[dict], dict]:
    """The row of adaptive_march.json for one level."""
    return lambda d: next(r for r in d["rows"] if r["levels"] == levels)


def _am_peer(mesh: str) -> Callable[[dict], dict]:
    """The entry of adaptive_march.json's ``against_peer`` for one peer grid."""
    return lambda d: next(c for c in d["against_peer"] if c["peer"] == mesh)


# (document, results files, row builder): every row the builder makes must be in the document
TABLES: list[tuple[str, tuple[str, ...], Callable[..., list[str]]]] = [
    ("README.md", ("stability.json",), stability_table),
    ("docs/performance.md", ("time_to_answer.json",), time_to_answer_table),
    ("docs/performance.md", ("throughput.json",), throughput_table),
    ("docs/performance.md", ("throughput.json",), parts_table),
    ("docs/performance.md", ("throughput.json",), threads_table),
    ("docs/performance.md", ("work_precision.json",), orders_table),
    ("docs/performance.md", ("work_precision.json",), cheapest_table),
    ("docs/performance.md", ("work_precision.json",), crossover_table),
    ("docs/performance.md", ("work_precision.json",), wp_time_table),
    ("docs/performance.md", ("work_precision.json",), wp_best_table),
    ("docs/steady.md", ("fig2_routes.json",), routes_table),
    ("docs/numerics.md", ("adaptive_column.json",), adaptive_column_table),
    ("docs/steady.md", ("adaptive_march.json",), adaptive_march_table),
    ("docs/steady.md", ("adaptive_march.json",), adaptive_march_bagnold_table),
    ("docs/steady.md", ("adaptive_march.json",), adaptive_march_peer_table),
    ("docs/numerics.md", ("adaptive_section.json",), adaptive_section_table),
    ("docs/performance.md", ("column_speed.json",), column_speed_table),
    ("docs/performance.md", ("column_speed.json",), column_loop_table),
    ("docs/performance.md", ("column_speed.json",), column_adaptive_table),
    ("docs/performance.md", ("column_speed.json",), column_lts_table),
    ("docs/performance.md", ("column_error_sites.json",), column_error_sites_table),
    ("docs/numerics.md", ("adaptive_section.json",), adaptive_section_peer_table),
    ("docs/numerics.md", ("adaptive_section.json",), adaptive_section_fast_table),
    ("docs/dpm.md", ("calibration.json",), calibration_table),
    ("docs/dpm.md", ("dpm_engines_reduced.json",), engines_table),
    ("docs/dpm.md", ("dpm_engines.json",), engines_partial_table),
    ("docs/dpm.md", ("dpm_line_study.json",), line_study_table),
    ("docs/numerics.md", ("subcell_compare.json",), subcell_table),
    ("docs/performance.md", ("section_speed_limiters.json",), section_limiters_table),
    ("docs/performance.md", ("section_speed.json",), section_speed_table),
    ("docs/performance.md", ("section_speed_limiters.json",), section_lean_table),
    ("docs/performance.md", ("section_speed_stepper.json",), section_stepper_table),
    ("docs/performance.md", ("section_speed_stepper.json",), section_stepper_crossings_table),
    (
        "docs/numerics.md",
        ("subcell_compare.json", "subcell_compare_bounds.json"),
        subcell_bounds_table,
    ),
    (
        "docs/dpm.md",
        (
            "dpm_throughput.json",
            "dpm_throughput_run2.json",
            "dpm_throughput_nosort.json",
            "dpm_throughput_scaling.json",
        ),
        lambda *ds: dpm_table(
            dict(
                zip(
                    (
                        "dpm_throughput.json",
                        "dpm_throughput_run2.json",
                        "dpm_throughput_nosort.json",
                        "dpm_throughput_scaling.json",
                    ),
                    ds,
                    strict=True,
                )
            )
        ),
    ),
]

BOTH = ("dpm_throughput.json", "dpm_throughput_run2.json")  # the two runs of the DEM benchmark
DPM_IDLE = "git:1e638d4:benchmarks/results/dpm_throughput.json"
DPM_18ED4BE = "git:18ed4be:benchmarks/results/dpm_throughput.json"
NOSORT_18ED4BE = "git:18ed4be:benchmarks/results/dpm_throughput_nosort.json"
DPM_A1E297D = "git:a1e297d:benchmarks/results/dpm_throughput.json"
DPM2_A1E297D = "git:a1e297d:benchmarks/results/dpm_throughput_run2.json"
BUSY = "dpm_throughput_busy.json"
DPM_FILES = (
    "dpm_throughput.json",
    "dpm_throughput_run2.json",
    "dpm_throughput_nosort.json",
    "dpm_throughput_scaling.json",
)
SCALING = "dpm_throughput_scaling.json"
DPM_DOC = "docs/dpm.md"
CAL = "calibration.json"
THR_55CA662 = "git:55ca662:benchmarks/results/throughput.json"
PERF = "docs/performance.md"
TTA = "time_to_answer.json"
ROUTES = "fig2_routes.json"
THR = "throughput.json"
WP = "work_precision.json"
VER = "verification.json"
STAB = "stability.json"
DPM1 = "dpm_throughput.json"
DPM2 = "dpm_throughput_run2.json"
README = "README.md"

FIG2A = "fig2a-homogeneous-simple-shear"
FIG2E = "fig2e-homogeneous-bagnold"
FIG2G = "fig2g-graded-bagnold"
BAG = "fig2_bagnold.json"
BAG_3772AF6 = "git:3772af6:benchmarks/results/fig2_bagnold.json"
STEADY_DOC = "docs/steady.md"
NUMERICS = "docs/numerics.md"
INTEG = "integrators.json"
AM = "adaptive_march.json"
SAO = "steady_adaptive_output.json"


SPEED = "section_speed.json"
LIMS = "section_speed_limiters.json"
STEPPER = "section_speed_stepper.json"


def _xing(p: int, limiter: str, integrator: str, key: str = "cpu") -> Callable[[dict], float]:
    """CPU s (or speed-up) at L1 = 1e-2 of one configuration of section_speed.json."""
    return lambda d: next(
        c
        for c in d["crossings_1e-2"]
        if (c["p"], c["limiter"], c["integrator"]) == (p, limiter, integrator)
    )[key]


def _integ(problem: str, p: int, integrator: str, dt: str = "global") -> str:
    """The row of benchmarks/results/integrators.json for one run."""
    return f"rows[problem={problem},p={p},integrator={integrator},dt_mode={dt}]"


def _local_steps(problem: str) -> Callable[[dict], float]:
    """Steps of ssprk3 with the local step over those with the global one (p = 1)."""

    def ratio(d: dict) -> float:
        rows = {
            r["dt_mode"]: r["steps"]
            for r in d["rows"]
            if (r["problem"], r["p"], r["integrator"]) == (problem, 1, "ssprk3")
        }
        return rows["local"] / rows["global"]

    return ratio


def _cost_row(d: dict, name: str) -> dict:
    """The row ``name`` of ``adaptive_section_cost.json``."""
    return next(r for r in d["rows"] if r["name"] == name)


def _cost(name: str, which: str, key: str, fmt: str) -> Value:
    """``key`` of the ``which`` ("this" or "base") runs of row ``name`` of the cost JSON."""
    return V("adaptive_section_cost.json", lambda d: _cost_row(d, name)[which][key], fmt)


def _smooth(p: int, limiter: str, bounds: bool, key: str, fmt: str) -> Value:
    """``key`` (``errors[i]``, ``orders[i]``) of one run of ``subcell_smooth.json``."""
    return V("subcell_smooth.json", f"runs[p={p},limiter={limiter},bounds={bounds}].{key}", fmt)


CLAIMS: list[Claim] = [
    C(
        NUMERICS,
        "on 80 elements the L1 error is {} against {} without it at p = 2 and {} against {} at "
        "p = 3, where the observed order between the two finest meshes falls from {} to {}",
        _smooth(2, "subcell", True, "errors[3]", "{:.2e}"),
        _smooth(2, "subcell", False, "errors[3]", "{:.2e}"),
        _smooth(3, "subcell", True, "errors[3]", "{:.2e}"),
        _smooth(3, "subcell", False, "errors[3]", "{:.2e}"),
        _smooth(3, "subcell", False, "orders[2]", "{:.2f}"),
        _smooth(3, "subcell", True, "orders[2]", "{:.2f}"),
    ),
    C(
        NUMERICS,
        "the finest-mesh errors are {} at p =\n  2 and {} at p = 3 against {} and {} without shock "
        "capturing",
        _smooth(2, "subcell", False, "errors[3]", "{:.2e}"),
        _smooth(3, "subcell", False, "errors[3]", "{:.2e}"),
        _smooth(2, "bounds", False, "errors[3]", "{:.2e}"),
        _smooth(3, "bounds", False, "errors[3]", "{:.2e}"),
    ),
    # README, Quick start
    C(
        README,
        "the steady state at t = {}: {} s on one core, {} right-hand sides",
        V(ROUTES, f"{FIG2A}.transient.final_time", "{:.2f}"),
        V(ROUTES, f"{FIG2A}.transient.wall_time", "{:.1f}"),
        V(ROUTES, f"{FIG2A}.transient.rhs_evaluations", "{}"),
    ),
    # README, Results
    C(
        README,
        "shocks within {} h of the exact heights in the column and within {} h (x_s within {} hx)",
        V(VER, max_column_shock_error, "{:.3f}"),
        V(VER, max_section_psi_error, "{:.2f}"),
        V(VER, max_section_xs_error, "{:.2f}"),
    ),
    C(
        README,
        "({}, {}, {}, {} for p = 0..3 on the finest pair of meshes)",
        *(V(VER, smooth_last_order(p), "{:.2f}") for p in range(4)),
    ),
    C(
        README,
        "balance closes to {} relative or better in every entry of the stability matrix",
        V(STAB, "worst.mass_balance", "{:.1e}"),
    ),
    # README, Performance
    C(
        README,
        "(PID) {} s at p = 1..3 for 1e4-1e6 DOFs in both scenes, at most {} s (target {} s;",
        V(THR, lambda d: pid_range_text(d), "{}"),
        V(THR, "summary.worst_pid_p1_3_ge_1e4_dofs", e1),
        V(THR, "summary.target_pid", e0),
    ),
    Q(README, "Trixi.jl quotes about 1e-7 s for 2-D Euler at p = 3"),
    C(
        README,
        "Peak RSS for 1e6 DOFs: {}-{} MB ({} MB of it is the interpreter and libraries)",
        V(THR, rss(True), "{:.0f}"),
        V(THR, rss(False), "{:.0f}"),
        V(THR, lambda d: min(r["rss_after_imports_mb"] for r in d["peak_rss"]), "{:.0f}"),
    ),
    C(
        README,
        "(t = {}, {} RHS): numpy backend {} s CPU, numba kernels {} s wall, the steady mode "
        "(x-marching) {} s wall",
        V(TTA, tta("numba", "final_time"), "{:.2f}"),
        V(TTA, tta("numba", "rhs_evaluations"), "{}"),
        V(TTA, tta("numpy", "cpu_with_setup"), "{:.1f}"),
        V(TTA, tta("numba", "wall"), "{:.1f}"),
        V(TTA, tta("steady-mode/numba", "wall"), "{:.1f}"),
    ),
    C(
        README,
        "figure 2(a) {} s for the transient run against {} s for the march, the two steady "
        "states {} apart in L1; figure 2(e) {} s against {} s, {} apart",
        V(ROUTES, f"{FIG2A}.transient.wall_time", "{:.1f}"),
        V(ROUTES, f"{FIG2A}.steady_graded.wall_time", "{:.2f}"),
        V(ROUTES, f"{FIG2A}.steady_graded.l1_difference_to_transient", e1),
        V(ROUTES, f"{FIG2E}.transient.wall_time", "{:.1f}"),
        V(ROUTES, f"{FIG2E}.steady_graded.wall_time", "{:.2f}"),
        V(ROUTES, f"{FIG2E}.steady_graded.l1_difference_to_transient", e1),
    ),
    C(
        README,
        "smooth solutions p = {} for 1e-2 and p = {} for 1e-3, p = {} for 1e-4; with shocks "
        "p = {} for 1e-2 and p = {} for 1e-3",
        V(WP, "results.smooth.cheapest.1e-02.p", "{}"),
        V(WP, "results.smooth.cheapest.1e-03.p", "{}"),
        V(WP, "results.smooth.cheapest.1e-04.p", "{}"),
        V(WP, "results.shocks.cheapest.1e-02.p", "{}"),
        V(WP, "results.shocks.cheapest.1e-03.p", "{}"),
    ),
    C(
        README,
        "to L1 = 1e-4 on the graded column the adaptive column with local time steps takes {} s "
        "CPU, the peer {} s ({}x); on the figure 2(a) section at L1 = 3e-3 the adapted steady "
        "march takes {} s against the peer's {} s of time stepping ({}x), and time stepping "
        "there, adaptive p = 0 with mesh sequencing, takes {} s ({}x the peer's speed)",
        V(WP, _cx("graded", "pointwise", GR_ADA, "1e-04"), "{:.2f}"),
        V(WP, _cx("graded", "pointwise", "peer", "1e-04"), "{:.1f}"),
        V(WP, _ratio_wp("graded", GR_ADA, "1e-04"), "{:.1f}"),
        V(WP, _cx("xz", "pointwise", XZ_ADAS, "3e-03"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", "peer", "3e-03"), "{:.1f}"),
        V(WP, _ratio_wp("xz", XZ_ADAS, "3e-03"), "{:.0f}"),
        V(WP, _cx("xz", "pointwise", XZ_SEQ0, "3e-03"), "{:.1f}"),
        V(WP, _ratio_wp("xz", XZ_SEQ0, "3e-03"), "{:.1f}"),
    ),
    C(
        README,
        "one core {} and {} M particle-steps/s at s = 1 (2000 flowing particles), {} and {} M at "
        "s = 1.4",
        *(V(f, dpm_rate(s, "1"), "{:.1f}") for s in (1.0, 1.4) for f in (DPM1, DPM2)),
    ),
    Q(README, "against the 8.5-10 M the issue quotes for LAMMPS on this kind of machine"),
    C(
        README,
        "Both cores (`threads = 2`): {} and {} M at s = 1, {} and {} M at s = 1.4, that is "
        "**{}x and {}x, {}x and {}x**, at a load average of {} and {}",
        *(V(f, dpm_rate(s, "2"), "{:.1f}") for s in (1.0, 1.4) for f in (DPM1, DPM2)),
        *(V(f, dpm_speedup(s), "{:.2f}") for s in (1.0, 1.4) for f in (DPM1, DPM2)),
        *(V(f, "load_average_1min", "{:.1f}") for f in (DPM1, DPM2)),
    ),
    C(
        README,
        "a core to spare (load about {}, commit 1e638d4) the same benchmark gave {}x and {}x",
        V(DPM_IDLE, "load_average_1min", "{:.0f}"),
        V(DPM_IDLE, dpm_speedup(1.0), "{:.2f}"),
        V(DPM_IDLE, dpm_speedup(1.4), "{:.2f}"),
    ),
    C(
        README,
        "{}x at 8000 particles",
        V(SCALING, dpm_speedup(1.0, 40.0), "{:.2f}"),
    ),
    C(
        README,
        "`dpm_throughput_busy.json`; run at load {})",
        V(BUSY, "load_average_1min", "{:.0f}"),
    ),
    C(
        README,
        "({} M against {} M for one thread; the team alone would do {} M)",
        V(BUSY, dpm_rate(1.0, "2-auto"), "{:.1f}"),
        V(BUSY, dpm_rate(1.0, "1"), "{:.1f}"),
        V(BUSY, dpm_rate(1.0, "2"), "{:.1f}"),
    ),
    C(
        README,
        "9.6e12 particle-steps: about {} core-hours at the one-core rate of the first run at s = 1",
        V(DPM1, dpm_rate(1.0, "1"), lambda m: f"{9.6e12 / (m * 1e6) / 3600:.0f}"),
    ),
    # docs/performance.md
    C(
        PERF,
        "**Target PID <= 5e-8 s at p = 1..3 for >= 1e4 DOFs: {}** in both scenes; the worst case "
        "is {}, p = {}, {} DOFs: {} s wall, {} s CPU (the 1e6-DOF meshes",
        V(THR, "summary.meets_target", lambda ok: "met" if ok else "missed"),
        V(THR, "summary.worst_at.scene", lambda sc: "x-z" if sc == "xz" else "the column"),
        V(THR, "summary.worst_at.p", "{}"),
        V(THR, "summary.worst_at.ndofs", lambda n: f"1e{round(math.log10(n))}"),
        V(THR, "summary.worst_pid_p1_3_ge_1e4_dofs", e1),
        V(THR, "summary.worst_pid_cpu_p1_3_ge_1e4_dofs", e1),
    ),
    C(
        PERF,
        "gain there is the limiter and the whole step, {}-{}x. The venkat kernel",
        V(THR, lambda d: min(step_speedups(d)), "{:.1f}"),
        V(THR, lambda d: max(step_speedups(d)), "{:.1f}"),
    ),
    C(
        PERF,
        "costs about what TVB does, {}-{}x less than its numpy code",
        V(THR, lambda d: min(venkat_speedups(d)), "{:.0f}"),
        V(THR, lambda d: max(venkat_speedups(d)), "{:.0f}"),
    ),
    C(
        PERF,
        "55ca662:benchmarks/results/throughput.json`: x-z, p = 0, 1e4 DOFs, {} / {})",
        V(THR_55CA662, lambda d: _thr_row(d, "xz", 0, 1e4, "numba", 1)["pid"], "{:.1e}"),
        V(THR_55CA662, lambda d: _thr_row(d, "xz", 0, 1e4, "numba", 2)["pid"], "{:.1e}"),
    ),
    C(
        PERF,
        "(`machine.load_average`; {}-{} for the runs behind this page)",
        V((THR, WP, TTA), min_of(lambda d: d["machine"]["load_average"][0]), "{:.1f}"),
        V((THR, WP, TTA), max_of(lambda d: d["machine"]["load_average"][0]), "{:.1f}"),
    ),
    C(
        PERF,
        "same run (load average {} on the 2 cores at its end)",
        V(THR, "summary.load_average_end[0]", "{:.1f}"),
    ),
    C(
        PERF,
        "for the 1e6-DOF meshes: {} MB (x-z, p = 3, 250 x 250), {} MB (x-z, p = 1, 500 x 500), "
        "{} MB (column, p = 3); {} MB of that is the interpreter",
        V(THR, "peak_rss[scene=xz,p=3].peak_rss_mb", "{:.0f}"),
        V(THR, "peak_rss[scene=xz,p=1].peak_rss_mb", "{:.0f}"),
        V(THR, "peak_rss[scene=z,p=3].peak_rss_mb", "{:.0f}"),
        V(THR, lambda d: min(r["rss_after_imports_mb"] for r in d["peak_rss"]), "{:.0f}"),
    ),
    C(PERF, "The solution itself is {} MB", V(THR, "peak_rss[0].solution_mb", "{:.1f}")),
    C(
        "docs/numerics.md",
        "row's right-hand side costs {} ns per element-evaluation against {} ({}x) and the run "
        "{} s against {} s ({}x), of which the adaptations are now {} s. The p = 1 row of that "
        "run (the same p = 1 code on both sides) came out at {}x",
        *(
            V("adaptive_section_cost_p0.json", lambda d, k=k, s=s: d["rows"][1][s][k], f)
            for k, s, f in (
                ("rhs_ns_per_element", "this", "{:.1f}"),
                ("rhs_ns_per_element", "base", "{:.1f}"),
            )
        ),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][1]["speedup_rhs"], "{:.2f}"),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][1]["this"]["cpu_seconds"], "{:.2f}"),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][1]["base"]["cpu_seconds"], "{:.2f}"),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][1]["speedup_cpu"], "{:.2f}"),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][1]["this"]["adapt"], "{:.2f}"),
        V("adaptive_section_cost_p0.json", lambda d: d["rows"][0]["speedup_cpu"], "{:.2f}"),
    ),
    # docs/performance.md, work-precision and the peer
    C(
        PERF,
        "({} min wall in this run)",
        V(WP, "provenance.wall_s", lambda x: f"{x / 60:.0f}"),
    ),
    C(PERF, "(largest difference {})", V(WP, "peer.godunov_check_max_diff", e1)),
    C(PERF, "Clawpack's PyClaw (clawpack {} from the package index", V(WP, "peer.clawpack", "{}")),
    C(PERF, "(load average {} at its end)", V(WP, "machine.load_average[0]", "{:.1f}")),
    C(
        PERF,
        "(orders {} .. {} and {} .. {}, `peer_orders` in the JSON)",
        V(WP, lambda d: min(d["results"]["graded"]["peer_orders"]), "{:.2f}"),
        V(WP, lambda d: max(d["results"]["graded"]["peer_orders"]), "{:.2f}"),
        V(WP, lambda d: min(d["results"]["xz"]["peer_orders"]), "{:.2f}"),
        V(WP, lambda d: max(d["results"]["xz"]["peer_orders"]), "{:.2f}"),
    ),
    C(
        PERF,
        "the adaptive column with local time steps about {} s, the peer about {} s: {}x. The "
        "uniform p = 1 needs about {} s (peer / dgseg {}). **L1 <= 1e-5** (under a second): {} "
        "s, at level 10 (the peer's finest grid, 12800 cells, gives {} in {} s)",
        V(WP, _cx("graded", "pointwise", GR_ADA, "1e-04"), "{:.2f}"),
        V(WP, _cx("graded", "pointwise", "peer", "1e-04"), "{:.1f}"),
        V(WP, _ratio_wp("graded", GR_ADA, "1e-04"), "{:.1f}"),
        V(WP, _cx("graded", "pointwise", "dgseg p=1", "1e-04"), "{:.1f}"),
        V(WP, _ratio_wp("graded", "dgseg p=1", "1e-04"), "{:.2f}"),
        V(WP, _cx("graded", "pointwise", GR_ADA, "1e-05"), "{:.1f}"),
        V(WP, _wp_col_peer("graded", 12800, "error_pointwise"), e1),
        V(WP, _wp_col_peer("graded", 12800, "cpu"), "{:.1f}"),
    ),
    C(
        PERF,
        "level-10 run itself gives {} in {} s",
        V(WP, _wp_ada("graded", GR_ADA, 10, "error"), e1),
        V(WP, _wp_ada("graded", GR_ADA, 10, "cpu"), "{:.2f}"),
    ),
    C(
        PERF,
        "the adaptive p = 0 with mesh sequencing (`ssprk10_2`, adapted every 16 steps), about {} s "
        "against the peer's {} s ({}x): met, the 3x goal not. The uniform p = 0 with `ssprk10_2` "
        "about {} s ({}x); the default p = 1 about {} s. Without sequencing the adaptive curves "
        "reach it in about {} s (p = 1) and {} s (p = 0)",
        V(WP, _cx("xz", "pointwise", XZ_SEQ0, "1e-02"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", "peer", "1e-02"), "{:.2f}"),
        V(WP, _ratio_wp("xz", XZ_SEQ0, "1e-02"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", "dgseg p=0 ssprk10_2", "1e-02"), "{:.2f}"),
        V(WP, _ratio_wp("xz", "dgseg p=0 ssprk10_2", "1e-02"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", "dgseg p=1", "1e-02"), "{:.1f}"),
        V(WP, _cx("xz", "pointwise", XZ_ADA1, "1e-02"), "{:.1f}"),
        V(WP, _cx("xz", "pointwise", XZ_ADA0, "1e-02"), "{:.1f}"),
    ),
    C(
        PERF,
        "7, `ssprk10_2`, every 16) about {} s, the peer about {} s (interpolated between 320 x "
        "160, {}, and 640 x 320, {}): {}x, met. The adaptive p = 1 curve (five levels, "
        "`venkat_fused`, `ssprk3_2`) takes about {} s without sequencing ({}x) and {} s with it "
        "({}x). The uniform `venkat_fused`/`ssprk3_2` p = 1 needs about {} s, the default p = 1 "
        "{} s",
        V(WP, _cx("xz", "pointwise", XZ_SEQ0, "3e-03"), "{:.1f}"),
        V(WP, _cx("xz", "pointwise", "peer", "3e-03"), "{:.1f}"),
        V(WP, _wp_run("xz", "peer", "320x160", "error_pointwise"), e1),
        V(WP, _wp_run("xz", "peer", "640x320", "error_pointwise"), e1),
        V(WP, _ratio_wp("xz", XZ_SEQ0, "3e-03"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", XZ_ADA1, "3e-03"), "{:.0f}"),
        V(WP, _ratio_wp("xz", XZ_ADA1, "3e-03"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", XZ_SEQ1, "3e-03"), "{:.1f}"),
        V(WP, _ratio_wp("xz", XZ_SEQ1, "3e-03"), "{:.2f}"),
        V(WP, _cx("xz", "pointwise", XZ_FAST1, "3e-03"), "{:.0f}"),
        V(WP, _cx("xz", "pointwise", "dgseg p=1", "3e-03"), "{:.0f}"),
    ),
    C(
        PERF,
        "the adapted march about {} s, {}x (its error that of the march on its own psi meshes, "
        "what it writes); the uniform march measured on the projection onto the nx x nz mesh, p "
        "= 1, about {} s, {}x",
        V(WP, _cx("xz", "pointwise", XZ_ADAS, "3e-03"), "{:.2f}"),
        V(WP, _ratio_wp("xz", XZ_ADAS, "3e-03"), "{:.0f}"),
        V(WP, _cx("xz", "pointwise", "dgseg steady p=1", "3e-03"), "{:.1f}"),
        V(WP, _ratio_wp("xz", "dgseg steady p=1", "3e-03"), "{:.1f}"),
    ),
    C(
        PERF,
        "at level 5 the largest adapted mesh had {} elements against the 51200 of the uniform 320 "
        "x 160 ({} at the end), at level 4 {} of 12800. The adaptive p = 1 curve is therefore "
        "only about {}x faster than the uniform one with the same settings at 3e-3",
        V(WP, _wp_ada("xz", XZ_ADA1, 5, "elements_max"), "{}"),
        V(WP, _wp_ada("xz", XZ_ADA1, 5, "elements_final"), "{}"),
        V(WP, _wp_ada("xz", XZ_ADA1, 4, "elements_max"), "{}"),
        V(
            WP,
            lambda d: (
                _cx("xz", "pointwise", XZ_FAST1, "3e-03")(d)
                / _cx("xz", "pointwise", XZ_ADA1, "3e-03")(d)
            ),
            "{:.1f}",
        ),
    ),
    C(
        PERF,
        "on 320 x 160 the uniform fast p = 1 run costs {} s against the peer's {} s on the same "
        "grid ({}x), at L1 {} against {}",
        V(WP, _wp_run("xz", "fast." + XZ_FAST1, "320x160", "cpu"), "{:.0f}"),
        V(WP, _wp_run("xz", "peer", "320x160", "cpu"), "{:.1f}"),
        V(
            WP,
            lambda d: (
                _wp_run("xz", "fast." + XZ_FAST1, "320x160", "cpu")(d)
                / _wp_run("xz", "peer", "320x160", "cpu")(d)
            ),
            "{:.1f}",
        ),
        V(WP, _wp_run("xz", "fast." + XZ_FAST1, "320x160", "error"), e1),
        V(WP, _wp_run("xz", "peer", "320x160", "error_pointwise"), e1),
    ),
    C(
        PERF,
        "(the finest elements of a 640 x 320 grid) stops at {} in {} s, {} s with mesh\nsequencing",
        V(WP, _wp_ada("xz", XZ_ADA0, 6, "error"), e1),
        V(WP, _wp_ada("xz", XZ_ADA0, 6, "cpu"), "{:.0f}"),
        V(WP, _wp_ada("xz", XZ_SEQ0, 6, "cpu"), "{:.2f}"),
    ),
    C(
        PERF,
        "does not reach `steady_tol = 1e-8` on 40 x 20 by t = 20 (its rate is still {} there",
        V(WP, _wp_run("xz", "runs.3", "40x20", "steady_rate"), e1),
    ),
    # docs/steady.md
    C(
        STEADY_DOC,
        "is steady at t = {} ({} s, {} steps), 2(g) only at t = {}",
        V(BAG, f"{FIG2E}.transient.final_time", "{:.2f}"),
        V(BAG, f"{FIG2E}.transient.wall_time", "{:.1f}"),
        V(BAG, f"{FIG2E}.transient.steps", "{}"),
        V(BAG, f"{FIG2G}.transient.final_time", "{:.0f}"),
    ),
    C(
        STEADY_DOC,
        "takes longer): {} s of wall time and {} steps, against {} s ({} x-steps) for the march "
        "(L1 difference to the transient steady state: {}; 2(e): {} graded, {} mapped)",
        V(BAG, f"{FIG2G}.transient.wall_time", "{:.0f}"),
        V(BAG, f"{FIG2G}.transient.steps", "{}"),
        V(BAG, f"{FIG2G}.steady_graded.wall_time", "{:.2f}"),
        V(BAG, f"{FIG2G}.steady_graded.steps", "{}"),
        V(BAG, f"{FIG2G}.steady_graded.l1_difference_to_transient", "{:.4f}"),
        V(BAG, f"{FIG2E}.steady_graded.l1_difference_to_transient", "{:.5f}"),
        V(BAG, f"{FIG2E}.steady_mapped.l1_difference_to_transient", "{:.5f}"),
    ),
    C(
        STEADY_DOC,
        "says `steady: false` at t = {} and t = {}; their saved steps stop changing at t = {} and "
        "t = {}, `t_steady_saves`",
        V(BAG_3772AF6, f"{FIG2E}.transient.final_time", "{:.0f}"),
        V(BAG_3772AF6, f"{FIG2G}.transient.final_time", "{:.0f}"),
        V(BAG_3772AF6, f"{FIG2E}.transient.t_steady_saves", "{:.0f}"),
        V(BAG_3772AF6, f"{FIG2G}.transient.t_steady_saves", "{:.0f}"),
    ),
    # docs/dpm.md, from particles to the continuum
    C(
        DPM_DOC,
        "S = c (s^3 - r) fits the three segregating pairs badly: c = {} +- {}, chi2 = {} for {} "
        "degrees of freedom. With a free too, S = c (s^a - r) gives c = {} +- {} and a = {} +- {} "
        "(chi2 = {})",
        V(CAL, "S_vs_model.c", "{:.2e}"),
        V(CAL, "S_vs_model.c_error", "{:.1e}"),
        V(CAL, "S_vs_model.chi2", "{:.1f}"),
        V(CAL, "S_vs_model.dof", "{}"),
        V(CAL, "S_vs_model_free_a.c", "{:.2e}"),
        V(CAL, "S_vs_model_free_a.c_error", "{:.1e}"),
        V(CAL, "S_vs_model_free_a.a", "{:.1f}"),
        V(CAL, "S_vs_model_free_a.a_error", "{:.1f}"),
        V(CAL, "S_vs_model_free_a.chi2", "{:.1f}"),
    ),
    C(
        DPM_DOC,
        "nearly the same for the three segregating pairs (D = {} to {} in these units)",
        V(CAL, lambda d: min(x["D"] for x in d["pairs"][:3]), "{:.2e}"),
        V(CAL, lambda d: max(x["D"] for x in d["pairs"][:3]), "{:.2e}"),
    ),
    C(
        DPM_DOC,
        "depth h of the coarse-grained layers is {} to {} mean diameters",
        V(CAL, lambda d: min(x["depth"] for x in d["pairs"]), "{:.2f}"),
        V(CAL, lambda d: max(x["depth"] for x in d["pairs"]), "{:.2f}"),
    ),
    # docs/dpm.md
    C(
        DPM_DOC,
        "Throughput in the same run (median per core over the runs): native {} M, LAMMPS {} M "
        "particle-steps/s; native / LAMMPS {} (median over the {} pairs of runs done one after "
        "the other), at load {}.",
        V("dpm_engines_reduced.json", "throughput_per_core.native", lambda v: f"{v / 1e6:.1f}"),
        V("dpm_engines_reduced.json", "throughput_per_core.lammps", lambda v: f"{v / 1e6:.1f}"),
        V("dpm_engines_reduced.json", "throughput_per_core.native_over_lammps", "{:.2f}"),
        V("dpm_engines_reduced.json", lambda d: len(d["table"]) * d["settings"]["seeds"], "{}"),
        V("dpm_engines_reduced.json", "machine.load_average[0]", "{:.0f}"),
    ),
    C(
        DPM_DOC,
        "on commit 1e638d4 (load about {}; "
        "`git show 1e638d4:benchmarks/results/dpm_throughput.json`), "
        "{} / {} M and {}x at s = 1, {} / {} M and {}x at s = 1.4; on commit 18ed4be, before the "
        "last balancing change, {} / {} M and {}x, {} / {} M and {}x.",
        V(DPM_IDLE, "load_average_1min", "{:.0f}"),
        *(
            V(src, f, fmt)
            for src in (DPM_IDLE, DPM_18ED4BE)
            for s in (1.0, 1.4)
            for f, fmt in (
                (dpm_rate(s, "1"), "{:.1f}"),
                (dpm_rate(s, "2"), "{:.1f}"),
                (dpm_speedup(s), "{:.2f}"),
            )
        ),
    ),
    C(
        DPM_DOC,
        "A first pair of runs of the current code at load {} and {} "
        "(`git show a1e297d:benchmarks/results/dpm_throughput.json`, `..._run2.json`) gave "
        "{}x and {}x at s = 1.",
        V(DPM_A1E297D, "load_average_1min", "{:.1f}"),
        V(DPM2_A1E297D, "load_average_1min", "{:.1f}"),
        V(DPM_A1E297D, dpm_speedup(1.0), "{:.2f}"),
        V(DPM2_A1E297D, dpm_speedup(1.0), "{:.2f}"),
    ),
    C(
        DPM_DOC,
        "with everything below except the renumbering it gave {}-{}x (commit 18ed4be",
        V(NOSORT_18ED4BE, dpm_speedup(1.4), "{:.2f}"),
        V(NOSORT_18ED4BE, dpm_speedup(1.0), "{:.2f}"),
    ),
    C(
        DPM_DOC,
        "this raised the one-thread rate from {} M to {} M and the 2-thread ratio from {} to {}",
        V(NOSORT_18ED4BE, dpm_rate(1.0, "1"), "{:.1f}"),
        V(DPM_18ED4BE, dpm_rate(1.0, "1"), "{:.1f}"),
        V(NOSORT_18ED4BE, dpm_speedup(1.0), "{:.2f}"),
        V(DPM_18ED4BE, dpm_speedup(1.0), "{:.2f}"),
    ),
    C(
        DPM_DOC,
        "one thread {} M, the team {} M.",
        V(BUSY, dpm_rate(1.0, "1"), "{:.1f}"),
        V(BUSY, dpm_rate(1.0, "2"), "{:.1f}"),
    ),
    C(
        DPM_DOC,
        "(`system.TeamChoice`): {} M in the same busy run ({}x of one thread)",
        V(BUSY, dpm_rate(1.0, "2-auto"), "{:.1f}"),
        V(BUSY, dpm_speedup(1.0), "{:.2f}"),
    ),
    C(
        DPM_DOC,
        "costs: {}x at 8000 particles (`--scaling`, table). At 32 000 the one-thread rate is {} M",
        V(SCALING, dpm_speedup(1.0, 40.0), "{:.2f}"),
        V(SCALING, dpm_rate(1.0, "1", 80.0), "{:.1f}"),
    ),
    C(
        DPM_DOC,
        "at a 1-minute load average of {}-{} at the end of the runs",
        V(DPM_FILES, min_of(lambda d: d["load_average_1min"]), "{:.1f}"),
        V(DPM_FILES, max_of(lambda d: d["load_average_1min"]), "{:.1f}"),
    ),
    # README, Robustness
    C(
        README,
        "`python benchmarks/stability.py` ({} s;",
        V(STAB, "provenance.wall_s", "{:.0f}"),
    ),
    C(
        README,
        "Result: **{} of {} green**; worst values within {} below 0 and {} above 1, worst mass "
        "balance {}, worst L1 error {} of its bound; the {} stops",
        V(STAB, "green", "{}"),
        V(STAB, lambda d: len(d["rows"]), "{}"),
        V(STAB, lambda d: -d["worst"]["phi_min"], "{:.1e}"),
        V(STAB, lambda d: d["worst"]["phi_max"] - 1.0, "{:.1e}"),
        V(STAB, "worst.mass_balance", "{:.1e}"),
        V(STAB, "worst.l1_over_bound", "{:.2f}"),
        V(STAB, stability_stopped, "{}"),
    ),
    # docs/performance.md, Column speed (benchmarks/column_speed.py)
    C(
        PERF,
        "`python benchmarks/column_speed.py` ({} min wall in this run; load average {} at its end",
        V(CSPEED, lambda d: d["runs_wall_s"] / 60.0, "{:.1f}"),
        V(CSPEED, "machine.load_average[0]", "{:.1f}"),
    ),
    C(
        PERF,
        "an adaptation every `safe_every(p, 3)` steps ({} for p = 1 at cfl 0.9",
        V(CSPEED, lambda d: _cs_run(d, "adaptive p=1 r=0.01", 7)["every"], "{}"),
    ),
    C(
        PERF,
        "K = 4) crosses it at about {} s, the peer at about {} s: dgseg is **{}x faster than the "
        "peer** (target 3x: met). With the global step the same adaptive runs cross it at about {} "
        "s ({}x), the best uniform mesh (p = 1, compiled loop) at about {} s, {}x the peer's time",
        V(CSPEED, lambda d: d["crossings"][LTS1]["1e-04"]["cpu_interpolated"], "{:.2f}"),
        V(CSPEED, "crossings.peer.1e-04.cpu_interpolated", "{:.2f}"),
        V(CSPEED, lambda d: d["peer_over_curve"][LTS1]["1e-04"], "{:.1f}"),
        V(CSPEED, lambda d: d["crossings"][AD1]["1e-04"]["cpu_interpolated"], "{:.2f}"),
        V(CSPEED, lambda d: d["peer_over_curve"][AD1]["1e-04"], "{:.1f}"),
        V(CSPEED, "crossings.uniform p=1.1e-04.cpu_interpolated", "{:.2f}"),
        V(CSPEED, lambda d: 1.0 / d["peer_over_curve"]["uniform p=1"]["1e-04"], "{:.1f}"),
    ),
    C(
        PERF,
        "time stepping, p = 1, r = 0.015, K = 6 crosses it at about {} s CPU (L = 10, h_min = "
        "1/51200: {} in {} s, {} elements at most), in the same run as the peer, which does not "
        "reach it on {} cells ({} in {} s); with r = 0.01, K = 5 at about {} s "
        "(L = 10: {} in {} s)",
        V(CSPEED, lambda d: d["crossings"][LTS3]["1e-05"]["cpu_interpolated"], "{:.2f}"),
        V(CSPEED, lambda d: _cs_run(d, LTS3, 10)["error"], "{:.1e}"),
        V(CSPEED, lambda d: _cs_run(d, LTS3, 10)["cpu"], "{:.2f}"),
        V(CSPEED, lambda d: _cs_run(d, LTS3, 10)["elements_max"], "{}"),
        V(CSPEED, lambda d: d["curves"]["peer"][-1]["nz"], "{}"),
        V(CSPEED, lambda d: d["curves"]["peer"][-1]["error"], "{:.1e}"),
        V(CSPEED, lambda d: d["curves"]["peer"][-1]["cpu"], "{:.1f}"),
        V(CSPEED, lambda d: d["crossings"][LTS4]["1e-05"]["cpu_interpolated"], "{:.2f}"),
        V(CSPEED, lambda d: _cs_run(d, LTS4, 10)["error"], "{:.1e}"),
        V(CSPEED, lambda d: _cs_run(d, LTS4, 10)["cpu"], "{:.1f}"),
    ),
    C(
        PERF,
        "p = 1, r = 0.005, L = 10, h_min = 1/51200) gives {} in {} s",
        V(CSPEED, lambda d: _cs_run(d, LTS2, 10)["error"], e1),
        V(CSPEED, lambda d: _cs_run(d, LTS2, 10)["cpu"], "{:.1f}"),
    ),
    C(
        PERF,
        "At L = 7 local time stepping evaluates {} times fewer element stages and takes {} times "
        "less CPU time ({} s against {} s)",
        V(
            CSPEED,
            lambda d: (
                3
                * _cs_run(d, AD1, 7)["steps"]
                * _cs_run(d, AD1, 7)["elements_final"]
                / _cs_run(d, LTS1, 7)["element_stage_evaluations"]
            ),
            "{:.1f}",
        ),
        V(CSPEED, lambda d: _cs_run(d, AD1, 7)["cpu"] / _cs_run(d, LTS1, 7)["cpu"], "{:.1f}"),
        V(CSPEED, lambda d: _cs_run(d, LTS1, 7)["cpu"], "{:.3g}"),
        V(CSPEED, lambda d: _cs_run(d, AD1, 7)["cpu"], "{:.3g}"),
    ),  # fmt: skip
    C(
        PERF,
        "At L = 7 a step costs {} us for {}-{} elements, all of it element work; the same steps "
        "with each level at its own step would cost at most {} times less",
        V(
            CSPEED,
            lambda d: (
                1e6
                * _cs_run(d, "adaptive p=1 r=0.01", 7)["cpu"]
                / _cs_run(d, "adaptive p=1 r=0.01", 7)["steps"]
            ),
            "{:.0f}",
        ),
        V(CSPEED, lambda d: _cs_run(d, "adaptive p=1 r=0.01", 7)["elements_final"], "{}"),
        V(CSPEED, lambda d: _cs_run(d, "adaptive p=1 r=0.01", 7)["elements_max"], "{}"),
        V(CSPEED, lambda d: _cs_run(d, "adaptive p=1 r=0.01", 7)["lts_ideal_gain"], "{:.1f}"),
    ),  # fmt: skip
    C(
        PERF,
        "L1 <= 1e-4 on the graded column is {} times faster than the peer with local time stepping",
        V(CSPEED, lambda d: d["peer_over_curve"][LTS1]["1e-04"], "{:.1f}"),
    ),
    # docs/numerics.md, Adaptive meshes
    C(
        "docs/numerics.md",
        "the ideal gain of local time stepping is {} at L = {}",
        V("adaptive_column.json", "ideal_lts_gain", "{:.1f}"),
        V("adaptive_column.json", "lts_levels", "{}"),
    ),
    C(
        "docs/numerics.md",
        "a step of the uniform column costs {} us on {} elements and {} us on {}",
        V("adaptive_column.json", lambda d: 1e6 * d["uniform_step_seconds"][0], "{:.0f}"),
        V("adaptive_column.json", lambda d: d["step_nz"][0], "{}"),
        V("adaptive_column.json", lambda d: 1e6 * d["uniform_step_seconds"][-1], "{:.0f}"),
        V("adaptive_column.json", lambda d: d["step_nz"][-1], "{}"),
    ),
    C(
        "docs/numerics.md",
        "relative difference over the levels is {}) with fewer elements (at L = {}: {} at the end\n"
        "and {} at most, against {}). Adapted every 2 steps it takes {} to {} times the CPU\n"
        "time of the uniform run at L >= 1; adapted every {} steps it reaches the same "
        "steady state (L1\nequal to {} relative) and is faster than the uniform mesh from "
        "L = {} on, {}x at L = {}",
        V(
            "adaptive_section.json",
            lambda d: max(
                abs(r["adaptive"]["l1_error"] / r["uniform"]["l1_error"] - 1) for r in d["rows"]
            ),
            "{:.1e}",
        ),
        V("adaptive_section.json", lambda d: d["rows"][-1]["levels"], "{}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["adaptive"]["elements_final"], "{}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["adaptive"]["elements_max"], "{}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["uniform"]["elements_final"], "{}"),
        V(
            "adaptive_section.json",
            lambda d: min(
                r["adaptive"]["cpu_seconds"] / r["uniform"]["cpu_seconds"] for r in d["rows"][1:]
            ),
            "{:.1f}",
        ),
        V(
            "adaptive_section.json",
            lambda d: max(
                r["adaptive"]["cpu_seconds"] / r["uniform"]["cpu_seconds"] for r in d["rows"][1:]
            ),
            "{:.1f}",
        ),
        V("adaptive_section.json", "every", "{}"),
        V(
            "adaptive_section.json",
            lambda d: max(
                abs(r["adaptive_every"]["l1_error"] / r["adaptive"]["l1_error"] - 1)
                for r in d["rows"]
            ),
            "{:.0e}",
        ),
        V(
            "adaptive_section.json",
            lambda d: next(
                r["levels"]
                for r in d["rows"]
                if all(
                    q["adaptive_every"]["cpu_seconds"] < q["uniform"]["cpu_seconds"]
                    for q in d["rows"]
                    if q["levels"] >= r["levels"]
                )
            ),
            "{}",
        ),
        V(
            "adaptive_section.json",
            lambda d: (
                d["rows"][-1]["uniform"]["cpu_seconds"]
                / d["rows"][-1]["adaptive_every"]["cpu_seconds"]
            ),
            "{:.1f}",
        ),
        V("adaptive_section.json", lambda d: d["rows"][-1]["levels"], "{}"),
    ),
    C(
        "docs/numerics.md",
        "configurations stay near the peer below L1 4e-3 ({}x with p = 1 at L = {}, {}x with p = 0 "
        "at L = {}, against the peer's {} x {})",
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p1_fast"]["rows"][-1]["speedup_vs_peer"],
            "{:.2f}",
        ),
        V("adaptive_section.json", lambda d: d["fast"]["p1_fast"]["rows"][-1]["levels"], "{}"),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0"]["rows"][-1]["speedup_vs_peer"],
            "{:.2f}",
        ),
        V("adaptive_section.json", lambda d: d["fast"]["p0"]["rows"][-1]["levels"], "{}"),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0"]["rows"][-1]["peer_same_error"]["mesh"][0],
            "{}",
        ),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0"]["rows"][-1]["peer_same_error"]["mesh"][1],
            "{}",
        ),
    ),
    C(
        "docs/numerics.md",
        "peaks early in the transient (at p = 1 on L = {} {} against {} at the end, at p = 0 on\n"
        "L = {} {} against {})",
        V("adaptive_section.json", lambda d: d["fast"]["p1_fast"]["rows"][-1]["levels"], "{}"),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p1_fast"]["rows"][-1]["elements_max"],
            "{}",
        ),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p1_fast"]["rows"][-1]["elements_final"],
            "{}",
        ),
        V("adaptive_section.json", lambda d: d["fast"]["p0"]["rows"][-1]["levels"], "{}"),
        V("adaptive_section.json", lambda d: d["fast"]["p0"]["rows"][-1]["elements_max"], "{}"),
        V("adaptive_section.json", lambda d: d["fast"]["p0"]["rows"][-1]["elements_final"], "{}"),
    ),
    C(
        "docs/numerics.md",
        "at p = 1, L = 5 the run takes {} s against {} s without sequencing ({}x; elements at most "
        "{} against {}), at p = 0, L = 6 {} s against {} s ({}x; {} against {} elements at most, "
        "{} steps against {}). The finest level needs about as long as the whole run without "
        "sequencing (p = 1, L = 5: from t = {} to {}, against {}; p = 0, L = 6: from t = {} to "
        "{}, against {})",
        *(
            v
            for plain, seq in (("p1_fast", "p1_fast_seq"), ("p0", "p0_seq"))
            for v in (
                _fast(seq, "cpu_seconds", "{:.2f}"),
                _fast(plain, "cpu_seconds", "{:.2f}"),
                V(
                    "adaptive_section.json",
                    lambda d, a=plain, b=seq: (
                        d["fast"][a]["rows"][-1]["cpu_seconds"]
                        / d["fast"][b]["rows"][-1]["cpu_seconds"]
                    ),
                    "{:.2f}",
                ),
                _fast(seq, "elements_max", "{}"),
                _fast(plain, "elements_max", "{}"),
            )
        ),
        _fast("p0_seq", "steps", "{}"),
        _fast("p0", "steps", "{}"),
        *(
            v
            for plain, seq in (("p1_fast", "p1_fast_seq"), ("p0", "p0_seq"))
            for v in (
                V(
                    "adaptive_section.json",
                    lambda d, b=seq: d["fast"][b]["rows"][-1]["sequence"][-1]["time"],
                    "{:.2f}",
                ),
                _fast(seq, "final_time", "{:.2f}"),
                _fast(plain, "final_time", "{:.2f}"),
            )
        ),
    ),
    C(
        "docs/numerics.md",
        "Interpolated to the same error between those two grids the peer takes {} s, so p = 0 "
        "sequenced at L = 6 is {}x the peer: the 3x target of the adaptive section is met",
        _fast("p0_seq", "peer_interpolated", "{:.2f}"),
        _fast("p0_seq", "speedup_vs_peer_interpolated", "{:.2f}"),
    ),
    C(
        "docs/numerics.md",
        "the next grid up overshoots the error, by {} % at 3.6e-3); by it the fastest adaptive "
        "runs are p = 0 sequenced, {}x faster than the peer at L = 6 on the 10 x 5 base mesh and "
        "{}x at L = 5 on 20 x 10 (the same finest elements); p = 1 sequenced at L = 5 is {}x",
        V(
            "adaptive_section.json",
            lambda d: (
                100
                * (
                    1
                    - d["fast"]["p0_seq"]["rows"][-1]["peer_same_error"]["l1_error"]
                    / d["fast"]["p0_seq"]["rows"][-1]["l1_error"]
                )
            ),
            "{:.0f}",
        ),
        _fast("p0_seq", "speedup_vs_peer_interpolated", "{:.2f}"),
        _fast("p0_seq_20x10", "speedup_vs_peer_interpolated", "{:.2f}"),
        _fast("p1_fast_seq", "speedup_vs_peer_interpolated", "{:.2f}"),
    ),
    C(
        "docs/numerics.md",
        "**With mesh sequencing the target is met**: p = 0 sequenced at L = 6 reaches L1 {} in {} "
        "s, and the peer's grid of that error takes {} s",
        _fast("p0_seq", "l1_error", "{:.3e}"),
        _fast("p0_seq", "cpu_seconds", "{:.2f}"),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0_seq"]["rows"][-1]["peer_same_error"]["cpu_seconds"],
            "{:.2f}",
        ),
    ),
    C(
        "docs/numerics.md",
        "Against the peer: p = 1 sequenced at L = 5 {}x, p = 0 sequenced {}x at L = 6 on the "
        "10 x 5 base mesh and {}x at L = 5 on 20 x 10 (the same finest elements), all against "
        "the peer's {} x {} grid, the cheapest of the grids run that reaches L1 {}; the peer's "
        "{} x {} grid misses it (L1 {}, in {} s)",
        _fast("p1_fast_seq", "speedup_vs_peer", "{:.2f}"),
        _fast("p0_seq", "speedup_vs_peer", "{:.2f}"),
        _fast("p0_seq_20x10", "speedup_vs_peer", "{:.2f}"),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0_seq"]["rows"][-1]["peer_same_error"]["mesh"][0],
            "{}",
        ),
        V(
            "adaptive_section.json",
            lambda d: d["fast"]["p0_seq"]["rows"][-1]["peer_same_error"]["mesh"][1],
            "{}",
        ),
        _fast("p0_seq", "l1_error", "{:.3e}"),
        V("adaptive_section.json", lambda d: d["peer"][-2]["mesh"][0], "{}"),
        V("adaptive_section.json", lambda d: d["peer"][-2]["mesh"][1], "{}"),
        V("adaptive_section.json", lambda d: d["peer"][-2]["l1_error"], "{:.3e}"),
        V("adaptive_section.json", lambda d: d["peer"][-2]["cpu_seconds"], "{:.2f}"),
    ),
    C(
        "docs/numerics.md",
        "is not met: at L = {} (L1 {}) the cheapest peer grid with that error is\n"
        "{} x {}, and the run adapted every {} steps takes {} times its CPU time. On one grid\n"
        "the peer's run is about {} times cheaper than dgseg's uniform p = 1 run",
        V("adaptive_section.json", lambda d: d["rows"][-1]["levels"], "{}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["adaptive_every"]["l1_error"], "{:.1e}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["peer_same_error"]["mesh"][0], "{}"),
        V("adaptive_section.json", lambda d: d["rows"][-1]["peer_same_error"]["mesh"][1], "{}"),
        V("adaptive_section.json", "every", "{}"),
        V("adaptive_section.json", lambda d: 1.0 / d["rows"][-1]["speedup_vs_peer"], "{:.1f}"),
        V(
            "adaptive_section.json",
            lambda d: round(
                d["rows"][-1]["uniform"]["cpu_seconds"]
                / next(
                    p["cpu_seconds"]
                    for p in d["peer"]
                    if p["mesh"] == d["rows"][-1]["uniform_mesh"]
                ),
                -1,
            ),
            "{:.0f}",
        ),
    ),
    C(
        "docs/numerics.md",
        "One adaptation costs {} us on {} elements",
        V("adaptive_column.json", lambda d: 1e6 * d["adaptation_seconds"], "{:.0f}"),
        V("adaptive_column.json", "adaptation_elements", "{}"),
    ),
    # the README's adaptive figure 2(a) picture (benchmarks/figures_mesh.py --name
    # figures_mesh_adaptive)
    C(
        README,
        "at t = 1 the quadtree holds {} elements ({} at most so far)",
        V("figures_mesh_adaptive.json", "picture.elements", "{}"),
        V("figures_mesh_adaptive.json", "picture.elements_max", "{}"),
    ),
    # the written field of the adapted steady mode (benchmarks/steady_adaptive_output.py)
    C(
        STEADY_DOC,
        "(160 x 60, `levels = 0`, the graded march projected onto its Q1 mesh) {} s, L1 {}; "
        "`cases/fig2a-steady-adaptive.toml` (160 x 15, `levels = 4`, written on {} elements) {} s, "
        "L1 {}.",
        V(SAO, "rows[0].cpu_s", "{:.2f}"),
        V(SAO, "rows[0].l1_error", "{:.2e}"),
        V(SAO, "rows[1].written_elements", "{}"),
        V(SAO, "rows[1].cpu_s", "{:.2f}"),
        V(SAO, "rows[1].l1_error", "{:.2e}"),
    ),
    C(
        README,
        "mesh of {} elements, L1 error {} against the exact steady state in {} s of CPU, against "
        "L1 {} in {} s for `cases/fig2a-steady.toml`",
        V(SAO, "rows[1].written_elements", "{}"),
        V(SAO, "rows[1].l1_error", "{:.2e}"),
        V(SAO, "rows[1].cpu_s", "{:.2f}"),
        V(SAO, "rows[0].l1_error", "{:.2e}"),
        V(SAO, "rows[0].cpu_s", "{:.2f}"),
    ),
    # docs/steady.md section 6: the adapted psi march (benchmarks/adaptive_march.py)
    C(
        STEADY_DOC,
        "(at L = 6: {} at x = length and {} at most, against {}) and takes less CPU time, {}x "
        "less at L = 6",
        V(AM, lambda d: _am_row(6)(d)["adaptive"]["elements_final"], "{}"),
        V(AM, lambda d: _am_row(6)(d)["adaptive"]["elements_max"], "{}"),
        V(AM, lambda d: _am_row(6)(d)["uniform"]["elements"], "{}"),
        V(
            AM,
            lambda d: _am_row(6)(d)["uniform"]["cpu"] / _am_row(6)(d)["adaptive"]["cpu"],
            "{:.1f}",
        ),
    ),
    C(
        STEADY_DOC,
        "{} after {} x-steps at L = 6 (benchmark)",
        V(AM, lambda d: _am_row(6)(d)["adaptive"]["flux_balance"], "{:.1e}"),
        V(AM, lambda d: _am_row(6)(d)["adaptive"]["steps"], "{}"),
    ),
    C(
        STEADY_DOC,
        "{}x at the peer's 320 x 160, {}x for the whole steady run",
        V(AM, lambda d: _am_peer("320x160")(d)["speedup"], "{:.0f}"),
        V(AM, lambda d: _am_peer("320x160")(d)["speedup_run"], "{:.0f}"),
    ),
    C(
        STEADY_DOC,
        "L = 4 the uniform psi mesh of the same finest h takes {}x the adapted march's time",
        V(
            AM,
            lambda d: _am_row(4)(d)["uniform"]["cpu"] / _am_row(4)(d)["adaptive"]["cpu"],
            "{:.1f}",
        ),
    ),
    C(
        STEADY_DOC,
        "march with low thresholds at L = 5 and takes {}x its CPU time",
        V(
            AM,
            lambda d: (
                d["bagnold"]["rows"][4]["graded"]["cpu"]
                / d["bagnold"]["rows"][5]["adaptive_tight"]["cpu"]
            ),
            "{:.1f}",
        ),
    ),
    # docs/numerics.md, Time: the schemes and the local step (benchmarks/integrators.py)
    # docs/performance.md, Section speed (benchmarks/section_speed.py)
    C(
        PERF,
        "the same load (this run's load average at its end was {} on the 2 cores)",
        V(SPEED, "machine.load_average[0]", "{:.0f}"),
    ),
    C(PERF, "within each of {} rounds", V(SPEED, "rounds", "{}")),
    C(
        PERF,
        "alternating the two loops within each of {} rounds (load average {} at the end of the run",
        V(STEPPER, "rounds", "{}"),
        V(STEPPER, "machine.load_average[0]", "{:.0f}"),
    ),
    C(
        PERF,
        "with the one-point faces of `section_lean` at p = 0) gained {}x at p = 0 and {}x at p = 1",
        V(STEPPER, "crossings_1e-2[p=0,stepper=compiled].speedup", "{:.1f}"),
        V(STEPPER, "crossings_1e-2[p=1,stepper=compiled].speedup", "{:.1f}"),
    ),
    C(
        PERF,
        "the compiled p = 0 route needs about {} s to L1 = 1e-2, {} times the peer's {} s",
        V(STEPPER, "crossings_1e-2[p=0,stepper=compiled].cpu", "{:.2f}"),
        V(
            (STEPPER, WP),
            lambda ds: (
                next(
                    c["cpu"]
                    for c in ds[0]["crossings_1e-2"]
                    if (c["p"], c["stepper"]) == (0, "compiled")
                )
                / _cx("xz", "pointwise", "peer", "1e-02")(ds[1])
            ),
            "{:.1f}",
        ),
        V(WP, _cx("xz", "pointwise", "peer", "1e-02"), "{:.2f}"),
    ),
    C(PERF, "section_speed_limiters.json`, {} alternating calls", V(LIMS, "repeats", "{}")),
    C(
        PERF,
        "p = 0 with `ssprk10_2` about {} s CPU against {} s with `ssprk3` ({}x); p = 1 with "
        "`venkat_fused` and `ssprk3_2` about {} s against {} s ({}x)",
        V(SPEED, _xing(0, "venkat", "ssprk10_2"), "{:.1f}"),
        V(SPEED, _xing(0, "venkat", "ssprk3"), "{:.1f}"),
        V(SPEED, _xing(0, "venkat", "ssprk10_2", "speedup"), "{:.2f}"),
        V(SPEED, _xing(1, "venkat_fused", "ssprk3_2"), "{:.1f}"),
        V(SPEED, _xing(1, "venkat", "ssprk3"), "{:.2f}"),
        V(SPEED, _xing(1, "venkat_fused", "ssprk3_2", "speedup"), "{:.2f}"),
    ),
    C(
        PERF,
        "the PyClaw peer needed about {} s to the same error in the work-precision run above (a "
        "different run, at load {}, so the ratio, about {}x, is indicative)",
        V(WP, _cx("xz", "pointwise", "peer", "1e-02"), "{:.2f}"),
        V(WP, "machine.load_average[0]", "{:.1f}"),
        V(
            (SPEED, WP),
            lambda ds: (
                _xing(0, "venkat", "ssprk10_2")(ds[0])
                / _cx("xz", "pointwise", "peer", "1e-02")(ds[1])
            ),
            "{:.1f}",
        ),
    ),
    C(
        NUMERICS,
        "`ssprk3_2` takes {} of the right-hand sides of `ssprk3` on the 200-element shocked column "
        "(L1 {} for both) and {} on figure 2(a), 80 x 40, to its steady state (L1 {} against {})",
        V(INTEG, _integ("column", 1, "ssprk3_2") + ".rhs_ratio", "{:.2f}"),
        V(INTEG, _integ("column", 1, "ssprk3") + ".error", "{:.2e}"),
        V(INTEG, _integ("xz", 1, "ssprk3_2") + ".rhs_ratio", "{:.2f}"),
        V(INTEG, _integ("xz", 1, "ssprk3_2") + ".error", "{:.2e}"),
        V(INTEG, _integ("xz", 1, "ssprk3") + ".error", "{:.2e}"),
    ),
    C(
        NUMERICS,
        "at p = 2 `ssprk9_3` takes {} (column, L1 {} for both)",
        V(INTEG, _integ("column", 2, "ssprk9_3") + ".rhs_ratio", "{:.2f}"),
        V(INTEG, _integ("column", 2, "ssprk3") + ".error", "{:.2e}"),
    ),
    C(
        NUMERICS,
        "the local step takes {} of the global one's steps on figure 2(e) (Bagnold, 80 x 40, to "
        "t = 2) and {} on figure 2(a), {} on the column",
        V(INTEG, _local_steps("xz-bagnold"), "{:.2f}"),
        V(INTEG, _local_steps("xz"), "{:.2f}"),
        V(INTEG, _local_steps("column"), "{:.2f}"),
    ),
    C(
        NUMERICS,
        "the uniform fill with its TVB limiter takes {} s without the flush and {} s with it "
        "({}x), the answers differing by {}; the normally graded fill with the bounds limiter {} s "
        "against {} s ({}x), differing by {}",
        V("flush.json", "problems.uniform, tvb.cpu_median_s.off", "{:.2f}"),
        V("flush.json", "problems.uniform, tvb.cpu_median_s.on", "{:.2f}"),
        V("flush.json", "problems.uniform, tvb.ratio_off_on", "{:.1f}"),
        V("flush.json", "problems.uniform, tvb.max_abs_difference", "{:.1e}"),
        V("flush.json", "problems.graded, bounds.cpu_median_s.off", "{:.2f}"),
        V("flush.json", "problems.graded, bounds.cpu_median_s.on", "{:.2f}"),
        V("flush.json", "problems.graded, bounds.ratio_off_on", "{:.1f}"),
        V("flush.json", "problems.graded, bounds.max_abs_difference", "{:.1e}"),
    ),
    C(
        NUMERICS,
        "p = 1 (`venkat_fused`, `ssprk3_2`, every 16) takes {} s against {} s ({}x), the same {} "
        "steps and elements, the right-hand side {} ns per element-evaluation against {} (the "
        "uniform `Section2D` kernel, p = 1 on 160 x 80: {} ns per element in the same "
        "processes). Its CPU now goes to the right-hand side ({} s), the fused limiter ({} s), "
        "the adaptations ({} s, of which `set_tree` {} s), the marks ({} s) and the rest (stage "
        "updates, callbacks, the Python loop: {} s). p = 0 (`ssprk10_2`, every 2) takes {} s "
        "against {} s ({}x), {} ns per element-evaluation against {}, and spends {} s of it in "
        "the adaptations",
        _cost("p1_fast", "this", "cpu_seconds", "{:.1f}"),
        _cost("p1_fast", "base", "cpu_seconds", "{:.1f}"),
        V("adaptive_section_cost.json", lambda d: _cost_row(d, "p1_fast")["speedup_cpu"], "{:.2f}"),
        _cost("p1_fast", "this", "steps", "{:.0f}"),
        _cost("p1_fast", "this", "rhs_ns_per_element", "{:.0f}"),
        _cost("p1_fast", "base", "rhs_ns_per_element", "{:.0f}"),
        _cost("p1_fast", "this", "section2d_ns_per_element", "{:.0f}"),
        _cost("p1_fast", "this", "rhs", "{:.1f}"),
        _cost("p1_fast", "this", "limiter", "{:.1f}"),
        _cost("p1_fast", "this", "adapt", "{:.1f}"),
        _cost("p1_fast", "this", "set_tree", "{:.1f}"),
        _cost("p1_fast", "this", "marks", "{:.1f}"),
        _cost("p1_fast", "this", "rest", "{:.1f}"),
        _cost("p0", "this", "cpu_seconds", "{:.1f}"),
        _cost("p0", "base", "cpu_seconds", "{:.1f}"),
        V("adaptive_section_cost.json", lambda d: _cost_row(d, "p0")["speedup_cpu"], "{:.2f}"),
        _cost("p0", "this", "rhs_ns_per_element", "{:.0f}"),
        _cost("p0", "base", "rhs_ns_per_element", "{:.0f}"),
        _cost("p0", "this", "adapt", "{:.1f}"),
    ),
]


# ---- checking ------------------------------------------------------------------------------


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text)


TIMING = re.compile(
    r"(?<![\w.])\d+(?:\.\d+)?(?:e[-+]?\d+)?(?:-\d+(?:\.\d+)?(?:e[-+]?\d+)?)? ?"
    r"(?:s|ms|min|minutes|hours|core-hours|days)\b"
)


def _readme_body(text: str) -> str:
    """The README without its Layout section (paths and names, no measurements)."""
    return re.sub(r"\n## Layout\n.*?(?=\n## |\Z)", "\n", text, flags=re.S)


def render(claim: Claim, load: Callable[[str], dict]) -> str:
    nums = []
    for v in claim.values:
        if isinstance(v.results, tuple):
            x = v.path([load(f) for f in v.results])
        else:
            x = lookup(load(v.results), v.path)
        nums.append(v.fmt(x) if callable(v.fmt) else v.fmt.format(x))
    return claim.text.format(*nums)


def load_results(results: Path, name: str) -> dict:
    """A results file: ``NAME`` in ``results``, or ``git:COMMIT:PATH`` from the history.

    A results file of an earlier commit is kept in ``results/history/COMMIT/`` (a shallow clone
    has no history to show it from); ``git show`` is the fallback.
    """
    if name.startswith("git:"):
        import subprocess

        _, commit, path = name.split(":", 2)
        kept = results / "history" / commit / Path(path).name
        if kept.exists():
            return json.loads(kept.read_text())
        out = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{commit}:{path}"],
            capture_output=True,
            text=True,
            timeout=30,
        )
        if out.returncode != 0:
            raise FileNotFoundError(f"{commit}:{path}: {out.stderr.strip()}")
        return json.loads(out.stdout)
    return json.loads((results / name).read_text())


def check(docs_root: Path = ROOT, results: Path = RESULTS) -> tuple[list[str], int]:
    """Problems found (one line each) and the number of claims checked."""
    cache: dict[str, dict] = {}

    def load(name: str) -> dict:
        if name not in cache:
            cache[name] = load_results(results, name)
        return cache[name]

    docs: dict[str, str] = {}

    def doc(name: str) -> str:
        if name not in docs:
            text = (docs_root / name).read_text()
            docs[name] = _norm(_readme_body(text) if name == README else text)
        return docs[name]

    problems: list[str] = []
    spans: dict[str, list[tuple[int, int]]] = {}
    n = 0
    for claim in CLAIMS:
        n += 1
        try:
            want = _norm(claim.text if claim.quoted else render(claim, load))
        except (KeyError, IndexError, StopIteration, FileNotFoundError, TypeError) as e:
            problems.append(f"{claim.doc}: {claim.text!r}: results not readable ({e!r})")
            continue
        text = doc(claim.doc)
        found = [m.start() for m in re.finditer(re.escape(want), text)]
        if not found:
            where = "quoted figure" if claim.quoted else "from the results files"
            problems.append(f"{claim.doc}: expected {want!r} ({where}), not found")
        for i in found:
            spans.setdefault(claim.doc, []).append((i, i + len(want)))
    for name, files, build in TABLES:
        try:
            rows = build(*(load(f) for f in files))
        except (KeyError, IndexError, StopIteration, FileNotFoundError, TypeError) as e:
            problems.append(f"{name}: table from {', '.join(files)} not readable ({e!r})")
            continue
        for row in rows:
            n += 1
            if _norm(row) not in doc(name):
                problems.append(f"{name}: table row {row!r} (from {', '.join(files)}) not found")
    text = doc(README)
    covered = spans.get(README, [])
    for m in TIMING.finditer(text):
        if not any(a <= m.start() and m.end() <= b for a, b in covered):
            ctx = text[max(0, m.start() - 40) : m.end() + 10]
            problems.append(f"{README}: timing {m.group()!r} has no claim (...{ctx}...)")
    return problems, n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--docs-root", type=Path, default=ROOT, help="where README.md and docs/ are")
    ap.add_argument("--results", type=Path, default=RESULTS, help="where the results files are")
    ap.add_argument("--tables", action="store_true", help="print the tables from the JSON")
    args = ap.parse_args(argv)
    if args.tables:
        for name, files, build in TABLES:
            print(f"{name} ({', '.join(files)}):")
            data = [load_results(args.results, f) for f in files]
            print("\n".join(build(*data)) + "\n")
        return 0
    problems, n = check(args.docs_root, args.results)
    for p in problems:
        print(p)
    print(f"{n} claims checked, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
