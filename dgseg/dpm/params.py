"""Validation of ``kind = "dpm"`` and ``kind = "sweep"`` case documents (docs/case-format-dpm.md).

Every key has a default and an allowed range; anything else raises ``CaseError`` naming the
dotted key, before any work is done.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import CaseError, unknown_key_error
from .chute import Mixture

MAX_PARTICLES = 400_000
MAX_SNAPSHOTS = 5_000


@dataclass(frozen=True)
class Key:
    default: Any
    check: Callable[[str, Any], Any]
    doc: str


def _number(lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    def check(key, value):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CaseError(key, value, "must be a number" if not integer else "must be an integer")
        if integer and not isinstance(value, int):
            raise CaseError(key, value, "must be an integer")
        if not math.isfinite(value):
            raise CaseError(key, value, "must be finite")
        lo_bad = lo is not None and (value <= lo if lo_open else value < lo)
        hi_bad = hi is not None and (value >= hi if hi_open else value > hi)
        if lo_bad or hi_bad:
            left = "(" if lo_open else "["
            right = ")" if hi_open else "]"
            lo_s = "-inf" if lo is None else f"{lo:g}"
            hi_s = "inf" if hi is None else f"{hi:g}"
            raise CaseError(key, value, f"must be in {left}{lo_s}, {hi_s}{right}")
        return int(value) if integer else float(value)

    return check


def _box(key, value):
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise CaseError(key, value, "must be [length, width, height] in mean diameters")
    out = []
    for name, v, lo, hi in zip(
        ("length", "width", "height"), value, (4, 4, 1), (500, 500, 100), strict=True
    ):
        if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
            raise CaseError(key, value, f"{name} must be a number in [{lo}, {hi}]")
        out.append(float(v))
    return out


def _ratios(key, value):
    if not isinstance(value, list | tuple) or not value:
        raise CaseError(key, value, "must be a non-empty list of numbers in [0.2, 5]")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.2 <= v <= 5.0:
            raise CaseError(key, value, "must be a non-empty list of numbers in [0.2, 5]")
        out.append(float(v))
    if len(set(out)) != len(out):
        raise CaseError(key, value, "must not repeat a value")
    return sorted(out)


DPM_KEYS: dict[str, Key] = {
    "size_ratio": Key(1.0, _number(0.2, 5.0), "s = d2/d1"),
    "density_ratio": Key(1.0, _number(0.05, 20.0), "r = rho2/rho1"),
    "phi": Key(0.5, _number(0.0, 1.0, lo_open=True, hi_open=True), "volume fraction of species 1"),
    "box": Key([20.0, 10.0, 10.0], _box, "fill box [L, W, H] in mean diameters"),
    "angle": Key(26.0, _number(0.0, 60.0), "chute inclination in degrees"),
    "tc": Key(0.005, _number(0.0, 0.1, lo_open=True), "contact duration"),
    "restitution": Key(0.88, _number(0.0, 1.0, lo_open=True), "normal restitution"),
    "friction": Key(0.5, _number(0.0, 10.0), "Coulomb friction coefficient"),
    "dt": Key(None, _number(0.0, None, lo_open=True), "time step (default tc/50)"),
    "end": Key(2000.0, _number(0.0, 1e6, lo_open=True), "end time"),
    "save_every": Key(1.0, _number(0.0, None, lo_open=True), "measurement interval"),
    "snapshot_every": Key(
        None, _number(0.0, None, lo_open=True), "snapshot interval (default end/20)"
    ),
    "seed": Key(1, _number(0, 2**31 - 1, integer=True), "random seed"),
    "skin": Key(0.2, _number(0.01, 1.0), "Verlet skin in mean diameters"),
    "threads": Key(1, _number(1, 256, integer=True), "numba threads"),
    "steady_window": Key(
        None,
        _number(0.0, None, lo_open=True),
        "shortest steady part (default end/4, at least 4 measurements)",
    ),
    "steady_tol": Key(
        0.02, _number(0.0, None, lo_open=True), "largest D_com drift over the steady part"
    ),
    "overlap_limit": Key(
        0.25,
        _number(0.0, 0.5, lo_open=True),
        "blow-up: overlap as a fraction of the smaller diameter",
    ),
}

SWEEP_KEYS: dict[str, Key] = {
    "size_ratios": Key(None, _ratios, "list of s"),
    "density_ratios": Key(None, _ratios, "list of r"),
    "workers": Key(None, _number(1, 1024, integer=True), "LocalCluster worker processes"),
}


def _check_table(table: Any, keys: dict[str, Key], prefix: str, skip=()) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise CaseError(prefix, table, "must be a table")
    out: dict[str, Any] = {}
    for k in table:
        if k not in keys or k in skip:
            raise unknown_key_error(f"{prefix}.{k}", [n for n in keys if n not in skip])
    for k, spec in keys.items():
        if k in skip:
            continue
        if k in table:
            out[k] = spec.check(f"{prefix}.{k}", table[k])
        else:
            out[k] = spec.default
    return out


def _check_top(doc: Any, kind: str, tables: tuple[str, ...]) -> str:
    if not isinstance(doc, dict):
        raise CaseError("case", doc, "must be a TOML table")
    allowed = ("name", "kind", *tables)
    for k in doc:
        if k not in allowed:
            raise unknown_key_error(k, allowed)
    if doc.get("kind") != kind:
        raise CaseError("kind", doc.get("kind"), f'must be "{kind}" here')
    name = doc.get("name")
    if (
        not isinstance(name, str)
        or not name
        or any(c in name for c in '/\\:*?"<>|')
        or name.startswith(".")
    ):
        raise CaseError("name", name, "must be a non-empty file-name-safe string")
    return name


def _resolve_dpm(d: dict[str, Any], prefix: str) -> dict[str, Any]:
    """Defaults that depend on other keys, and the checks that relate keys to one another."""
    tc, end = d["tc"], d["end"]
    if d["dt"] is None:
        d["dt"] = tc / 50.0
    if d["dt"] > tc / 10.0:
        raise CaseError(f"{prefix}.dt", d["dt"], f"must be at most tc/10 = {tc / 10:g}")
    if d["save_every"] > end:
        raise CaseError(f"{prefix}.save_every", d["save_every"], f"must be at most end = {end:g}")
    if d["save_every"] < d["dt"]:
        raise CaseError(f"{prefix}.save_every", d["save_every"], "must be at least dt")
    if d["snapshot_every"] is None:
        d["snapshot_every"] = max(end / 20.0, d["save_every"])
    if end / d["snapshot_every"] > MAX_SNAPSHOTS:
        raise CaseError(
            f"{prefix}.snapshot_every",
            d["snapshot_every"],
            f"gives more than {MAX_SNAPSHOTS} snapshots; must be >= {end / MAX_SNAPSHOTS:g}",
        )
    if d["steady_window"] is None:
        d["steady_window"] = min(end, max(end / 4.0, 4 * d["save_every"]))
    elif d["steady_window"] > end:
        raise CaseError(
            f"{prefix}.steady_window", d["steady_window"], f"must be at most end = {end:g}"
        )
    elif d["steady_window"] < 4 * d["save_every"]:
        raise CaseError(
            f"{prefix}.steady_window",
            d["steady_window"],
            "must span at least 4 measurements (4 * save_every)",
        )
    ncpu = os.cpu_count() or 1
    if d["threads"] > ncpu:
        raise CaseError(f"{prefix}.threads", d["threads"], f"must be at most {ncpu} (cores here)")
    if d.get("size_ratio") is not None:
        _check_mixture(d, prefix)
    return d


def _check_mixture(d: dict[str, Any], prefix: str) -> None:
    L, W, H = d["box"]
    mix = Mixture.paper(d["size_ratio"], d["density_ratio"], d["phi"], L * W * H)
    if mix.n1 < 1 or mix.n2 < 1:
        raise CaseError(
            f"{prefix}.box",
            d["box"],
            f"too small for phi = {d['phi']:g}: gives {mix.n1} + {mix.n2} particles; "
            "each species needs at least one",
        )
    base = 0.6 * L * W * 1.2 / (math.pi / 6.0)
    if mix.n1 + mix.n2 + base > MAX_PARTICLES:
        raise CaseError(
            f"{prefix}.box",
            d["box"],
            f"gives {mix.n1 + mix.n2} particles at s = {d['size_ratio']:g}; at most "
            f"{MAX_PARTICLES} fit in memory and time here",
        )
    cutoff = max(mix.d1, mix.d2) + d["skin"]
    if min(L, W) < 2.0 * cutoff + 1e-9:
        raise CaseError(
            f"{prefix}.box",
            d["box"],
            f"length and width must exceed twice the largest diameter plus skin "
            f"({2 * cutoff:g}) for the periodic images",
        )


def validate_dpm(doc: Any) -> tuple[str, dict[str, Any]]:
    """``(name, resolved [dpm] table)`` of a ``kind = "dpm"`` document, or ``CaseError``."""
    name = _check_top(doc, "dpm", ("dpm",))
    d = _check_table(doc.get("dpm", {}), DPM_KEYS, "dpm")
    return name, _resolve_dpm(d, "dpm")


def validate_sweep(doc: Any) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """``(name, [sweep] table, per-run [dpm] table)`` of a ``kind = "sweep"`` document."""
    name = _check_top(doc, "sweep", ("sweep", "dpm"))
    if "sweep" not in doc:
        raise CaseError(
            "sweep", None, "a [sweep] table with size_ratios and density_ratios is required"
        )
    sw = _check_table(doc["sweep"], SWEEP_KEYS, "sweep")
    for k in ("size_ratios", "density_ratios"):
        if sw[k] is None:
            raise CaseError(f"sweep.{k}", None, "is required: a list of numbers in [0.2, 5]")
    d = _check_table(doc.get("dpm", {}), DPM_KEYS, "dpm", skip=("size_ratio", "density_ratio"))
    d["size_ratio"] = None
    d = _resolve_dpm(d, "dpm")
    for s in sw["size_ratios"]:
        for r in sw["density_ratios"]:
            _check_mixture({**d, "size_ratio": s, "density_ratio": r}, "dpm")
    if sw["workers"] is None:
        sw["workers"] = max(1, (os.cpu_count() or 1) // d["threads"])
    return name, sw, d
