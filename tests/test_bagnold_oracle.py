"""An oracle for the Bagnold shear rate written from the paper's formulas, not from
``dgseg.physics``: TBT14 (3.11) gives the shear rate

    gamma_dot = [(tan theta - mu_c) / (k s_bar)] sqrt(1.5 g cos theta H (1 - z)),
    s_bar = sum_v phi^v (s^v)^a      (v = 1, 2; s^1 = 1, s^2 = s, phi^1 = phi, phi^2 = 1 - phi),

and the segregation flux of the constant-shear-rate law, (s^a - r) F(phi) with
F = phi (1 - phi) / s_bar (TBT14 (2.9): s_bar = phi + (1 - phi) s^a is its denominator), carries
the shear rate as a factor.  With every constant lumped into M this is (3.12):

    z-flux = -(s^a - r) M sqrt(1 - z) phi (1 - phi) / s_bar / s_bar.

The tests compare that product, built species by species, with what the solver uses, and a
p = 0 column's right-hand side with one assembled here from a brute-force Godunov flux.
"""

from __future__ import annotations

import numpy as np
import pytest

import dgseg
from dgseg.runs.compose import build_semidiscretisation


def s_bar(phi, s, a):
    """Pressure-weighted mean grain size of TBT14 (3.11), summed over the two species."""
    fractions = (phi, 1.0 - phi)
    sizes = (1.0, s)
    return sum(f * d**a for f, d in zip(fractions, sizes, strict=True))


def bagnold_z_flux(phi, z, s, r, a, M):
    """The z-flux of TBT14 (3.12) from (3.11): -(s^a - r) M gamma(z, phi) phi (1 - phi) / s_bar."""
    gamma = np.sqrt(1.0 - z) / s_bar(phi, s, a)  # (3.11) with its constants in M
    return -(s**a - r) * M * gamma * phi * (1.0 - phi) / s_bar(phi, s, a)


CASES = [(1.26, 0.5, 3.0, 0.1), (2.0, 1.0, 1.0, 1.0), (0.8, 2.0, 2.0, 0.5), (1.5, 3.375, 3.0, 1)]


@pytest.mark.parametrize("s, r, a, M", CASES)
def test_solver_flux_is_the_papers_bagnold_flux(s, r, a, M):
    case = _column(s, r, a, M, nz=8)
    semi = build_semidiscretisation(case)
    phi = np.linspace(0.0, 1.0, 101)[:, None]
    z = np.linspace(0.0, 1.0, 57)[None, :]
    want = bagnold_z_flux(phi, z, s, r, a, M)
    got = -semi.S_of_z(z) * semi.flux.F(phi)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    # the wave speed bound covers every |d(flux)/d phi| (central differences, fine grid)
    ph = np.linspace(1e-6, 1.0 - 1e-6, 20001)
    d = np.abs(np.gradient(bagnold_z_flux(ph, 0.0, s, r, a, M), ph))
    assert d.max() <= semi.wave_speed * (1.0 + 1e-6)
    assert d.max() >= semi.wave_speed * (1.0 - 1e-3)  # and it is not a loose bound


def _column(s, r, a, M, nz):
    return dgseg.Case.from_dict(
        {
            "name": "bagnold-oracle",
            "scene": "z",
            "mixture": {"size_ratio": s, "density_ratio": r, "a": a},
            "flow": {"shear_rate": "bagnold", "M": M},
            "initial": {"phi": 0.5},
            "mesh": {"nz": nz},
            "solver": {"order": 0, "limiter": "none"},
            "time": {"end": 1.0},
        }
    )


def _godunov_brute(phiL, phiR, g):
    """min (phiL <= phiR) or max of g over the interval between the states, on a fine grid."""
    lo, hi = min(phiL, phiR), max(phiL, phiR)
    vals = g(np.concatenate([np.linspace(lo, hi, 20001), [lo, hi]]))
    return vals.min() if phiL <= phiR else vals.max()


@pytest.mark.parametrize("s, r, a, M", CASES)
def test_p0_column_rhs_equals_an_independent_assembly(s, r, a, M):
    nz = 12
    semi = build_semidiscretisation(_column(s, r, a, M, nz))
    rng = np.random.default_rng(3)
    phi = rng.uniform(0.0, 1.0, nz)
    L, inflow = semi.rhs(phi[:, None].copy())
    h = 1.0 / nz
    G = np.zeros(nz + 1)  # walls at z = 0 and z = 1 carry no flux
    for f in range(1, nz):
        zf = f * h
        G[f] = _godunov_brute(
            phi[f - 1], phi[f], lambda p, zf=zf: bagnold_z_flux(p, zf, s, r, a, M)
        )
    want = (G[:-1] - G[1:]) / h
    np.testing.assert_allclose(L[:, 0], want, rtol=1e-7, atol=1e-9)
    assert inflow == 0.0
