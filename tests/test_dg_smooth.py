"""Smooth solutions: observed order p + 1 for p = 0..3 (issue 2).

Problem: ``dgseg.problems``' smooth column, ``phi_t - (S F(phi))_z = 0`` from a smooth, normally
graded profile ``phi(0, z) = sigma((z - 0.3) / 0.4)`` (0 below z = 0.3, 1 above z = 0.7,
C-infinity between).  ``-S F'`` increases with phi, so the data spread as a smooth expansion and
never break; the flat ends reach the walls only at t = min(0.3 k / S, 0.3 / S), after t_end =
0.15.  The exact solution (``dgseg.problems.smooth_exact``) follows the characteristics
``z = xi + t c(phi(0, xi))``, ``c = -S F'`` (docs/equations.md section 2), solved for xi by
bisection (z(xi) is increasing).
"""

import numpy as np
import pytest

from dgseg.problems import (
    SMOOTH_SEQUENCES,
    l1_error_column,
    observed_orders,
    smooth_exact,
    smooth_run,
)


@pytest.mark.parametrize("order, meshes, cfl", SMOOTH_SEQUENCES)
def test_observed_order_p_plus_1(order, meshes, cfl):
    """L1 errors fall with observed order >= p + 1 - 0.25 on the finest pair.

    For p = 3 the step is reduced (cfl 0.3) so that the third-order time error stays below the
    fourth-order space error on these meshes.
    """
    errs = [l1_error_column(smooth_run(order, n, cfl), smooth_exact) for n in meshes]
    orders = observed_orders([1 / n for n in meshes], errs)
    print(order, errs, orders)
    assert np.all(np.diff(errs) < 0)
    assert orders[-1] > order + 1 - 0.25, orders
