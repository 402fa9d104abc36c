"""Writers: HDF5 time series and particle snapshots, the XDMF 3 index that ParaView and
``meshio.xdmf.TimeSeriesReader`` read, and JSON."""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any

import h5py
import numpy as np

SERIES = (
    "time",
    "com_1",
    "com_2",
    "com_bulk",
    "D_com",
    "velocity_x",
    "kinetic_energy",
    "max_overlap",
)


class H5Writer:
    """``NAME.h5``: root 1-D series (``SERIES``), ``/snapshots/NNNNN/{position, radius, species,
    velocity}`` and the shared ``/snapshots/connectivity``; ``NAME.xdmf`` rewritten after every
    snapshot so a partial run can be opened."""

    def __init__(self, h5path: pathlib.Path, xdmf_path: pathlib.Path, attrs: dict[str, Any]):
        self.h5path = h5path
        self.xdmf_path = xdmf_path
        self.f = h5py.File(h5path, "w")
        for k, v in attrs.items():
            self.f.attrs[k] = v
        for name in SERIES:
            self.f.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        self.snap = self.f.create_group("snapshots")
        self.snap_times: list[float] = []
        self.npoints = 0

    def append(self, row: dict[str, float]) -> None:
        for name in SERIES:
            ds = self.f[name]
            ds.resize((ds.shape[0] + 1,))
            ds[-1] = row[name]

    def snapshot(
        self, t: float, x: np.ndarray, radius: np.ndarray, species: np.ndarray, velocity: np.ndarray
    ) -> None:
        n = x.shape[0]
        if "connectivity" not in self.snap:
            self.snap.create_dataset("connectivity", data=np.arange(n, dtype=np.int64)[:, None])
            self.npoints = n
        g = self.snap.create_group(f"{len(self.snap_times):05d}")
        g.attrs["time"] = t
        g.create_dataset("position", data=x)
        g.create_dataset("radius", data=radius)
        g.create_dataset("species", data=species.astype(np.int32))
        g.create_dataset("velocity", data=velocity)
        self.snap_times.append(float(t))
        self.f.flush()
        self.write_xdmf()

    def write_xdmf(self) -> None:
        h5 = self.h5path.name
        n = self.npoints

        def item(path: str, dims: str, ntype: str = "Float", prec: int = 8) -> str:
            return (
                f'<DataItem Dimensions="{dims}" NumberType="{ntype}" Precision="{prec}" '
                f'Format="HDF">{h5}:{path}</DataItem>'
            )

        grids = []
        for k, t in enumerate(self.snap_times):
            p = f"/snapshots/{k:05d}"
            grids.append(
                f'      <Grid Name="step_{k:05d}" GridType="Uniform">\n'
                f'        <Time Value="{t!r}"/>\n'
                f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
                f'NodesPerElement="1">\n'
                f"          {item('/snapshots/connectivity', f'{n} 1', 'Int')}\n"
                f"        </Topology>\n"
                f'        <Geometry GeometryType="XYZ">\n'
                f"          {item(p + '/position', f'{n} 3')}\n"
                f"        </Geometry>\n"
                f'        <Attribute Name="radius" AttributeType="Scalar" Center="Node">\n'
                f"          {item(p + '/radius', str(n))}\n"
                f"        </Attribute>\n"
                f'        <Attribute Name="species" AttributeType="Scalar" Center="Node">\n'
                f"          {item(p + '/species', str(n), 'Int', 4)}\n"
                f"        </Attribute>\n"
                f'        <Attribute Name="velocity" AttributeType="Vector" Center="Node">\n'
                f"          {item(p + '/velocity', f'{n} 3')}\n"
                f"        </Attribute>\n"
                f'        <Attribute Name="position" AttributeType="Vector" Center="Node">\n'
                f"          {item(p + '/position', f'{n} 3')}\n"
                f"        </Attribute>\n"
                f"      </Grid>\n"
            )
        text = (
            '<?xml version="1.0"?>\n'
            '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">\n'
            "  <Domain>\n"
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "".join(grids)
            + "    </Grid>\n  </Domain>\n</Xdmf>\n"
        )
        tmp = self.xdmf_path.with_suffix(".xdmf.tmp")
        tmp.write_text(text)
        tmp.replace(self.xdmf_path)

    def close(self, attrs: dict[str, Any] | None = None) -> None:
        if self.f:
            for k, v in (attrs or {}).items():
                self.f.attrs[k] = v
            self.f.close()
            self.f = None


def read_series(h5path: pathlib.Path) -> dict[str, np.ndarray]:
    with h5py.File(h5path, "r") as f:
        return {k: f[k][()] for k in SERIES if k in f}


def jsonable(obj: Any) -> Any:
    """NaN/inf become null and numpy scalars plain numbers, so the file is strict JSON."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: pathlib.Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")
    tmp.replace(path)
