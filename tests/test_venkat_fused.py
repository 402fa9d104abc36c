"""``solver.limiter = "venkat_fused"``: the smooth limiter and the bounds limiter in one pass
(``limiters.venkat_bounds_limiter_2d``).  At p = 1 on the numba backend it must equal the two
reference limiters (numpy ``venkat`` then ``bounds``) to round-off and keep what they keep
(means, [0, 1] at the check points); at p >= 2 it is ``venkat`` bit for bit; and a whole run
of the slipping figure-2 section reaches the same steady state."""

import numpy as np
import pytest

from dgseg.dg.limiters import (
    _convex_check_points,
    bounds_limiter,
    venkat_bounds_limiter_2d,
    venkat_limiter_2d,
)
from dgseg.dg.semidiscretisation import Section2D
from dgseg.dg.tables import tables_2d
from dgseg.physics import LinearShear, SegregationFlux
from dgseg.problems import section_error


def _section(p, nx, nz):
    phi_in = lambda z: 0.2 + 0.6 * np.asarray(z)  # noqa: E731
    return Section2D(
        tables_2d(p), nx, nz, 1.7, SegregationFlux(2.0004), LinearShear(0.3), phi_in, S=1.5
    )


def _states(shape, t, seed):
    """Random coefficients partly outside [0, 1], flat elements at exactly 0 and 1 and at 1
    to round-off (the bulk of a segregated section), and some smooth ones."""
    rng = np.random.default_rng(seed)
    nb = t.nb
    U = rng.uniform(-0.3, 1.3, size=(*shape, nb))
    m = U @ t.mean
    U -= (m - np.clip(m, 0.05, 0.95))[..., None] * t.one  # admissible means: a limiter keeps them
    flat = rng.random(shape)
    U[flat < 0.2] = 0.0
    U[(flat >= 0.2) & (flat < 0.4)] = 1.0
    near = (flat >= 0.4) & (flat < 0.55)
    U[near] = 1.0 - rng.uniform(0.0, 3e-16, size=(int(near.sum()), nb))
    U[::2, ::3] = 0.5 + 0.01 * U[::2, ::3]
    return U


@pytest.mark.parametrize("shape", [(9, 13), (1, 5), (4, 1)])
@pytest.mark.parametrize("K", [1.0, 5.0])
def test_p1_fused_equals_venkat_then_bounds_to_roundoff(shape, K):
    nz, nx = shape
    semi = _section(1, nx, nz)
    t = semi.tables
    assert _convex_check_points(t)
    im = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)
    changed = 0
    for seed in range(4):
        U = _states(semi.shape[:2], t, seed)
        A, B = U.copy(), U.copy()
        venkat_limiter_2d(A, t, semi.hx, semi.hz, K, im, backend="numpy")
        bounds_limiter(A, t, backend="numpy")
        n = venkat_bounds_limiter_2d(B, t, semi.hx, semi.hz, K, im, backend="numba")
        changed += n
        assert np.max(np.abs(B - A)) < 1e-13
        np.testing.assert_allclose(B @ t.mean, U @ t.mean, rtol=0, atol=1e-15)
        vals = B @ t.Vc.T
        assert vals.min() >= -1e-15 and vals.max() <= 1.0 + 1e-15  # as the reference
        # the flat elements (exactly 0 or 1, no slope to limit) are left as they were
        flat = np.all(U == 0.0, axis=-1) | np.all(U == 1.0, axis=-1)
        assert np.array_equal(B[flat], U[flat])
    assert changed > 0


@pytest.mark.parametrize("p", [2, 3])
def test_higher_orders_are_venkat_bit_for_bit(p):
    semi = _section(p, 13, 9)
    t = semi.tables
    assert not _convex_check_points(t)
    im = (semi.ghost_west[:, 0, :] * t.wf).sum(axis=-1)
    U = _states(semi.shape[:2], t, 7)
    A, B = U.copy(), U.copy()
    na = venkat_limiter_2d(A, t, semi.hx, semi.hz, 5.0, im) + bounds_limiter(A, t)
    nb = venkat_bounds_limiter_2d(B, t, semi.hx, semi.hz, 5.0, im)
    assert na == nb and np.array_equal(A, B)


def test_section_run_reaches_the_same_steady_state():
    """The slipping figure-2 section, 40 x 20, p = 1: the same steady state as ``venkat``."""
    ra, la = section_error(1, "venkat", nx=40, nz=20)
    rb, lb = section_error(1, "venkat_fused", nx=40, nz=20)
    assert ra.summary["steady"] and rb.summary["steady"]
    assert abs(ra.summary["steps"] - rb.summary["steps"]) <= 0.02 * ra.summary["steps"]
    assert abs(la - lb) <= 1e-6 * la
    assert np.max(np.abs(ra.U - rb.U)) < 1e-6
    assert rb.summary["phi_min"] >= -1e-15 and rb.summary["phi_max"] <= 1.0  # as venkat
    assert rb.summary["mass_balance"] < 1e-12
