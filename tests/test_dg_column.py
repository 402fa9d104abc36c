"""Scene z: the x-independent column against the exact solution (issue 2).

The problem and its oracle are ``dgseg.problems``' uniform column: ``dgseg.exact.column_solution``
/ ``column_shocks`` (docs/equations.md section 2, column form: lower shock z1 = S phi0 t / D,
upper z2 = 1 - S (1 - phi0) t / D, D = phi0 + (1-phi0) k).
"""

import numpy as np
import pytest

from dgseg.exact import column_solution
from dgseg.physics import SegregationFlux
from dgseg.problems import (
    column_run,
    column_shock_heights,
    crossing,
    l1_error_column,
    observed_orders,
)


@pytest.mark.parametrize("phi0", [0.5, 0.1])
@pytest.mark.parametrize("k", [1.0, 2.0, 0.125])
@pytest.mark.parametrize("order", [0, 1])
def test_column_shocks_speeds_and_final_state(phi0, k, order):
    """Both shocks within 0.2 h of the exact heights at two times (measured at most 0.075 h over
    the twelve set-ups; a 3 % error in a shock speed moves the upper shock by 1.9 h or more),
    full segregation with the interface at z = phi0 afterwards, mass to
    round-off and 0 <= phi <= 1."""
    S, nz = 1.0, 100
    h = 1.0 / nz
    D = phi0 + (1 - phi0) * k
    t_s = D / S
    z = np.linspace(0.5 * h, 1 - 0.5 * h, 4000)
    for frac in (0.3, 0.7):
        t = frac * t_s
        res, low, up, exact = column_shock_heights(k, phi0, nz, order, t, z, S)
        assert low.size == 1 and up.size == 1
        assert abs(low[0] - exact["psi1"]) < 0.2 * h
        assert abs(up[0] - exact["psi2"]) < 0.2 * h
        assert res.summary["mass_balance"] < 1e-13
        assert res.summary["phi_min"] >= -1e-14 and res.summary["phi_max"] <= 1 + 1e-14
    res = column_run(k, phi0, nz, order, 3.0 * t_s, S)
    phi = res.phi_at_points(None, z)
    iface = crossing(z, phi, 0.5)
    assert iface.size == 1 and abs(iface[0] - phi0) < h
    below, above = phi[z < phi0 - 2 * h], phi[z > phi0 + 2 * h]
    assert np.all(below > 1 - 1e-6) and np.all(above < 1e-6)


@pytest.mark.parametrize("order", [0, 1, 2])
def test_column_l1_error_falls_under_refinement(order):
    """L1 error at t = 0.6 t_s for nz = 25 .. 200: decreasing, observed order near 1 (shocks)."""
    phi0, k, S = 0.3, 2.0, 1.0
    flux = SegregationFlux(k)
    t = 0.6 * (phi0 + (1 - phi0) * k) / S
    ns = [25, 50, 100, 200]
    errs = []
    for nz in ns:
        res = column_run(k, phi0, nz, order, t, S)
        errs.append(l1_error_column(res, lambda z: column_solution(t, z, S, flux, phi0)))
    orders = observed_orders([1 / n for n in ns], errs)
    assert np.all(np.diff(errs) < 0)
    # a shock smeared over O(1) elements costs O(h) in L1: order 1 for every p
    assert orders.min() > 0.7, orders


@pytest.mark.parametrize("S", [1.0, -1.0])
def test_column_reversed_segregation(S):
    """S < 0 (s^a < r): species 1 rises, the interface sits at z = 1 - phi0."""
    phi0, k, nz = 0.3, 2.0, 80
    h = 1 / nz
    flux = SegregationFlux(k)
    t = 1.5 * (phi0 + (1 - phi0) * k)
    res = column_run(k, phi0, nz, 1, t, S)
    z = np.linspace(0.5 * h, 1 - 0.5 * h, 2000)
    phi = res.phi_at_points(None, z)
    exact = column_solution(t, z, S, flux, phi0)
    assert np.mean(np.abs(phi - exact)) < 2 * h
    iface = crossing(z, phi, 0.5)
    assert abs(iface[0] - (phi0 if S > 0 else 1 - phi0)) < h
