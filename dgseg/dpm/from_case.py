"""The chute of a resolved ``[dpm]`` case: its mixture (``Mixture.paper``, TBT14's species in
the box ``dpm.box``) and the system ``chute.build_chute`` makes of it, the same for the native
run (``run.simulate``) and the initial state handed to LAMMPS (``lammps.native_start``)."""

from __future__ import annotations

from typing import Any

from .chute import Mixture, base_for, build_chute
from .system import Contact

# [dpm] base_mass: the base particles' mass in the reduced mass of the base (and wall) contacts;
# None: infinitely heavy, so the flowing particle's mass m_i (dgseg's default); "unit": 1, the
# mean particle mass, as MercuryDPM's driver for TBT14 sets it (m = m_i/(m_i + 1))
BASE_MASS = {"flowing": None, "unit": 1.0}


def mixture(d: dict[str, Any]) -> Mixture:
    """The two species of the case: ``dpm.size_ratio``, ``dpm.density_ratio``, ``dpm.phi``
    (volume fraction of species 1) filling the box ``dpm.box``."""
    L, W, H = d["box"]
    return Mixture.paper(d["size_ratio"], d["density_ratio"], d["phi"], L * W * H)


def chute(d: dict[str, Any], mix: Mixture, *, threads: int, base=None):
    """The chute of the case for ``mix`` on ``threads`` threads: the rough base (``base``, or
    ``dpm.base``: ``chute.base_for``, built on one thread, so that it is the same for any
    ``threads``) under the flowing particles placed by ``build_chute``, with the contact law
    ``dpm.tc``, ``dpm.restitution``, ``dpm.friction`` and the base mass ``dpm.base_mass``
    (``BASE_MASS``) in the reduced mass of the base contacts."""
    L, W, _ = d["box"]
    contact = Contact(d["tc"], d["restitution"], d["friction"])
    if base is None:
        base = base_for(d.get("base", "slice"), L, W, d["seed"], contact=contact)
    return build_chute(
        mix,
        (L, W),
        d["angle"],
        d["seed"],
        contact=contact,
        dt=d["dt"],
        skin=d["skin"],
        threads=threads,
        overlap_limit=d["overlap_limit"],
        base=base,
        base_mass=BASE_MASS[d.get("base_mass", "flowing")],
    )
