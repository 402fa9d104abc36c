"""A new flux law is one class and one registry line (``dgseg.physics.FluxLaw``, ``FLUX_LAWS``).

The laws here are defined in the test, registered the documented way, and run through the whole
solver path: the numba kernels compiled from their formula against the numpy reference, a
column run against an exact solution worked out here from the law alone (convex hull of F,
Rankine-Hugoniot), and the general Godunov fallback against a brute-force min/max.
"""

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import brentq

from dgseg import case as case_module
from dgseg import physics
from dgseg.dg import kernels
from dgseg.dg.limiters import bounds_limiter
from dgseg.dg.riemann import godunov_flux, sampled_godunov_flux
from dgseg.dg.semidiscretisation import Column1D, Section2D
from dgseg.dg.tables import tables_1d, tables_2d
from dgseg.dg.timestepping import ssp_step
from dgseg.exact import GradedInflow, NoExactSolution, exact_solution_for
from dgseg.physics import FLUX_LAWS, FluxLaw, LinearShear, SegregationFlux, make_flux


@dataclass(frozen=True)
class ToyFlux(FluxLaw):
    """``F = phi (1 - phi)**2``: no parameter, not symmetric, not concave (inflection at 2/3),
    one interior maximum at 1/3 (found by the fallback: the class declares no extrema)."""

    @staticmethod
    def formula(phi):
        return phi * (1.0 - phi) * (1.0 - phi)

    @staticmethod
    def derivative(phi):
        return (1.0 - phi) * (1.0 - 3.0 * phi)


@dataclass(frozen=True)
class TwoHumpFlux(FluxLaw):
    """``F = phi (1 - phi) (c + (phi - 1/2)**2)``: two maxima and a minimum at 1/2."""

    c: float = 0.02

    @staticmethod
    def formula(phi, c):
        return phi * (1.0 - phi) * (c + (phi - 0.5) * (phi - 0.5))

    @staticmethod
    def derivative(phi, c):
        q = phi - 0.5
        return (1.0 - 2.0 * phi) * (c + q * q) + phi * (1.0 - phi) * 2.0 * q


@pytest.fixture
def toy(monkeypatch):
    """Register the laws as a new law is registered: one line in ``FLUX_LAWS``."""
    monkeypatch.setitem(FLUX_LAWS, "toy", lambda k, shear_rate: ToyFlux())
    monkeypatch.setitem(FLUX_LAWS, "two-hump", lambda k, shear_rate: TwoHumpFlux(0.02))
    return make_flux("toy", 2.0, "constant")


def test_registry_is_the_schema_and_make_flux_uses_it(toy):
    assert isinstance(toy, ToyFlux) and toy.params == ()
    assert make_flux("two-hump", 2.0) == TwoHumpFlux(0.02)
    # the case key's choices are the registry's names (read when case.py is imported)
    assert case_module.TABLES["mixture"]["flux"].choices == ("tunuguntla", "gray-thornton")
    assert set(case_module.TABLES["mixture"]["flux"].choices) < set(FLUX_LAWS)
    with pytest.raises(ValueError, match="flux must be one of"):
        make_flux("no-such-law", 2.0)


def test_fallback_extrema_and_wave_speed():
    """The numerical extrema (sign changes of F' bisected) against the roots of F' by hand."""
    (e,) = ToyFlux().extrema
    assert abs(e - 1.0 / 3.0) < 1e-15
    c = 0.02
    # F' = 0: phi = 1/2, and (1 - 2 phi)(c + q^2) = -2 phi (1 - phi) q with q = phi - 1/2,
    # i.e. -2q (c + q^2) = -2 (1/4 - q^2) q: q^2 = (1/4 - c) / 2
    q = np.sqrt((0.25 - c) / 2.0)
    assert np.allclose(TwoHumpFlux(c).extrema, (0.5 - q, 0.5, 0.5 + q), rtol=0, atol=1e-15)
    assert ToyFlux().max_abs_dF == 1.0  # |F'| is largest at phi = 0
    assert not ToyFlux.concave and not ToyFlux.exact_solutions


def test_exact_solutions_are_refused_for_a_law_that_does_not_declare_them():
    with pytest.raises(NoExactSolution, match="ToyFlux"):
        exact_solution_for(ToyFlux(), 1.0, 0.3, "uniform")
    with pytest.raises(NoExactSolution, match="constant S"):
        exact_solution_for(SegregationFlux(2.0), None, 0.3, "homogeneous")
    f = SegregationFlux(2.0)
    sol = exact_solution_for(f, 1.0, 0.3, "homogeneous")
    assert sol.x_s == pytest.approx((0.3 + 0.7 * 2.0) / 1.0)
    # the column's fills name the same two problems
    assert exact_solution_for(f, 1.0, 0.3, "uniform") == sol
    assert exact_solution_for(f, -1.0, 0.3, "normally-graded") == GradedInflow(-1.0, f, 0.3, 1)
    with pytest.raises(ValueError, match="kind"):
        exact_solution_for(f, 1.0, 0.3, "inverse")


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("name", ["toy", "two-hump"])
@pytest.mark.parametrize("p", [0, 1, 2, 3])
def test_numba_kernels_of_a_new_law_equal_the_numpy_reference(toy, name, p):
    flux = make_flux(name, 2.0)
    rng = np.random.default_rng(p)
    phi_in = lambda z: 0.2 + 0.6 * np.asarray(z)  # noqa: E731
    for S in (1.5, -0.7):
        pairs = [
            [Column1D(tables_1d(p), 23, flux, S=S, backend=b) for b in ("numba", "numpy")],
            [
                Section2D(tables_2d(p), 11, 7, 1.3, flux, LinearShear(0.3), phi_in, S=S, backend=b)
                for b in ("numba", "numpy")
            ],
        ]
        for fast, ref in pairs:
            for _ in range(3):
                U = rng.uniform(-0.3, 1.3, size=ref.shape)
                (r1, in1), (r2, in2) = fast.rhs(U), ref.rhs(U)
                assert _rel(r1, r2) < 1e-13 and abs(in1 - in2) < 1e-13
    assert kernels.flux_kernels(flux).tag.startswith(f"__{type(flux).__name__}_")


def _tangent_point(F, dF, phi0):
    """phi* in (2/3, 1) where the line from (phi0, F(phi0)) touches F: the lower convex hull
    of F on [phi0, 1] (F is convex on [2/3, 1])."""
    return brentq(lambda p: F(p) - F(phi0) - dF(p) * (p - phi0), 2.0 / 3.0, 1.0, xtol=1e-15)


def _exact_column(t, z, S, phi0):
    """``phi_t - (S F(phi))_z = 0`` from ``phi = phi0``, walls at 0 and 1, F = phi (1 - phi)^2.

    With ``f = -S F`` (S > 0) the wave at the base joins phi = 1 (below) to phi0 (above); the
    entropy solution follows the upper concave hull of f on [phi0, 1], i.e. -S times the lower
    convex hull of F: a rarefaction on [phi*, 1], where ``z / t = -S F'(phi)``, so
    ``phi = (2 + sqrt(1 - 3 z / (S t))) / 3``, then a shock phi* -> phi0 moving with the
    characteristic speed ``-S F'(phi*)`` (tangency = Rankine-Hugoniot).  At the surface phi0
    (below) meets 0 (above); F is concave on [0, phi0], so that is one shock with the
    Rankine-Hugoniot speed ``-S (F(phi0) - F(0)) / (phi0 - 0) = -S (1 - phi0)^2``.
    Valid until the two waves meet.
    """
    F = ToyFlux.formula
    dF = ToyFlux.derivative
    ps = _tangent_point(F, dF, phi0)
    lower = -S * dF(ps) * t
    upper = 1.0 - S * (F(phi0) - F(0.0)) / phi0 * t
    assert lower < upper, "the waves have met"
    fan = (2.0 + np.sqrt(np.maximum(1.0 - 3.0 * z / (S * t), 0.0))) / 3.0
    return np.where(z < lower, fan, np.where(z < upper, phi0, 0.0)), lower, upper


def _run_column(flux, S, phi0, nz, p, t_end):
    semi = Column1D(tables_1d(p), nz, flux, S=S)
    t = semi.tables
    U = phi0 * np.tile(t.one, (nz, 1))
    dt = 0.9 * semi.stable_dt()
    n = int(np.ceil(t_end / dt))
    for _ in range(n):
        U, *_ = ssp_step(U, t_end / n, semi.rhs, lambda V: bounds_limiter(V, t), "ssprk3")
    return semi, U


@pytest.mark.parametrize("p", [0, 1, 2])
def test_column_with_a_new_law_against_its_exact_solution(toy, p):
    """Mass to round-off, 0 <= phi <= 1, the cell means within a small L1 distance of the exact
    solution (shocks: first order in h, so a fixed multiple of h), and both wave positions."""
    S, phi0, t_end = 1.0, 0.3, 0.8
    nz = 160
    h = 1.0 / nz
    semi, U = _run_column(toy, S, phi0, nz, p, t_end)
    means = U @ semi.tables.mean
    assert abs(means.sum() * h - phi0) < 1e-13
    zc = semi.z0[:, None] + h * (np.arange(40) + 0.5)[None, :] / 40  # 40 points per cell
    exact, lower, upper = _exact_column(t_end, zc, S, phi0)
    exact_means = exact.mean(axis=1)
    assert means.min() >= -1e-13 and means.max() <= 1.0 + 1e-13
    # measured 1.37 h (p = 0), 0.75 h, 0.59 h; the entropy-violating shock from 1 to phi0 at
    # the base instead of the fan would be about 2 h to 3 h away
    assert np.sum(np.abs(means - exact_means)) * h < (1.6 if p == 0 else 1.0) * h
    zm = semi.z0 + 0.5 * h
    # the surface shock: where the means fall through phi0 / 2, within one element
    top = zm[np.nonzero((means[:-1] >= phi0 / 2) & (means[1:] < phi0 / 2))[0][-1]] + 0.5 * h
    assert abs(top - upper) < h
    # the base wave ends in a shock from phi* to phi0: its mid-level, within two elements
    ps = _tangent_point(ToyFlux.formula, ToyFlux.derivative, phi0)
    mid = 0.5 * (ps + phi0)
    low = zm[np.nonzero((means[:-1] >= mid) & (means[1:] < mid))[0][0]] + 0.5 * h
    assert abs(low - lower) < 2 * h


GRID = np.linspace(0.0, 1.0, 20001)


def _brute(phiL, phiR, a, b, flux):
    lo, hi = min(phiL, phiR), max(phiL, phiR)
    phi = np.concatenate([GRID[(GRID >= lo) & (GRID <= hi)], [lo, hi]])
    g = a * phi + b * flux.F(phi)
    return g.min() if phiL <= phiR else g.max()


@pytest.mark.parametrize(
    "flux", [ToyFlux(), TwoHumpFlux(0.02), physics.BagnoldSegregationFlux(0.4)]
)
def test_general_godunov_fallback_against_brute_force(flux):
    """Neither law is declared concave, so oblique faces (a, b != 0) take the sampled fallback and
    z-faces (a = 0) the extrema; both against min/max over a grid of 20001 points (the grid
    optimum is within spacing^2 |g''| ~ 1e-8 of the true one) and never beaten by it."""
    rng = np.random.default_rng(5)
    phiL, phiR = rng.random(300), rng.random(300)
    phiL[:20], phiR[:20] = 0.0, 1.0
    phiL[20:40], phiR[20:40] = 1.0, 0.0
    for a, b in ((0.0, 1.3), (0.0, -0.8), (0.3, 1.0), (-0.45, 1.0), (0.2, -1.5), (0.05, 0.2)):
        G = godunov_flux(phiL, phiR, a, b, flux)
        ref = np.array([_brute(l, r, a, b, flux) for l, r in zip(phiL, phiR, strict=True)])
        assert np.max(np.abs(G - ref)) < 1e-7
        rising = phiL <= phiR
        assert np.all(G[rising] <= ref[rising] + 1e-15)
        assert np.all(G[~rising] >= ref[~rising] - 1e-15)


def test_sampled_fallback_equals_the_closed_form_for_a_concave_law():
    flux = SegregationFlux(0.3)
    rng = np.random.default_rng(9)
    phiL, phiR = rng.random(200), rng.random(200)
    for a, b in ((0.4, 1.0), (-1.2, -0.6), (0.0, 2.0)):
        closed = godunov_flux(phiL, phiR, a, b, flux)
        assert np.max(np.abs(sampled_godunov_flux(phiL, phiR, a, b, flux) - closed)) < 1e-14
