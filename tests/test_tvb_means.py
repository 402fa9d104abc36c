"""The TVB limiter keeps cell means (not only to round-off with a drift): a limited element's
mean is put back after the update (``limiters`` docstring, ``tvb``), so means at 1 fed by the
top wall no longer creep above 1; and a mean that leaves [0, 1] by round-off is reported as
such, not as a time step above the stable limit (``callbacks.admissibility_check``)."""

import numpy as np
import pytest

import dgseg
from dgseg.dg.callbacks import admissibility_check
from dgseg.dg.limiters import tvb_limiter_1d, tvb_limiter_2d
from dgseg.dg.tables import tables_1d, tables_2d
from dgseg.problems import column_case


def _near_one_state(shape, nb, one, lin, seed):
    """Elements with means at or just below 1 (and some at 0) and moments that TVB limits."""
    rng = np.random.default_rng(seed)
    m = 1.0 - rng.integers(0, 4, size=shape) * 1.1102230246251565e-16
    m[rng.random(shape) < 0.2] = 0.0
    s = rng.uniform(-1e-3, 1e-3, size=shape)
    U = m[..., None] * one + s[..., None] * lin
    return U + rng.uniform(-1e-9, 1e-9, size=(*shape, nb)) * (m[..., None] > 0)


#: one ulp above 1.  A mean is a dot product, and its last bit depends on the order and the
#: fused multiply-adds of the code that forms it (the numba kernels compile for the host CPU,
#: the BLAS behind ``@`` picks its kernels per CPU and array shape), so the means these tests
#: form with ``@`` may sit an ulp from the ones the limiter formed and restored.
ULP1 = 2.220446049250313e-16


def _start(U, t):
    """The state with its means (moved by the noise) put back below 1 and checked."""
    m = np.minimum(U @ t.mean, 1.0 - 2.3e-16)
    for _ in range(3):
        U += (m - U @ t.mean)[..., None] * t.one
    assert (U @ t.mean).max() <= 1.0 + ULP1
    return U


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("p", [1, 2, 3])
def test_tvb_keeps_the_limited_means_in_the_unit_interval(backend, p):
    t = tables_1d(p)
    t2 = tables_2d(p)
    worst = []
    for seed in range(5):
        U = _start(_near_one_state((400,), t.nb, t.one, t.lin, seed), t)
        for _ in range(50):  # the stages of a run apply it again and again
            assert tvb_limiter_1d(U, t, 0.01, 0.0, backend=backend) > 0
        worst.append((U @ t.mean).max() - 1.0)
        U2 = _start(_near_one_state((20, 30), t2.nb, t2.one, t2.lin_x + t2.lin_z, seed), t2)
        im = np.full(20, 1.0)
        for _ in range(50):
            tvb_limiter_2d(U2, t2, 0.02, 0.05, 0.0, im, backend=backend)
        worst.append((U2 @ t2.mean).max() - 1.0)
        assert (U2 @ t2.mean).min() >= -1e-15
    # without the restored means 50 applications push some above 1 by 1.1e-14 (50 ulps, p = 1
    # in 2-D, numpy backend); with them at most the ulp of how the mean is formed (ULP1) is left
    assert max(worst) <= 2 * ULP1, worst


def test_graded_column_with_tvb_keeps_means_in_the_unit_interval():
    """The run that stopped at t = 0.24 (nz = 3200, p = 1, TVB) with means 1 + 1e-10."""
    case = column_case(
        mesh__nz=3200,
        solver__order=1,
        solver__limiter="tvb",
        initial__kind="normally-graded",
        initial__phi=0.5,
        time__end=0.3,
    )
    res = dgseg.run(case, write=False, quiet=True)
    m = res.U @ res.semi.tables.mean
    assert res.summary["status"] == "completed"
    assert res.summary["final_time"] == pytest.approx(0.3)
    # the run stopped with means 1 + 1e-10; what is left is the round-off of forming a mean
    assert m.min() >= -1e-15 and m.max() <= 1.0 + 2 * ULP1


def test_a_roundoff_excursion_is_not_blamed_on_the_time_step():
    check = admissibility_check(lambda U: U, "tvb")
    small = check(np.array([0.5, 1.0 + 2e-10]))
    assert "round-off" in small and "cfl" not in small
    large = check(np.array([0.5, 1.02]))
    assert "solver.cfl" in large
    assert check(np.array([0.0, 1.0])) == ""


def test_above_the_stable_cfl_a_small_excess_is_blamed_on_the_time_step():
    """At cfl > 1 an unstable step starts as small as a round-off drift (the stability matrix:
    a mean at 1 + 2.1e-7 at step 5 of a p = 0 section at cfl 1.5), so there it is the step; and
    the drift message suggests only limiters other than the one that drifted."""
    excess = np.array([0.5, 1.0 + 2.1e-7])
    assert "solver.cfl" in admissibility_check(lambda U: U, "venkat", cfl=1.5)(excess)
    drift = admissibility_check(lambda U: U, "venkat", cfl=0.9)(excess)
    assert "round-off" in drift and drift.endswith("solver.limiter = 'bounds'")
