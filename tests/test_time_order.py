"""Observed orders in time of the SSP Runge-Kutta integrators (``dg.timestepping``).

The space discretisation is frozen (a p = 1 column, 20 elements, no limiter) and each scheme's
final state is compared with a reference of the same ODE taken with a 1/64 smaller step.  The
initial profile 0.8 -> 0.95 from the surface to the base is decreasing in z inside the range
where F' < 0 (k = 1), so every Godunov face flux stays on one smooth branch (the upwind state
is the lower one) and the ODE is smooth over the short run: the error of a scheme of order q
then falls like dt^q.  Wrong stage weights in the Shu-Osher table break the order conditions
(for ssprk3, b . c^2 = 1/3 involves the nonlinearity, which is why the flux is nonlinear here).
"""

from __future__ import annotations

import numpy as np
import pytest

import dgseg
from dgseg.dg.fields import project_initial
from dgseg.dg.timestepping import integrate
from dgseg.problems import observed_orders
from dgseg.runs.compose import build_semidiscretisation

T = 0.1


def _final(semi, U0, dt: float, scheme: str) -> np.ndarray:
    return integrate(U0, 0.0, T, dt, semi.rhs, lambda U: 0, scheme).U


@pytest.mark.parametrize("scheme, order", [("euler", 1), ("ssprk2", 2), ("ssprk3", 3)])
def test_observed_order_in_time(scheme, order):
    case = dgseg.Case.from_dict(
        {
            "name": "time-order",
            "scene": "z",
            "mixture": {"flux": "gray-thornton", "size_ratio": 1.0},
            "flow": {"S": 1.0},
            "initial": {"phi": 0.5},
            "mesh": {"nz": 20},
            "solver": {"order": 1, "limiter": "none"},
            "time": {"end": T},
        }
    )
    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, lambda z: 0.95 - 0.15 * np.sin(0.5 * np.pi * z) ** 2)
    dts = T / np.array([40, 80, 160, 320])
    ref = _final(semi, U0, dts[-1] / 64, "ssprk3")
    err = [np.abs(_final(semi, U0, dt, scheme) - ref).max() for dt in dts]
    p = observed_orders(dts, err)
    # measured: 1.09/1.04/1.02, 2.06/2.03/2.01, 3.06/3.03/3.01; a wrong weight loses an order
    assert np.all(np.abs(p - order) < 0.15), (scheme, err, p)
