"""What a particle run stores: the names of its measured series, and its JSON (strict, written
atomically). The HDF5/XDMF files are written by ``dgseg.io.xdmf.ParticleSeriesWriter``."""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any

import h5py
import numpy as np

from ..interrupt import deferred
from ..io.xdmf import atomic_write_text

SERIES = (
    "time",
    "com_1",
    "com_2",
    "com_bulk",
    "D_com",
    "velocity_x",
    "kinetic_energy",
    "max_overlap",
)


def read_series(h5path: pathlib.Path) -> dict[str, np.ndarray]:
    with h5py.File(h5path, "r") as f:
        return {k: f[k][()] for k in SERIES if k in f}


def jsonable(obj: Any) -> Any:
    """NaN/inf become null and numpy scalars plain numbers, so the file is strict JSON."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: pathlib.Path, data: dict[str, Any]) -> None:
    """Write ``data`` as strict JSON through a renamed temporary file, signals held."""
    text = json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n"
    with deferred():
        atomic_write_text(path, text)
