"""A lean p = 0 section: one Gauss point per face where that integrates the face fluxes exactly.

``tables.tables_2d`` uses ``p + 2`` Gauss points along every face, two at p = 0, where the
traces are constants.  The face pass is then most of a p = 0 right-hand side
(``docs/performance.md``, "Section speed"): the Godunov flux of every z-face is evaluated at
both points, and every x-face flux and lifting is done twice.  One point (the midpoint rule)
gives the same fluxes, to round-off, when the integrands are linear along the faces:

* z-faces: ``-S(z) F(phi)`` with z fixed along the face and phi constant: a constant, for any
  shear rate S(z);
* x-faces: ``u(z) phi`` with phi constant: linear in z for the linear shear
  (``physics.LinearShear``, TBT14 (3.10)), not for the Bagnold profile;
* the inflow side: ``u(z) phi_in(z)``, linear only where the inflow data are constant along
  each face (the homogeneous inflow of figure 2(a) to (d); not a graded inflow).

:func:`lean_section` builds that section from a p = 0 one, and refuses (``ValueError``, the
reason in one line) where one point would change the fluxes by more than round-off.  It is not
wired to a case key: the lead decides whether ``solver``'s p = 0 sections use it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..physics import LinearShear
from .semidiscretisation import Section2D
from .tables import Tables2D


def lean_face_tables(t: Tables2D) -> Tables2D:
    """``t`` (p = 0) with the one-point (midpoint) rule along the faces."""
    if t.p != 0:
        raise ValueError(f"one face point is exact for constant traces only (p = 0), not p = {t.p}")
    one = np.ones((1, 1))
    return dataclasses.replace(
        t, sf=np.array([0.5]), wf=np.array([1.0]), TW=one, TE=one, TS=one, TN=one
    )


def lean_section(semi: Section2D) -> Section2D:
    """The p = 0 section ``semi`` with one Gauss point per face (module docstring).

    Raises ``ValueError`` unless p = 0, the velocity is the linear shear, there is no
    diffusion and no sub-cell blending, and every inflow side's data are constant along each
    face (compared at the two face points of ``semi``, exactly).
    """
    if semi.tables.p != 0:
        raise ValueError(f"a lean section needs p = 0, not p = {semi.tables.p}")
    if not isinstance(semi.velocity, LinearShear):
        name = type(semi.velocity).__name__
        raise ValueError(f"one point integrates u(z) phi exactly for the linear shear, not {name}")
    if semi.D or semi.D_of_z is not None or semi.subcell is not None:
        raise ValueError("a lean section has no diffusion and no sub-cell blending")
    for side, ghost in (("west", semi.ghost_west), ("east", semi.ghost_east)):
        if ghost is not None and not np.all(ghost == ghost[..., :1]):
            raise ValueError(
                f"the inflow data at the {side} side vary along the faces: one point would "
                "change the inflow flux"
            )
    return dataclasses.replace(semi, tables=lean_face_tables(semi.tables), phi_in=None)
