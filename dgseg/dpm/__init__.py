"""The particle check of section 4: a linear spring-dashpot DEM chute, D_com and the sweep.

Public entry points (called by the CLI):

- ``run_dpm_case(doc, outdir, *, force=False, quiet=False) -> dict``  (``kind = "dpm"``)
- ``run_sweep_case(doc, outdir, *, force=False, quiet=False, scheduler=None) -> dict``
  (``kind = "sweep"``)
- ``DPM_KEYS``, ``SWEEP_KEYS``: the case keys with defaults (docs/case-format-dpm.md)
- ``BlowUp``: raised (after the outputs are written) when an integration fails

They are loaded on first use (module ``__getattr__``): ``dgseg.case`` validates particle cases
with ``dgseg.dpm.params``, which must not pull in the numba kernels, dask or h5py.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> the submodule that defines it
_WHERE = {
    "BlowUp": "system",
    "DPM_KEYS": "params",
    "SWEEP_KEYS": "params",
    "run_dpm_case": "run",
    "run_sweep_case": "sweep",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])


__all__ = ["BlowUp", "DPM_KEYS", "SWEEP_KEYS", "run_dpm_case", "run_sweep_case"]
