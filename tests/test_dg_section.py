"""Scene xz: the steady state of homogeneous inflow against the exact solution (issue 2).

Figure 2(a) parameters (s = 1.26, r = 0.5, a = 3, S = 1.5, phi0 = 0.6) on a domain of length
1.4 (x_s = 0.933), linear shear alpha = 0 and 0.5.  Oracle: ``dgseg.exact.HomogeneousInflow``
mapped to z with TBT14 (3.10).
"""

import numpy as np
import pytest
from conftest import observed_orders, section_case

import dgseg
from dgseg.exact import HomogeneousInflow, field_xz
from dgseg.physics import LinearShear, SegregationFlux


def steady(alpha, nx, nz, order=1):
    case = section_case(flow__alpha=alpha, mesh__nx=nx, mesh__nz=nz, solver__order=order)
    res = dgseg.run(case, write=False, quiet=True)
    return case, res


def exact_solution(case):
    return HomogeneousInflow(case.S, SegregationFlux(case.k), case.inflow.phi0)


def l1_error(case, res, n=6, solution=None):
    """int |phi_h - phi| dx dz with n x n midpoints per element (exact field is discontinuous)."""
    semi = res.semi
    s = (np.arange(n) + 0.5) / n
    x = (semi.x0[:, None] + semi.hx * s).ravel()
    z = (semi.z0[:, None] + semi.hz * s).ravel()
    X, Z = np.meshgrid(x, z)
    sol = solution or exact_solution(case)
    ex = field_xz(X, Z, sol, LinearShear(case.flow.alpha))
    return float(np.abs(res.phi_at_points(X, Z) - ex).mean() * semi.length)


def crossings_in_z(res, x, level, z):
    phi = res.phi_at_points(np.full_like(z, x), z)
    s = np.sign(phi - level)
    idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
    return z[idx] + (level - phi[idx]) * (z[idx + 1] - z[idx]) / (phi[idx + 1] - phi[idx])


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_steady_shocks_on_exact_lines(alpha):
    """psi1, psi2 (before x_s) and psi3 = phi0 (after) within one element height, x_s within
    one element length (from the intersection of the fitted numerical shock lines)."""
    nx, nz = 56, 40
    case, res = steady(alpha, nx, nz)
    assert res.summary["steady"], res.summary["steady_rate"]
    sol = exact_solution(case)
    vel = LinearShear(alpha)
    hx, hz = case.mesh.length / nx, 1.0 / nz
    phi0 = case.inflow.phi0
    z = np.linspace(0.5 * hz, 1 - 0.5 * hz, 3000)
    xs_before = np.linspace(0.15, 0.8, 12) * sol.x_s
    p1, p2 = [], []
    for x in xs_before:
        low = crossings_in_z(res, x, 0.5 * (1 + phi0), z)
        up = crossings_in_z(res, x, 0.5 * phi0, z)
        assert low.size == 1 and up.size == 1
        assert abs(low[0] - vel.z_of_psi(sol.psi1(x))) < hz
        assert abs(up[0] - vel.z_of_psi(sol.psi2(x))) < hz
        p1.append(vel.psi(low[0]))
        p2.append(vel.psi(up[0]))
    # triple point: where the straight fits of psi1(x) and psi2(x) meet
    a1 = np.polyfit(xs_before, p1, 1)
    a2 = np.polyfit(xs_before, p2, 1)
    x_s = (a2[1] - a1[1]) / (a1[0] - a2[0])
    assert abs(x_s - sol.x_s) < hx
    for x in np.linspace(1.1 * sol.x_s, case.mesh.length - hx, 5):
        iface = crossings_in_z(res, x, 0.5, z)
        assert iface.size == 1 and abs(iface[0] - vel.z_of_psi(phi0)) < hz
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
        case, res = steady(alpha, nx, nz)
        errs.append(l1_error(case, res))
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
    return l1_error(case, res, solution=sol)
