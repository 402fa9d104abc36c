"""dgseg: size and density segregation in granular chute flows.

Upwind discontinuous Galerkin solver for the mixture theory of Tunuguntla, Bokhove & Thornton
(2014), its exact solutions, and a spring-dashpot particle model to check the no-segregation line.
"""

__version__ = "0.1.0"

from .api import run, run_case  # noqa: E402
from .case import Case  # noqa: E402
from .errors import CaseError  # noqa: E402
from .io.outputs import Result  # noqa: E402

__all__ = ["Case", "CaseError", "Result", "run", "run_case", "__version__"]
