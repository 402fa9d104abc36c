"""Scene xz: the steady state of homogeneous inflow against the exact solution (issue 2).

``dgseg.problems``' steady section: figure 2(a) parameters (s = 1.26, r = 0.5, a = 3, S = 1.5,
phi0 = 0.6) on a domain of length 1.4 (x_s = 0.933), linear shear alpha = 0 and 0.5.  Oracle:
``dgseg.exact.HomogeneousInflow`` mapped to z with TBT14 (3.10).
"""

import numpy as np
import pytest

import dgseg
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.problems import (
    crossings_in_z,
    l1_error_section,
    observed_orders,
    section_case,
    section_shock_lines,
    section_steady,
)


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_steady_shocks_on_exact_lines(alpha):
    """psi1, psi2 (before x_s) within 0.45 hz and psi3 = phi0 (after) within 0.3 hz, x_s within
    0.55 hx (from the intersection of the fitted numerical shock lines).  Measured: 0.31 hz,
    0.17 hz and 0.38 hx at most over both alphas."""
    nx, nz = 56, 40
    case, res = section_steady(alpha, nx, nz)
    assert res.summary["steady"], res.summary["steady_rate"]
    lines = section_shock_lines(case, res)
    hx, hz = lines["hx"], lines["hz"]
    for low, up, z1, z2 in zip(lines["low"], lines["up"], lines["z1"], lines["z2"], strict=True):
        assert low.size == 1 and up.size == 1
        assert abs(low[0] - z1) < 0.45 * hz
        assert abs(up[0] - z2) < 0.45 * hz
    # triple point: where the straight fits of psi1(x) and psi2(x) meet
    assert abs(lines["x_s"] - lines["x_s_exact"]) < 0.55 * hx
    for iface in lines["interface"]:
        assert iface.size == 1 and abs(iface[0] - lines["z3"]) < 0.3 * hz
    assert res.summary["mass_balance"] < 1e-12
    assert res.summary["phi_min"] >= -1e-14 and res.summary["phi_max"] <= 1 + 1e-14


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_steady_l1_error_falls_under_refinement(alpha):
    """L1 error of the steady state on 14x10, 28x20, 56x40: decreasing, observed order > 0.6,
    below 0.02 on 56x40 (measured 0.0107 for alpha = 0 and 0.0130 for alpha = 0.5; the shocks,
    smeared over about one element, cost about h x jump x shock length ~ 0.02 x 0.5 x 2.5)."""
    meshes = [(14, 10), (28, 20), (56, 40)]
    errs = []
    for nx, nz in meshes:
        case, res = section_steady(alpha, nx, nz)
        errs.append(l1_error_section(case, res))
    orders = observed_orders([1 / nz for _, nz in meshes], errs)
    assert np.all(np.diff(errs) < 0)
    assert orders.min() > 0.6, orders
    assert errs[-1] < 0.02, errs


def graded_steady(nx, nz, k_size=1.26):
    case = section_case(
        inflow__kind="normally-graded",
        flow__alpha=0.5,
        mixture__size_ratio=k_size,
        mesh__length=2.5,
        mesh__nx=nx,
        mesh__nz=nz,
        time__end=10.0,
    )
    return case, dgseg.run(case, write=False, quiet=True)


def test_graded_inflow_k2_steady_state():
    """Normally graded inflow with k = s^a = 2.0004 (figure 2(c) parameters, alpha = 0.5, so
    that u > 0 at the base and the steady state is reached in t ~ 7), smooth limiter: the base and
    surface shocks that bound the expansion fan, and the interface after full segregation,
    within one element of the exact lines; L1 error below 0.06 on 50 x 30 and falling under
    refinement (25 x 15, 50 x 30, 100 x 60) with observed order > 0.6."""
    from dgseg.exact import GradedInflow

    errs = []
    for nx, nz in [(25, 15), (50, 30), (100, 60)]:
        case, res = graded_steady(nx, nz)
        assert res.summary["steady"]
        errs.append(l1_error_graded(case, res))
        if nx != 50:
            continue
        sol = GradedInflow(case.S, SegregationFlux(case.k), case.inflow.phi0)
        vel = LinearShear(0.5)
        hz = 1.0 / nz
        z = np.linspace(0.5 * hz, 1 - 0.5 * hz, 3000)
        for x in np.linspace(0.3, case.mesh.length - 0.2, 12):
            for name, psi in sol.shocks(np.array(x)).items():
                if not np.isfinite(psi):
                    continue
                zs = float(vel.z_of_psi(psi))
                if not 1.5 * hz < zs < 1 - 1.5 * hz:  # a shock just born at a wall
                    continue
                below = sol.phi(x, vel.psi(max(zs - 1e-6, 0.0)))
                above = sol.phi(x, vel.psi(min(zs + 1e-6, 1.0)))
                if abs(below - above) < 0.3:  # a weak shock is smeared, not located
                    continue
                cross = crossings_in_z(res, x, 0.5 * (below + above), z)
                assert cross.size >= 1, (name, x)
                assert np.min(np.abs(cross - zs)) < hz, (name, x, zs, cross)
    # measured 0.097, 0.045, 0.026 (orders 1.1, 0.8): shocks cost O(h) in L1
    assert errs[1] < 0.06
    assert observed_orders([1 / 15, 1 / 30, 1 / 60], errs).min() > 0.6


def l1_error_graded(case, res):
    from dgseg.exact import GradedInflow

    sol = GradedInflow(case.S, SegregationFlux(case.k), case.inflow.phi0)
    return l1_error_section(case, res, solution=sol)
