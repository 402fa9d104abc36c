"""``dgseg.dg.section_lean``: a p = 0 section with one Gauss point per face gives the same
right-hand side and inflow rate as the two-point one, to round-off, where that is exact (linear
shear, constant inflow data along the faces, any S(z)); and it refuses the cases where it is
not."""

import numpy as np
import pytest

from dgseg.dg.section_lean import lean_section
from dgseg.dg.semidiscretisation import Section2D
from dgseg.dg.tables import tables_2d
from dgseg.physics import BagnoldProfile, LinearShear, SegregationFlux, bagnold_S


def _section(p=0, phi_in=lambda z: 0.6 + 0 * np.asarray(z), velocity=None, **kw):
    kw = kw or {"S": 1.5}
    vel = velocity or LinearShear(0.5)
    return Section2D(tables_2d(p), 23, 11, 1.4, SegregationFlux(2.0004), vel, phi_in, **kw)


@pytest.mark.parametrize("bagnold_s", [False, True])
def test_same_rhs_as_two_face_points(bagnold_s):
    kw = {"S_of_z": lambda z: bagnold_S(z, 1.26, 0.5, 3, 0.1)} if bagnold_s else {}
    semi = _section(**kw)
    lean = lean_section(semi)
    assert lean.tables.wf.size == 1 and semi.tables.wf.size == 2
    rng = np.random.default_rng(3)
    for _ in range(3):
        U = rng.uniform(0.0, 1.0, size=semi.shape)
        a, ra = semi.rhs(U)
        b, rb = lean.rhs(U)
        assert np.max(np.abs(a - b)) <= 1e-13 * np.max(np.abs(a))
        assert rb == pytest.approx(ra, rel=1e-14)


def test_refuses_where_one_point_is_not_exact():
    with pytest.raises(ValueError, match="p = 0"):
        lean_section(_section(p=1))
    with pytest.raises(ValueError, match="linear shear"):
        lean_section(_section(velocity=BagnoldProfile()))
    with pytest.raises(ValueError, match="vary along the faces"):
        lean_section(_section(phi_in=lambda z: np.asarray(z)))
