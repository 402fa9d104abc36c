"""The chute's construction: base slice, fill counts, no overlaps, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from dgseg.dpm.chute import FillError, Mixture, build_chute, make_base, random_packing
from dgseg.dpm.system import Contact


def min_gap(x, rad, L, W, rows=None):
    """Smallest surface gap over all pairs with the first particle in ``rows`` (O(N^2): fine
    for a test)."""
    rows = slice(None) if rows is None else rows
    d = x[rows, None, :] - x[None, :, :]
    d[..., 0] -= L * np.rint(d[..., 0] / L)
    d[..., 1] -= W * np.rint(d[..., 1] / W)
    dist = np.linalg.norm(d, axis=2) - (rad[rows, None] + rad[None, :])
    np.fill_diagonal(dist, np.inf)  # rows start at particle 0: the diagonal is i == j
    return dist.min()


@pytest.fixture(scope="module")
def base():
    return make_base(6.0, 4.0, 1)


def test_base_slice(base):
    bx, zwall = base
    z = bx[:, 2]
    assert z.max() <= 1e-12 and z.min() >= -2.4 * 0.5 - 1e-12  # [h - 3.4 r, h - r] shifted
    assert zwall == pytest.approx(z.min() - 0.5)
    # a rough but complete layer: 1.2 d of dense packing, about 1.4 particles per unit area
    assert 1.0 < len(bx) / (6.0 * 4.0) < 2.0


def test_fill_counts_no_overlap_and_seed(base):
    mix = Mixture.paper(1.4, 2.0, 0.5, 6.0 * 4.0 * 3.0)
    a = build_chute(mix, (6.0, 4.0), 26.0, 3, contact=Contact(), base=base)
    sp = a.sp[: a.nflow]
    assert (np.sum(sp == 1), np.sum(sp == 2)) == (mix.n1, mix.n2)
    assert np.allclose(a.rad[: a.nflow][sp == 2], 0.5 * mix.d2)
    # no fill particle overlaps another or the base (the settled base itself keeps its
    # settling overlaps, about 1e-3, irrelevant since base particles do not interact)
    assert min_gap(a.x, a.rad, 6.0, 4.0, rows=slice(0, a.nflow)) > 0.0
    assert a.x[: a.nflow, 2].min() > 0.5  # the fill starts above the base
    b = build_chute(mix, (6.0, 4.0), 26.0, 3, contact=Contact(), base=base)
    c = build_chute(mix, (6.0, 4.0), 26.0, 4, contact=Contact(), base=base)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    assert a.g[0] == pytest.approx(np.sin(np.radians(26.0)))


def test_random_packing_refuses_what_cannot_fit():
    rad = np.full(50, 0.5)
    x = random_packing(rad, 5.0, 5.0, 0.0, 0.3, 1)
    assert min_gap(x, rad, 5.0, 5.0) > 0.0
    with pytest.raises(FillError):
        random_packing(rad, 5.0, 5.0, 0.0, 5.0, 1, tries=20)  # denser than spheres can pack
