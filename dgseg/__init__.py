"""dgseg: size and density segregation in granular chute flows.

Upwind discontinuous Galerkin solver for the mixture theory of Tunuguntla, Bokhove & Thornton
(2014), its exact solutions, and a spring-dashpot particle model to check the no-segregation line.

The public names are loaded on first use (PEP 562), so that ``import dgseg.cli`` runs only the
standard library before the command has installed its signal handlers: a Ctrl-C during the
imports of numpy, scikit-fem and numba then ends the run cleanly instead of printing a traceback.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> the module (relative to this package) that defines it
_EXPORTS: dict[str, str] = {
    "Case": ".case",
    "CaseError": ".errors",
    "Result": ".io.outputs",
    "run": ".api",
    "run_case": ".api",
}

__all__ = ["Case", "CaseError", "Result", "run", "run_case", "__version__"]

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (start-up time)
if TYPE_CHECKING:  # for type checkers and editors; never executed
    from .api import run, run_case
    from .case import Case
    from .errors import CaseError
    from .io.outputs import Result


def __getattr__(name: str) -> object:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
        globals()[name] = value  # later look-ups do not come back here
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
