"""Measurements on the chute: centres of mass, D_com, steady state and its time average."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def measure(sim) -> dict[str, float]:
    """Volume-weighted (R^3) centres of mass in z (from the base top z = 0) of species 1, 2 and
    the bulk, D_com = (COM_2 - COM_B)/COM_B, mean downslope velocity, kinetic energy per
    flowing particle, and the largest overlap (fraction of the smaller diameter) since the last
    measurement."""
    nf = sim.nflow
    z = sim.x[:nf, 2]
    wgt = sim.rad[:nf] ** 3
    sp = sim.sp[:nf]
    out = {}
    for label, sel in (("com_1", sp == 1), ("com_2", sp == 2), ("com_bulk", slice(None))):
        ws = wgt[sel]
        out[label] = float(np.dot(ws, z[sel]) / ws.sum()) if ws.size else float("nan")
    out["D_com"] = (out["com_2"] - out["com_bulk"]) / out["com_bulk"]
    out["velocity_x"] = float(np.mean(sim.v[:nf, 0]))
    out["kinetic_energy"] = sim.kinetic_energy() / nf
    out["max_overlap"] = float(sim.max_overlap_seen)
    return out


@dataclass
class SteadyResult:
    steady: bool
    start: float  # first time of the part averaged over
    mean: float
    error: float  # standard error of the mean (block averages)
    drift: float  # linear-fit change of the series over the part averaged
    n: int


def block_error(y: np.ndarray, nblocks: int = 10) -> float:
    """Standard error of the mean of a correlated series from ``nblocks`` block means."""
    y = np.asarray(y, dtype=float)
    nb = min(nblocks, y.size // 2)
    if nb < 2:
        return float("nan")
    blocks = np.array_split(y[: (y.size // nb) * nb], nb)
    means = np.array([b.mean() for b in blocks])
    return float(means.std(ddof=1) / np.sqrt(nb))


def _drift(t: np.ndarray, y: np.ndarray) -> float:
    if t.size < 2 or t[-1] == t[0]:
        return float("inf")
    slope = np.polyfit(t, y, 1)[0]
    return float(abs(slope) * (t[-1] - t[0]))


def steady_average(t, y, window: float, tol: float) -> SteadyResult:
    """Time average of ``y`` over its steady tail.

    The steady part is the longest tail ``[t_s, t_end]`` of at least ``window`` time units over
    which a least-squares line changes by less than ``tol``; if no tail qualifies the series is
    not steady and the last ``window`` is averaged (``steady = False``).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 4:
        m = float(np.mean(y)) if y.size else float("nan")
        return SteadyResult(
            False,
            float(t[0]) if t.size else float("nan"),
            m,
            float("nan"),
            float("inf"),
            int(y.size),
        )
    latest = t[-1] - window
    for k in range(t.size):
        if t[k] > latest + 1e-12:
            break
        seg = slice(k, None)
        d = _drift(t[seg], y[seg])
        if d < tol:
            return SteadyResult(
                True, float(t[k]), float(y[seg].mean()), block_error(y[seg]), d, int(t.size - k)
            )
    k = int(np.searchsorted(t, latest - 1e-12))
    seg = slice(min(k, t.size - 4), None)
    return SteadyResult(
        False,
        float(t[seg][0]),
        float(y[seg].mean()),
        block_error(y[seg]),
        _drift(t[seg], y[seg]),
        int(y[seg].size),
    )
