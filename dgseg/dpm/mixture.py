"""The bidisperse mixture of the paper's section 4.1: diameters, densities and particle counts
(eq. 4.2), in units of mean diameter 1 and mean density ``RHO_M`` (docs/equations.md section 4).
Plain Python, so that case validation can count particles without loading the numba kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RHO_M = 6.0 / math.pi


@dataclass(frozen=True)
class Mixture:
    """Diameters, densities and counts of the bidisperse fill (section 4.1, eq. 4.2)."""

    d1: float
    d2: float
    rho1: float
    rho2: float
    n1: int
    n2: int

    @classmethod
    def paper(cls, size_ratio: float, density_ratio: float, phi: float, volume: float):
        s, r = size_ratio, density_ratio
        d1 = 1.0 / (phi + (1.0 - phi) * s)
        rho1 = RHO_M / (phi + (1.0 - phi) * r)
        n1 = int(phi * volume / d1**3)
        n2 = int((1.0 - phi) * volume / (s * d1) ** 3)
        return cls(d1, s * d1, rho1, r * rho1, n1, n2)

    @property
    def m1(self) -> float:
        return self.rho1 * math.pi / 6.0 * self.d1**3

    @property
    def m2(self) -> float:
        return self.rho2 * math.pi / 6.0 * self.d2**3
