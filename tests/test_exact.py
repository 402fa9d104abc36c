"""Exact solutions (dgseg.exact) against independent checks, and the psi <-> z maps.

Tolerances: the closed forms are evaluated with a handful of flops, so identities that hold
exactly in real arithmetic are checked to 1e-12 (observed errors are 1e-15 .. 1e-13).  The fan
state comes from ``SegregationFlux.critical_point`` (residual |F'(phi) - c| < 1e-14, which moves
phi by at most |1/F''| * 1e-14 < 1e-12 for 0.2 <= k <= 5).  The ODE shock paths are integrated
with rtol 1e-10 / atol 1e-13 and are checked to 1e-9 (observed ~6e-11).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from dgseg.exact import (
    GradedInflow,
    HomogeneousInflow,
    column_shocks,
    column_solution,
    field_xz,
    full_segregation_distance,
    graded_shock_paths_ode,
    jump_slope,
    shock_lines_xz,
    shock_positions,
    steady_solution,
    to_psi,
    to_z,
    triple_point,
)
from dgseg.physics import BagnoldProfile, BagnoldSegregationFlux, LinearShear, SegregationFlux

TIGHT = 1e-12

# (S, k, phi0): both signs of S, k on both sides of 1, the paper's figure 2(a) values
CASES = [
    (1.0, 1.0, 0.5),
    (1.5, 1.26**3, 0.6),
    (1.0, 2.0, 0.1),
    (0.7, 0.3, 0.25),
    (-1.2, 2.0, 0.3),
    (-0.8, 0.4, 0.7),
]
GRADED = [(S, k, p, top) for (S, k, p) in CASES for top in (1, 2)]


def _solutions():
    for S, k, p in CASES:
        yield HomogeneousInflow(S, SegregationFlux(k), p)
    for S, k, p, top in GRADED:
        yield GradedInflow(S, SegregationFlux(k), p, top)


def _id(sol) -> str:
    extra = f",top={sol.top}" if isinstance(sol, GradedInflow) else ""
    return f"{type(sol).__name__}(S={sol.S:g},k={sol.flux.k:.3g},phi0={sol.phi0:g}{extra})"


SOLUTIONS = list(_solutions())


def _integral(sol, x: float) -> float:
    pts = sorted({p for p in sol.breakpoints(x) if 0.0 < p < 1.0})
    val, err = quad(
        lambda p: float(sol.phi(x, p)),
        0.0,
        1.0,
        points=pts or None,
        epsabs=1e-14,
        epsrel=1e-14,
        limit=400,
    )
    assert err < 1e-13
    return val


# --------------------------------------------------------------------------------------------
# psi <-> z
# --------------------------------------------------------------------------------------------

Z_TEST = np.concatenate([np.logspace(-16, 0, 400), np.linspace(0.0, 1.0, 1001), [1 - 1e-12]])
PSI_TEST = np.concatenate([np.logspace(-30, 0, 400), np.linspace(0.0, 1.0, 1001)])


@pytest.mark.parametrize("alpha", [0.0, 0.25, 0.5, 0.999999, 1.0])
def test_linear_shear_maps_invert(alpha: float) -> None:
    v = LinearShear(alpha)
    assert np.max(np.abs(to_z(to_psi(Z_TEST, v), v) - Z_TEST)) < TIGHT
    assert np.max(np.abs(to_psi(to_z(PSI_TEST, v), v) - PSI_TEST)) < TIGHT
    assert to_psi(1.0, v) == pytest.approx(1.0, abs=1e-15)


@settings(max_examples=40, deadline=None)
@given(alpha=st.floats(0.0, 1.0), z=st.floats(0.0, 1.0))
def test_linear_shear_maps_invert_any_alpha(alpha: float, z: float) -> None:
    v = LinearShear(alpha)
    assert abs(float(v.z_of_psi(v.psi(z))) - z) < TIGHT
    assert abs(float(v.psi(v.z_of_psi(z))) - z) < TIGHT


def test_linear_shear_special_cases() -> None:
    psi = np.linspace(0.0, 1.0, 101)
    np.testing.assert_array_equal(LinearShear(1.0).z_of_psi(psi), psi)  # plug flow: z = psi
    np.testing.assert_allclose(LinearShear(0.0).z_of_psi(psi), np.sqrt(psi), rtol=0, atol=1e-15)


def test_bagnold_maps_invert() -> None:
    v = BagnoldProfile()
    assert np.max(np.abs(to_z(to_psi(Z_TEST, v), v) - Z_TEST)) < TIGHT
    assert np.max(np.abs(to_psi(to_z(PSI_TEST, v), v) - PSI_TEST)) < TIGHT
    # near the base psi = (5/4) z^2 - (5/24) z^3 + ...: relative accuracy, not just absolute
    z = np.logspace(-12, -6, 50)  # next term -(5/192) z^4: relative 2e-14 at z = 1e-6
    np.testing.assert_allclose(v.psi(z), 1.25 * z**2 - (5 / 24) * z**3, rtol=1e-11)
    assert float(v.psi(1.0)) == 1.0 and float(v.z_of_psi(1.0)) == 1.0


def test_bagnold_psi_matches_quadrature_of_u() -> None:
    v = BagnoldProfile()
    for z in (0.05, 0.0999, 0.1, 0.1001, 0.3, 0.7, 1.0):
        ref = quad(lambda s: float(v.u(s)), 0.0, z, epsabs=1e-14, epsrel=1e-13)[0]
        assert float(v.psi(z)) == pytest.approx(ref, rel=1e-12, abs=1e-15)


# --------------------------------------------------------------------------------------------
# Conservation of int_0^1 phi dpsi (the species-1 flux) along x
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sol", SOLUTIONS, ids=_id)
def test_species_flux_conserved(sol) -> None:
    xmax = 1.3 * (sol.x_full if sol.x_full > 0 else 1.0)
    for x in np.linspace(0.0, xmax, 14):
        assert abs(_integral(sol, x) - sol.phi0) < TIGHT


# --------------------------------------------------------------------------------------------
# Jump condition (3.9), Lax condition, fan
# --------------------------------------------------------------------------------------------


def _fan_state_bisect(flux: SegregationFlux, c: float) -> float:
    """Root of F'(phi) = c by bisection (independent of critical_point)."""
    if c >= 1.0 / flux.k:  # F'(0) = 1/k: at the fan's lower edge (within rounding)
        return 0.0
    if c <= -1.0:  # F'(1) = -1
        return 1.0
    return brentq(lambda p: float(flux.dF(p)) - c, 0.0, 1.0, xtol=1e-16, rtol=1e-15)


def _states(sol, name: str, x: float, psi: float) -> tuple[float, float]:
    """(phi below, phi above) a shock: read off the field a little away from it where the
    field is piecewise constant there, else the fan state from F'(phi) = (psi0 - psi)/(S x)."""
    below = float(sol.phi(x, psi - 1e-7))
    above = float(sol.phi(x, psi + 1e-7))
    if isinstance(sol, GradedInflow) and name != "interface":
        q, q0 = (1.0 - psi, 1.0 - sol.phi0) if sol.S < 0 else (psi, 1.0 - sol.phi0)
        fan = _fan_state_bisect(sol.flux, (q0 - q) / (abs(sol.S) * x))
        if name == "base":
            above = fan
        else:
            below = fan
    return below, above


def _shock_samples(sol, n: int = 9):
    xmax = 1.3 * (sol.x_full if sol.x_full > 0 else 1.0)
    x = np.linspace(1e-3, xmax, 200)
    for name, psi in sol.shocks(x).items():
        ok = np.flatnonzero(np.isfinite(psi))
        for i in ok[:: max(1, len(ok) // n)]:
            yield name, float(x[i]), float(psi[i])


@pytest.mark.parametrize("sol", SOLUTIONS, ids=_id)
def test_jump_condition(sol) -> None:
    n = 0
    for name, x, psi in _shock_samples(sol):
        below, above = _states(sol, name, x, psi)
        slope = float(sol.shock_slopes(x)[name])
        assert abs(slope - float(jump_slope(sol.flux, sol.S, below, above))) < TIGHT, (name, x)
        n += 1
    assert n >= 9


@pytest.mark.parametrize("sol", SOLUTIONS, ids=_id)
def test_lax_entropy_condition(sol) -> None:
    """Characteristics run into every shock from both sides: -S F'(below) > slope > -S F'(above)
    (fails if the roles of the species were not flipped for S < 0)."""
    for name, x, psi in _shock_samples(sol):
        below, above = _states(sol, name, x, psi)
        if below == above:
            continue
        slope = float(sol.shock_slopes(x)[name])
        assert -sol.S * float(sol.flux.dF(below)) > slope > -sol.S * float(sol.flux.dF(above))


@pytest.mark.parametrize("sol", [s for s in SOLUTIONS if isinstance(s, GradedInflow)], ids=_id)
def test_graded_slopes_are_derivatives_of_paths(sol) -> None:
    """shock_slopes against a 5-point difference of shocks (h = 1e-3: truncation ~h^4 f^(5) and
    rounding ~eps/h both below 1e-11 away from the start points)."""
    h = 1e-3
    for name, x, _ in _shock_samples(sol):
        if name == "interface" or not (
            min(sol.x_base, sol.x_surface) + 0.02 < x < sol.x_full - 0.02
        ):
            continue
        xs = x + h * np.array([-2.0, -1.0, 1.0, 2.0])
        p = sol.shocks(xs)[name]
        if not np.all(np.isfinite(p)):
            continue
        fd = (p[0] - 8 * p[1] + 8 * p[2] - p[3]) / (12 * h)
        assert abs(fd - float(sol.shock_slopes(x)[name])) < 1e-9


def test_jump_slope_is_the_chord_of_F() -> None:
    """The paper's expanded (3.9) equals -S (F(a) - F(b)) / (a - b), and -S F' when a = b."""
    rng = np.random.default_rng(1)
    for k in (0.3, 1.0, 2.0):
        f = SegregationFlux(k)
        a, b = rng.uniform(0, 1, 200), rng.uniform(0, 1, 200)
        chord = -1.7 * (f.F(a) - f.F(b)) / (a - b)
        np.testing.assert_allclose(jump_slope(f, 1.7, b, a), chord, rtol=0, atol=1e-12)
        np.testing.assert_allclose(jump_slope(f, 1.7, a, a), -1.7 * f.dF(a), rtol=0, atol=1e-13)


@pytest.mark.parametrize("S,k,phi0", [c for c in CASES], ids=str)
def test_fan_solves_characteristic_equation(S: float, k: float, phi0: float) -> None:
    """Inside the fan phi is constant along dpsi/dx = -S F'(phi) through the fan's centre."""
    top = 1 if S > 0 else 2
    sol = GradedInflow(S, SegregationFlux(k), phi0, top)
    assert sol.unstable
    # before either wall is reached the fan has no shocks: the stepped points stay on the ray
    x = np.linspace(0.02, min(sol.x_base, sol.x_surface) / 1.37, 25)[:, None]
    lo, hi = sol.fan_edges(x)["fan_lower"], sol.fan_edges(x)["fan_upper"]
    psi = lo + (hi - lo) * np.linspace(0.02, 0.98, 31)[None, :]
    phi = sol.phi(x, psi)
    centre = sol.psi0
    # psi - psi0 = -S F'(phi) x
    assert np.max(np.abs(psi - centre + S * sol.flux.dF(phi) * x)) < TIGHT
    # step along the characteristic: same phi
    dx = 0.37 * x
    phi2 = sol.phi(x + dx, psi - S * sol.flux.dF(phi) * dx)
    assert np.max(np.abs(phi2 - phi)) < TIGHT
    assert np.all((phi > 0.0) & (phi < 1.0))


# --------------------------------------------------------------------------------------------
# k = 1: Gray & Thornton (2005), Thornton et al. (2006) closed forms (docs/equations.md section 2)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("S", [0.5, 1.0, 2.3])
@pytest.mark.parametrize("phi0", [0.1, 0.5, 0.83])
def test_k1_is_gray_thornton(S: float, phi0: float) -> None:
    gt = SegregationFlux(1.0)
    h = HomogeneousInflow(S, gt, phi0)
    x = np.linspace(0.0, 1.0 / S, 50)
    assert h.x_s == pytest.approx(1.0 / S, abs=1e-15)
    np.testing.assert_allclose(h.psi1(x), S * phi0 * x, rtol=0, atol=1e-14)
    np.testing.assert_allclose(h.psi2(x), 1 - S * (1 - phi0) * x, rtol=0, atol=1e-14)

    g = GradedInflow(S, gt, phi0)
    psi0 = 1.0 - phi0
    assert g.x_full == pytest.approx((1 + 2 * math.sqrt(psi0 * (1 - psi0))) / S, rel=1e-14)
    assert g.psi_full == pytest.approx(1 - psi0, abs=1e-15)
    x = np.linspace(1e-3, g.x_full, 300)
    s = g.shocks(x)
    base_ref = (np.sqrt(S * x) - math.sqrt(psi0)) ** 2
    surf_ref = 1 - (np.sqrt(S * x) - math.sqrt(1 - psi0)) ** 2
    on_b, on_t = np.isfinite(s["base"]), np.isfinite(s["surface"])
    np.testing.assert_array_equal(on_b, x >= psi0 / S)
    np.testing.assert_array_equal(on_t, x >= (1 - psi0) / S)
    np.testing.assert_allclose(s["base"][on_b], base_ref[on_b], rtol=0, atol=1e-14)
    np.testing.assert_allclose(s["surface"][on_t], surf_ref[on_t], rtol=0, atol=1e-14)
    # fan phi = (1 + (psi - psi0) / (S x)) / 2 between the shocks/edges
    xx = np.linspace(0.01, 0.99 * g.x_full, 40)[:, None]
    pp = np.linspace(0.0, 1.0, 201)[None, :]
    fan = 0.5 * (1 + (pp - psi0) / (S * xx))
    inside = (fan > 0) & (fan < 1)
    inside &= ~(pp < np.nan_to_num(g.shocks(xx)["base"], nan=-1.0))
    inside &= ~(pp > np.nan_to_num(g.shocks(xx)["surface"], nan=2.0))
    assert inside.sum() > 1000
    np.testing.assert_allclose(g.phi(xx, pp)[inside], fan[inside], rtol=0, atol=1e-13)


# --------------------------------------------------------------------------------------------
# ODE integration of the shock paths: agrees with the closed form, continuous in k at k = 1
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "S,k,phi0,top", [(1.0, 0.5, 0.4, 1), (1.5, 1.26**3, 0.6, 1), (-1.2, 2.0, 0.3, 2)], ids=str
)
def test_ode_shock_paths_match_closed_form(S: float, k: float, phi0: float, top: int) -> None:
    flux = SegregationFlux(k)
    g = GradedInflow(S, flux, phi0, top)
    x = np.linspace(0.0, 1.1 * g.x_full, 120)
    ode, x_full = graded_shock_paths_ode(S, flux, phi0, x, top)
    cf = g.shocks(x)
    assert x_full == pytest.approx(g.x_full, abs=1e-9)
    for name in ("base", "surface"):
        both = np.isfinite(ode[name]) & np.isfinite(cf[name])
        assert both.sum() > 20
        assert np.max(np.abs(ode[name][both] - cf[name][both])) < 1e-9


def test_ode_shock_paths_continuous_in_k_at_gray_thornton() -> None:
    """Paths for k = 1 +- d approach the k = 1 closed form linearly in d."""
    S, phi0 = 1.0, 0.4
    x = np.linspace(1.0, 1.9, 10)  # both shocks exist here for k near 1
    ref = GradedInflow(S, SegregationFlux(1.0), phi0).shocks(x)
    for sign in (1.0, -1.0):
        dev = []
        for d in (2e-2, 1e-2):
            p, _ = graded_shock_paths_ode(S, SegregationFlux(1.0 + sign * d), phi0, x)
            dev.append(max(np.max(np.abs(p[n] - ref[n])) for n in ("base", "surface")))
        assert dev[1] < 1e-2
        assert dev[0] / dev[1] == pytest.approx(2.0, rel=0.05)


# --------------------------------------------------------------------------------------------
# Symmetries
# --------------------------------------------------------------------------------------------

PSI_PTS = np.random.default_rng(7).uniform(0.0, 1.0, 60)


def _away_from_lines(sol, x: float, psi: np.ndarray, tol: float = 1e-8) -> np.ndarray:
    pts = np.array(sol.breakpoints(x) or [np.inf])
    return np.min(np.abs(psi[:, None] - pts[None, :]), axis=1) > tol


params = st.tuples(
    st.floats(0.2, 3.0) | st.floats(-3.0, -0.2),  # S
    st.floats(0.2, 5.0),  # k
    st.floats(0.05, 0.95),  # phi0
    st.floats(0.0, 1.0),  # x as a fraction of 1.3 x_full
)


@settings(max_examples=40, deadline=None)
@given(params)
def test_mirror_reverses_S(p) -> None:
    """psi -> 1 - psi maps the law with S to the law with -S (same k, same phi):
    phi_{-S}(x, psi) = phi_S(x, 1 - psi) for the mirrored inflow."""
    S, k, phi0, xf = p
    f = SegregationFlux(k)
    pairs = [
        (HomogeneousInflow(S, f, phi0), HomogeneousInflow(-S, f, phi0)),
        (GradedInflow(S, f, phi0, 1), GradedInflow(-S, f, phi0, 2)),
        (GradedInflow(S, f, phi0, 2), GradedInflow(-S, f, phi0, 1)),
    ]
    for a, b in pairs:
        assert b.x_full == pytest.approx(a.x_full, rel=1e-14)
        x = 1.3 * xf * max(a.x_full, 1.0)
        ok = _away_from_lines(a, x, 1.0 - PSI_PTS)
        np.testing.assert_allclose(b.phi(x, PSI_PTS)[ok], a.phi(x, 1.0 - PSI_PTS)[ok], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(params)
def test_species_relabelling_symmetry(p) -> None:
    """Swapping the labels (phi -> 1 - phi) and flipping psi -> 1 - psi maps F_k to F_{1/k} / k:
    phi_{S,k,phi0}(x, psi) = 1 - phi_{S/k,1/k,1-phi0}(x, 1 - psi).  Not used in the code, so this
    checks the k-dependence of every formula."""
    S, k, phi0, xf = p
    pairs = [
        (
            HomogeneousInflow(S, SegregationFlux(k), phi0),
            HomogeneousInflow(S / k, SegregationFlux(1.0 / k), 1.0 - phi0),
        ),
        (
            GradedInflow(S, SegregationFlux(k), phi0, 1),
            GradedInflow(S / k, SegregationFlux(1.0 / k), 1.0 - phi0, 1),
        ),
    ]
    for a, b in pairs:
        assert b.x_full == pytest.approx(a.x_full, rel=1e-13)
        x = 1.3 * xf * max(a.x_full, 1.0)
        ok = _away_from_lines(a, x, PSI_PTS)
        lhs = a.phi(x, PSI_PTS)[ok]
        rhs = 1.0 - b.phi(x, 1.0 - PSI_PTS)[ok]
        np.testing.assert_allclose(lhs, rhs, atol=1e-11)


# --------------------------------------------------------------------------------------------
# Worked numbers, column, mapping, errors
# --------------------------------------------------------------------------------------------


def test_homogeneous_worked_numbers() -> None:
    """Figure 2(a) parameters: S = 1.5, k = 1.26**3 = 2.000376, phi0 = 0.6 (by hand)."""
    k = 1.26**3
    D = 0.6 + 0.4 * k  # 1.4001504
    h = HomogeneousInflow(1.5, SegregationFlux(k), 0.6)
    assert h.x_s == pytest.approx(D / 1.5, rel=1e-15)
    assert float(h.psi1(0.5)) == pytest.approx(1.5 * 0.6 * 0.5 / D, rel=1e-15)
    assert float(h.psi2(0.5)) == pytest.approx(1 - 1.5 * 0.4 * 0.5 / D, rel=1e-15)
    assert h.psi3 == 0.6
    # S < 0: species 1 rises, psi3 = 1 - phi0
    m = HomogeneousInflow(-1.5, SegregationFlux(k), 0.6)
    assert m.psi3 == pytest.approx(0.4) and m.phi(0.1, 0.01) == 0.0 and m.phi(0.1, 0.99) == 1.0
    assert triple_point(1.0, SegregationFlux(2.0), 0.1) == pytest.approx(1.9, rel=1e-15)
    assert full_segregation_distance(1.0, SegregationFlux(1.0), 0.1) == pytest.approx(1.0)


def test_column_is_the_steady_problem_with_t_for_x() -> None:
    f = SegregationFlux(2.0)
    t = np.linspace(0.0, 2.0, 21)[:, None]
    z = np.linspace(0.0, 1.0, 41)[None, :]
    for initial, cls in (("uniform", HomogeneousInflow), ("normally-graded", GradedInflow)):
        np.testing.assert_array_equal(
            column_solution(t, z, 1.3, f, 0.3, initial), cls(1.3, f, 0.3).phi(t, z)
        )
    s = column_shocks(np.array([0.2]), 1.3, f, 0.3)
    assert float(s["psi1"][0]) == pytest.approx(1.3 * 0.3 * 0.2 / (0.3 + 0.7 * 2.0), rel=1e-15)
    with pytest.raises(ValueError):
        column_solution(0.1, 0.5, 1.0, f, 0.3, "sideways")


def test_field_xz_and_shock_lines_map_through_the_profile() -> None:
    sol = steady_solution(1.0, SegregationFlux(2.0), 0.5)
    x = np.linspace(0.0, 2.0, 11)[:, None]
    z = np.linspace(0.0, 1.0, 21)[None, :]
    np.testing.assert_array_equal(field_xz(x, z, sol, LinearShear(0.0)), sol.phi(x, z * z))
    xs = np.linspace(0.0, 2.0, 41)
    lines = shock_lines_xz(sol, xs, LinearShear(0.0))
    psi = shock_positions(xs, 1.0, SegregationFlux(2.0), 0.5)
    for name in ("psi1", "psi2", "psi3"):
        np.testing.assert_array_equal(np.isnan(lines[name]), np.isnan(psi[name]))
        ok = np.isfinite(psi[name])
        np.testing.assert_allclose(lines[name][ok], np.sqrt(psi[name][ok]), atol=1e-15)
    g = GradedInflow(1.0, SegregationFlux(2.0), 0.5)
    assert {"base", "surface", "interface", "fan_lower", "fan_upper"} <= set(
        shock_lines_xz(g, xs, BagnoldProfile(), fan_edges=True)
    )


def test_degenerate_and_invalid_input() -> None:
    f = SegregationFlux(1.5)
    still = HomogeneousInflow(0.0, f, 0.3)
    assert still.x_s == math.inf and np.all(still.phi(5.0, PSI_PTS) == 0.3)
    g = GradedInflow(1.0, f, 0.3, top=2)  # species 1 already at the bottom: stable
    assert not g.unstable and g.x_full == 0.0
    assert np.all(g.phi(3.0, PSI_PTS) == np.where(PSI_PTS < 0.3, 1.0, 0.0))
    with pytest.raises(TypeError):
        HomogeneousInflow(1.0, BagnoldSegregationFlux(2.0), 0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        HomogeneousInflow(1.0, f, 1.2)
    with pytest.raises(ValueError):
        GradedInflow(1.0, f, 0.0)
    with pytest.raises(ValueError):
        steady_solution(1.0, f, 0.5, "inverse")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        graded_shock_paths_ode(1.0, f, 0.5, np.linspace(0, 1, 3), top=2)
