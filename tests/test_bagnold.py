"""Bagnold shear rate, TBT14 (3.11)-(3.12) (issue 4).

z-flux ``-S(z) F_B(phi)``, ``S(z) = (s^a - r) M sqrt(1 - z)``, ``F_B = phi (1 - phi) / D**2``,
``D = phi + (1 - phi) k``.  The psi <-> z maps of the Bagnold profile are checked to 1e-12 in
``tests/test_exact.py`` (``test_bagnold_maps_invert``); here: the Godunov flux with a
z-dependent S inside both discretisations, the wave-speed bound of the time step, the
time-dependent solver against the x-march, and the upper shock of figure 2(a-d).
"""

import numpy as np
import pytest
from test_riemann import brute_force

import dgseg
from dgseg.dg.marching import PsiMarch1D, mapped_faces
from dgseg.dg.riemann import godunov_flux, upwind_flux
from dgseg.dg.semidiscretisation import Section2D
from dgseg.dg.tables import gauss, tables_1d, tables_2d
from dgseg.physics import BagnoldProfile, BagnoldSegregationFlux, bagnold_S
from dgseg.problems import section_case
from dgseg.runs.compose import build_semidiscretisation
from dgseg.runs.steady import march_x, run_steady

FIG2 = {"s": 1.26, "r": 0.5, "a": 3.0, "M": 0.1}  # s^a - r = 1.5, S(0) = 0.15, k = 2.0004


def S_fig2(z):
    return bagnold_S(z, FIG2["s"], FIG2["r"], FIG2["a"], FIG2["M"])


def bagnold_case(**changes):
    base = {
        "flow__velocity": "bagnold",
        "flow__shear_rate": "bagnold",
        "flow__M": 0.1,
        "flow__S": None,
        "flow__alpha": None,
        "initial__phi": 0.25,
        "mesh__length": 4.0,
        "time__end": 300.0,
        "time__steady_tol": 1e-7,
    }
    base.update(changes)
    return section_case(**base)


# --------------------------------------------------------------------------------------------
# Godunov flux with z-dependent S
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [0.3, 1.0, 2.0004, 8.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])  # s^a > r (species 1 sinks) and s^a < r
def test_godunov_with_z_dependent_S_matches_brute_force(k, sign):
    """A z-face at height z has b = -S(z): one b per face, random heights, both face normals.
    Same tolerance argument as tests/test_riemann.py (grid optimum within h_grid^2 |g''|)."""
    rng = np.random.default_rng(int(10 * k) + int(sign))
    flux = BagnoldSegregationFlux(k)
    z = rng.random(300)
    phiL, phiR = rng.random(300), rng.random(300)
    phiL[:30], phiR[:30] = 0.0, 1.0
    phiL[30:60], phiR[30:60] = 1.0, 0.0
    for nz in (1.0, -1.0):
        b = -nz * sign * S_fig2(z) * 10.0  # x10: S(0) = 1.5, the scale of figure 2(a)
        G = godunov_flux(phiL, phiR, 0.0, b, flux)
        ref = np.array(
            [brute_force(*args, 0.0, bb, flux) for *args, bb in zip(phiL, phiR, b, strict=True)]
        )
        assert np.max(np.abs(G - ref)) < 1e-7
        rising = phiL <= phiR
        assert np.all(G[rising] <= ref[rising] + 1e-15)
        assert np.all(G[~rising] >= ref[~rising] - 1e-15)


def _fv_rhs_section(semi, U0):
    """Finite-volume (p = 0) right-hand side by hand: upwind in x, brute-force Godunov in z with
    S at each face's height."""
    nz, nx = U0.shape
    sf, wf = gauss(2)  # the face rule of tables_2d(0)
    ubar = (semi.velocity.u(semi.z0[:, None] + semi.hz * sf) * wf).sum(axis=1)  # (nz,)
    r = np.zeros((nz, nx))
    left = np.concatenate([np.full((nz, 1), semi.ghost_west[0, 0, 0]), U0], axis=1)
    Fx = ubar[:, None] * upwind_flux(left[:, :-1], left[:, 1:], 1.0)
    Fx = np.concatenate([Fx, ubar[:, None] * U0[:, -1:]], axis=1)  # free outflow
    r += (Fx[:, :-1] - Fx[:, 1:]) / semi.hx
    for j in range(nz - 1):
        S = float(S_fig2((j + 1) * semi.hz))
        for i in range(nx):
            G = brute_force(U0[j, i], U0[j + 1, i], 0.0, -S, semi.flux)
            r[j, i] -= G / semi.hz
            r[j + 1, i] += G / semi.hz
    return r


def test_section_p0_rhs_is_godunov_with_S_at_face_heights():
    """Section2D (p = 0, Bagnold) against a hand-written finite-volume update (round-off plus
    the brute-force grid error, 1e-7 / hz)."""
    rng = np.random.default_rng(7)
    flux = BagnoldSegregationFlux(FIG2["s"] ** FIG2["a"])
    semi = Section2D(
        tables_2d(0), 5, 6, 2.0, flux, BagnoldProfile(), lambda z: 0.6 + 0 * z, S_of_z=S_fig2
    )
    U0 = rng.random((6, 5))
    L, _ = semi.rhs(U0[:, :, None])
    ref = _fv_rhs_section(semi, U0)
    assert np.max(np.abs(L[:, :, 0] - ref)) < 1e-7 / semi.hz


def test_march_p0_rhs_is_godunov_with_S_of_z_of_psi():
    """PsiMarch1D (p = 0) on the mapped psi mesh: face fluxes are Godunov with S(z(psi_face))."""
    rng = np.random.default_rng(8)
    v = BagnoldProfile()
    flux = BagnoldSegregationFlux(2.0004)
    faces = mapped_faces(np.linspace(0, 1, 9), v.psi)
    m = PsiMarch1D(tables_1d(0), faces, flux, S_of_psi=lambda p: S_fig2(v.z_of_psi(p)))
    U0 = rng.random(8)
    L, rate = m.rhs(U0[:, None])
    ref = np.zeros(8)
    for j in range(7):
        G = brute_force(U0[j], U0[j + 1], 0.0, -float(S_fig2((j + 1) / 8)), flux)
        ref[j] -= G / m.h[j]
        ref[j + 1] += G / m.h[j + 1]
    assert rate == 0.0
    assert np.max(np.abs(L[:, 0] - ref)) < 1e-7 / m.h.min()


# --------------------------------------------------------------------------------------------
# Wave-speed bound of the time step
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [0.1, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0004, 3.0, 8.0])
def test_wave_speed_bound_never_below_true_maximum(k):
    """``Section2D.az = sup|S| * max_abs_dF`` (and the march's per-element bound) against
    ``|d/dphi (S(z) F_B(phi))|`` by central differences (independent of ``dF``) at 2e5 random
    (phi, z) plus the ends and the interior extremum of F_B', phi = k (2 - k) / (1 - k^2).
    Also not loose: within the documented 1 % margin of max(1/k^2, 1) (F_B'(0) = 1/k^2,
    F_B'(1) = -1, and the interior extremum is never larger)."""
    rng = np.random.default_rng(int(100 * k))
    flux = BagnoldSegregationFlux(k)
    phi = np.concatenate([rng.random(200_000), [0.0, 1.0]])
    if k != 1.0:
        pc = k * (2.0 - k) / (1.0 - k * k)
        if 0.0 <= pc <= 1.0:
            phi = np.append(phi, pc)
    z = rng.random(phi.size)
    z[:1000] = 0.0  # the base, where sqrt(1 - z) is largest
    eps = 1e-6
    lo, hi = np.clip(phi - eps, 0, 1), np.clip(phi + eps, 0, 1)
    dF = (flux.F(hi) - flux.F(lo)) / (hi - lo)
    true = np.abs(S_fig2(z) * dF)
    semi = Section2D(
        tables_2d(1), 2, 6, 1.0, flux, BagnoldProfile(), lambda zz: 0.0 * zz, S_of_z=S_fig2
    )
    # central differences are within ~eps^2 |F'''| of the derivative: relative slack 1e-6
    assert semi.az >= true.max() * (1.0 - 1e-6)
    assert semi.az <= 1.0101 * float(S_fig2(0.0)) * max(1.0 / k**2, 1.0)
    inner = (phi > eps) & (phi < 1.0 - eps)  # central (not one-sided) differences there
    np.testing.assert_allclose(flux.dF(phi[inner]), dF[inner], rtol=1e-5, atol=1e-8)
    # the march: per element, sup over the element's psi range
    v = BagnoldProfile()
    m = PsiMarch1D(
        tables_1d(1),
        np.linspace(0, 1, 21),
        flux,
        S_of_psi=lambda p: S_fig2(v.z_of_psi(p)),
    )
    psi = v.psi(z)
    j = np.clip(np.searchsorted(m.faces, psi, side="right") - 1, 0, m.n - 1)
    assert np.all(m.S_sup[j] * m.max_abs_dF >= true * (1.0 - 1e-6))


# --------------------------------------------------------------------------------------------
# Time-dependent solver against the x-march
# --------------------------------------------------------------------------------------------


def _l1_difference(a, b, n=12):
    semi = a.semi
    sp = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(
        (semi.x0[:, None] + semi.hx * sp).ravel(), (semi.z0[:, None] + semi.hz * sp).ravel()
    )
    return float(np.abs(a.phi_at_points(X, Z) - b.phi_at_points(X, Z)).mean() * semi.length)


def test_time_dependent_bagnold_steady_state_matches_march():
    """Figure 2(e) parameters on 40 x 15 (length 4), no exact solution.

    The transient run (steady_tol 1e-7, reached at t ~ 17) and the x-march on its default
    (graded) psi mesh: measured L1 difference 0.006 over the area 4 (mapped mesh: 0.0018; on
    80 x 30 0.0012 and 0.0010, so it falls with h); bound 0.01.  Accuracy against a reference
    march (uniform psi mesh refined 64x: a second reference, graded refined 16x, differs from
    it by 0.00075): transient 0.0222, mapped 0.0222, graded 0.0237, uniform 0.0615 (coarse in
    z near the base, where the lower shock stays).  Bounds: transient, mapped and graded
    within 20 % of each other, uniform worse than 2x.  The transient balance of species 1
    closes to round-off and all stay in [0, 1]."""
    case = bagnold_case(mesh__nx=40, mesh__nz=15)
    t = dgseg.run(case, write=False, quiet=True)
    assert t.summary["steady"], t.summary["steady_rate"]
    assert t.summary["mass_balance"] < 1e-12
    ref = run_steady(case, write=False, quiet=True, psi_mesh="uniform", refine=64, nqz=32)
    errs = {"transient": _l1_difference(t, ref)}
    res = {}
    for mesh in ("graded", "mapped", "uniform"):
        res[mesh] = run_steady(case, write=False, quiet=True, psi_mesh=mesh)
        errs[mesh] = _l1_difference(res[mesh], ref)
    for r in (t, *res.values()):
        assert r.summary["phi_min"] >= -1e-14 and r.summary["phi_max"] <= 1 + 1e-14
    diff = _l1_difference(t, res["graded"])
    print("L1 difference", diff, "errors", errs)
    assert diff < 0.01, diff
    good = [errs[k] for k in ("transient", "graded", "mapped")]
    assert max(good) < 1.2 * min(good), errs
    assert errs["uniform"] > 2.0 * errs["graded"], errs


# --------------------------------------------------------------------------------------------
# The upper shock of figure 2(a-d)
# --------------------------------------------------------------------------------------------


def test_no_visible_upper_shock_with_bagnold_shear_rate():
    """TBT14: with the Bagnold shear rate the upper shock of figure 2(a-d) does not develop
    (in the figure's 0 <= x <= 4; it forms tangentially and is there by x ~ 16, docs/steady.md).

    Constant S (figure 2(a)): at x = 0.5 the top 20 % of psi is pure species 2 (phi = 0 above
    the shock psi2 = 1 - S (1 - phi0) x / D).  Bagnold (figure 2(e)): S = c sqrt(1 - psi) + ...
    near the surface, and the jump condition bounds any surface shock by
    ``sqrt(1 - psi_s) <= c x max(F_B(phi)/phi) / 2`` with ``c = (s^a - r) M sqrt(3/5)``:
    ``1 - psi_s <= 2.1e-4 x**2``, a layer 1/8 of an element of the 160 x 60 mesh thick at
    x = 4.  The march (uniform psi mesh, 240 elements) finds the phi < 0.05 layer within that
    bound plus three elements at every x, and the 60-row projection has no row with
    phi < 0.05 anywhere, while the constant-S one has the 6 rows predicted at x = 0.5."""
    psi = np.linspace(0.0, 1.0, 24001)
    k = FIG2["s"] ** FIG2["a"]
    flux = BagnoldSegregationFlux(k)
    ph = np.linspace(1e-9, 1.0, 100001)
    c = 0.15 * np.sqrt(0.6)
    for bag, nz in ((True, 240), (False, 60)):
        if bag:
            case = bagnold_case(mesh__nx=8, mesh__nz=nz)
        else:
            case = section_case(mesh__length=4.0, mesh__nx=8, mesh__nz=nz)
        semi = build_semidiscretisation(case)
        xs = np.array([0.5, 1.0, 2.0, 4.0])
        m = march_x(case, semi, xs, psi_mesh="uniform")
        for x, U in zip(xs, m.states, strict=True):
            phi = m.march.evaluate(U, psi)
            layer = 1.0 - psi[(phi >= 0.05)].max()  # pure species 2 above 1 - layer
            if bag:
                bound = (c * x * float(np.max(flux.F(ph) / ph)) / 2.0) ** 2
                assert bound < 2.2e-4 * x * x
                assert layer <= bound + 3.0 / nz, (x, layer, bound)
            elif x == 0.5:
                D = 0.6 + 0.4 * case.k
                assert abs(layer - 1.5 * 0.4 * x / D) < 2.0 / nz
    # 60 rows, as in figure 2(e): the top row's mean stays well above 0.05 for x <= 4
    case = bagnold_case(mesh__nx=16, mesh__nz=60)
    res = run_steady(case, write=False, quiet=True, psi_mesh="uniform")
    top = res.U[-1] @ res.semi.tables.mean
    assert top.min() > 0.05, top.min()


def test_shipped_fig2e_steady_case():
    """``cases/fig2e-steady.toml`` (160 x 60, graded psi mesh, about 1 s): the steady state of
    figure 2(f).  At x = 3.99 the lower shock (phi = 0.8 crossing) is at z = 0.35 and the
    surface value is 0.229, as in the transient 160 x 60 run's steady state (0.35, 0.229);
    bounds: one row (hz = 1/60) and 0.03.  The top row's means stay above 0.3: no pure
    species-2 row."""
    from pathlib import Path

    case = dgseg.Case.from_toml(Path(__file__).parents[1] / "cases" / "fig2e-steady.toml")
    res = dgseg.run(case, write=False, quiet=True)
    s = res.summary
    assert s["mode"] == "steady" and s["mass_balance"] < 1e-12
    assert s["phi_min"] >= -1e-14 and s["phi_max"] <= 1 + 1e-14
    z = np.linspace(0.0, 1.0, 6001)
    phi = res.phi_at_points(np.full_like(z, 3.99), z)
    z_shock = z[np.nonzero(phi < 0.8)[0][0]]
    assert abs(z_shock - 0.35) < 1.0 / 60, z_shock
    assert abs(phi[-1] - 0.229) < 0.03, phi[-1]
    means = res.U @ res.semi.tables.mean
    assert means[-1].min() > 0.25
