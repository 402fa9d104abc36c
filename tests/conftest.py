"""Shared case builders for the DG tests: small dicts in the case-file format."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import dgseg


def _merge(base: dict, changes: dict) -> dict:
    out = copy.deepcopy(base)
    for dotted, value in changes.items():
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(parts[-1], None)
        else:
            node[parts[-1]] = value
    return out


COLUMN = {
    "name": "column",
    "scene": "z",
    "mixture": {"flux": "tunuguntla", "size_ratio": 2.0, "density_ratio": 1.0, "a": 1.0},
    "flow": {"S": 1.0},
    "initial": {"kind": "uniform", "phi": 0.5},
    "mesh": {"nz": 50},
    "solver": {"order": 1, "limiter": "tvb", "cfl": 0.9, "integrator": "ssprk3"},
    "time": {"end": 1.0},
    "output": {"every": 1.0},
}

SECTION = {
    "name": "section",
    "scene": "xz",
    "mixture": {"flux": "tunuguntla", "size_ratio": 1.26, "density_ratio": 0.5, "a": 3},
    "flow": {"velocity": "linear", "alpha": 0.0, "shear_rate": "constant", "S": 1.5},
    "inflow": {"kind": "homogeneous", "phi0": 0.6},
    "initial": {"kind": "uniform", "phi": 0.6},
    "mesh": {"length": 1.4, "nx": 14, "nz": 10},
    "solver": {"order": 1, "limiter": "venkat", "cfl": 0.9, "integrator": "ssprk3"},
    "time": {"end": 8.0, "steady_tol": 1e-9},
    "output": {"every": 8.0},
}


def column_case(**changes) -> dgseg.Case:
    """A scene-z case; keyword names use '__' for '.', e.g. mesh__nz=100."""
    return dgseg.Case.from_dict(
        _merge(COLUMN, {k.replace("__", "."): v for k, v in changes.items()})
    )


def section_case(**changes) -> dgseg.Case:
    """A scene-xz case (figure 2(a) parameters on a short domain); '__' stands for '.'."""
    return dgseg.Case.from_dict(
        _merge(SECTION, {k.replace("__", "."): v for k, v in changes.items()})
    )


def l1_error_column(result, exact_of_z, npts: int = 16) -> float:
    """int_0^1 |phi_h - phi| dz with an npts Gauss rule per element."""
    semi = result.semi
    s, w = np.polynomial.legendre.leggauss(npts)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    z = (semi.z0[:, None] + semi.h * s[None, :]).ravel()
    err = np.abs(result.phi_at_points(None, z) - exact_of_z(z))
    return float((err.reshape(semi.nz, npts) * w).sum() * semi.h)


def observed_orders(h, err) -> np.ndarray:
    """log(e_i / e_{i+1}) / log(h_i / h_{i+1}) for a refinement sequence."""
    h, err = np.asarray(h, float), np.asarray(err, float)
    return np.log(err[:-1] / err[1:]) / np.log(h[:-1] / h[1:])


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path / "out"
