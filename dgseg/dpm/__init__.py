"""The particle check of section 4: a linear spring-dashpot DEM chute, D_com and the sweep.

Public entry points (called by the CLI):

- ``run_dpm_case(doc, outdir, *, force=False, quiet=False) -> dict``  (``kind = "dpm"``)
- ``run_sweep_case(doc, outdir, *, force=False, quiet=False, scheduler=None) -> dict``
  (``kind = "sweep"``)
- ``DPM_KEYS``, ``SWEEP_KEYS``: the case keys with defaults (docs/case-format-dpm.md)
- ``BlowUp``: raised (after the outputs are written) when an integration fails
"""

from .params import DPM_KEYS, SWEEP_KEYS
from .run import run_dpm_case
from .system import BlowUp


def run_sweep_case(doc, outdir, *, force=False, quiet=False, scheduler=None):
    from .sweep import run_sweep_case as _run

    return _run(doc, outdir, force=force, quiet=quiet, scheduler=scheduler)


__all__ = ["BlowUp", "DPM_KEYS", "SWEEP_KEYS", "run_dpm_case", "run_sweep_case"]
