"""Smooth solutions: observed order p + 1 for p = 0..3 (issue 2).

Problem: the column ``phi_t - (S F(phi))_z = 0`` from a smooth, normally graded profile
``phi(0, z) = sigma((z - 0.3) / 0.4)`` (0 below z = 0.3, 1 above z = 0.7, C-infinity between).
``-S F'`` increases with phi, so the data spread as a smooth expansion and never break; the flat
ends reach the walls only at t = min(0.3 k / S, 0.3 / S), after t_end = 0.15.  The exact solution
follows the characteristics ``z = xi + t c(phi(0, xi))``, ``c = -S F'`` (REFERENCE.md section 2),
solved for xi by bisection (z(xi) is increasing).
"""

import numpy as np
import pytest
from conftest import column_case, l1_error_column, observed_orders

import dgseg
from dgseg.physics import SegregationFlux

S, K, T_END = 1.0, 2.0, 0.15


def sigma(x):
    x = np.clip(x, 0.0, 1.0)
    with np.errstate(divide="ignore", over="ignore"):
        f = np.where(x > 0, np.exp(-1.0 / np.where(x > 0, x, 1.0)), 0.0)
        g = np.where(x < 1, np.exp(-1.0 / np.where(x < 1, 1.0 - x, 1.0)), 0.0)
    return f / (f + g)


def phi_initial(z):
    return sigma((np.asarray(z) - 0.3) / 0.4)


def exact(z, t=T_END):
    c = lambda phi: -S * SegregationFlux(K).dF(phi)  # noqa: E731
    lo = np.full_like(z, -1.0)
    hi = np.full_like(z, 2.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        zz = mid + t * c(phi_initial(mid))
        lo = np.where(zz < z, mid, lo)
        hi = np.where(zz >= z, mid, hi)
    return phi_initial(0.5 * (lo + hi))


def smooth_run(order, nz, cfl):
    case = column_case(
        mixture__size_ratio=K,
        mesh__nz=nz,
        solver__order=order,
        solver__limiter="bounds",
        solver__cfl=cfl,
        time__end=T_END,
    )
    # the case format has no smooth initial profile; set it through the Python API
    from dgseg.dg.timestepping import integrate
    from dgseg.solve import build_semidiscretisation, make_limiter, project_initial

    semi = build_semidiscretisation(case)
    U0 = project_initial(semi, phi_initial)
    st = integrate(
        U0, 0.0, T_END, cfl * semi.stable_dt(), semi.rhs, make_limiter(case, semi), "ssprk3"
    )
    return dgseg.Result({}, st.U, semi, case)


@pytest.mark.parametrize(
    "order, meshes, cfl",
    [
        (0, [40, 80, 160, 320], 0.9),
        (1, [20, 40, 80, 160], 0.9),
        (2, [10, 20, 40, 80], 0.9),
        (3, [10, 20, 40, 80], 0.3),
    ],
)
def test_observed_order_p_plus_1(order, meshes, cfl):
    """L1 errors fall with observed order >= p + 1 - 0.25 on the finest pair.

    For p = 3 the step is reduced (cfl 0.3) so that the third-order time error stays below the
    fourth-order space error on these meshes.
    """
    errs = [l1_error_column(smooth_run(order, n, cfl), exact) for n in meshes]
    orders = observed_orders([1 / n for n in meshes], errs)
    print(order, errs, orders)
    assert np.all(np.diff(errs) < 0)
    assert orders[-1] > order + 1 - 0.25, orders
