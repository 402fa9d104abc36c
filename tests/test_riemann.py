"""The Godunov flux against a brute-force min/max over a fine grid of phi (issue 2)."""

import numpy as np
import pytest

from dgseg.dg.riemann import godunov_flux, upwind_flux
from dgseg.physics import BagnoldSegregationFlux, SegregationFlux

GRID = np.linspace(0.0, 1.0, 20001)


def brute_force(phiL, phiR, a, b, flux):
    lo, hi = min(phiL, phiR), max(phiL, phiR)
    phi = np.concatenate([GRID[(GRID >= lo) & (GRID <= hi)], [lo, hi]])
    g = a * phi + b * flux.F(phi)
    return g.min() if phiL <= phiR else g.max()


@pytest.mark.parametrize("k", [0.03, 0.125, 0.7, 1.0, 2.0, 8.0, 30.0])
@pytest.mark.parametrize("nz", [1.0, -1.0])
@pytest.mark.parametrize("S", [1.5, -0.4])
def test_godunov_matches_brute_force(k, nz, S):
    """z-faces (a = 0, b = -n_z S) and oblique faces (a != 0): error below the grid spacing."""
    flux = SegregationFlux(k)
    rng = np.random.default_rng(int(1000 * k) + int(10 * S) + int(nz))
    phiL, phiR = rng.random(200), rng.random(200)
    phiL[:20], phiR[:20] = 0.0, 1.0  # the states of the segregated solution
    phiL[20:40], phiR[20:40] = 1.0, 0.0
    for a in (0.0, 0.3, -1.7):
        b = -nz * S
        G = godunov_flux(phiL, phiR, a, b, flux)
        ref = np.array([brute_force(l, r, a, b, flux) for l, r in zip(phiL, phiR, strict=True)])
        # g is smooth with |g'| <= |a| + |b| max|F'|, so the grid optimum is within
        # (grid spacing)^2 * |g''| of the true one; 1e-7 is far above that and far below O(1).
        assert np.max(np.abs(G - ref)) < 1e-7
        # the closed form is never beaten by the grid: min is <= and max is >= every sample
        rising = phiL <= phiR
        assert np.all(G[rising] <= ref[rising] + 1e-15)
        assert np.all(G[~rising] >= ref[~rising] - 1e-15)


@pytest.mark.parametrize(
    "flux", [SegregationFlux(0.3), SegregationFlux(1.0), BagnoldSegregationFlux(2.0)]
)
def test_godunov_consistency(flux):
    """G(phi, phi) = g(phi) to round-off."""
    phi = np.linspace(0.0, 1.0, 101)
    for a, b in ((0.0, 1.5), (0.0, -2.0), (0.7, 0.0)):
        assert np.allclose(
            godunov_flux(phi, phi, a, b, flux), a * phi + b * flux.F(phi), rtol=0, atol=1e-15
        )


def test_bagnold_flux_brute_force():
    """The Bagnold flux (TBT14 (3.12)) on z-faces, for k on both sides of 1."""
    for k in (0.5, 2.0):
        flux = BagnoldSegregationFlux(k)
        rng = np.random.default_rng(3)
        phiL, phiR = rng.random(300), rng.random(300)
        for b in (1.0, -1.0):
            G = godunov_flux(phiL, phiR, 0.0, b, flux)
            ref = [brute_force(l, r, 0.0, b, flux) for l, r in zip(phiL, phiR, strict=True)]
            assert np.max(np.abs(G - ref)) < 1e-7


def test_upwind_is_godunov_of_linear_flux():
    phiL, phiR = np.array([0.2, 0.9]), np.array([0.7, 0.1])
    assert np.allclose(upwind_flux(phiL, phiR, 2.0), 2.0 * phiL)
    assert np.allclose(upwind_flux(phiL, phiR, -2.0), -2.0 * phiR)
