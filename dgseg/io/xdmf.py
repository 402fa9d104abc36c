"""XDMF 3 + HDF5 time series that ParaView, ``meshio.xdmf.TimeSeriesReader`` and pyvista read.

Layout of ``NAME.h5``:

* ``/mesh/points`` (npoints, 3) and ``/mesh/cells`` (ncells, nverts): the output mesh;
* ``/steps/NNNNNN/<field>``: point fields of step N (one dataset per step, as meshio expects);
* ``/raw/NNNNNN/<name>``: raw arrays of step N (the DG coefficients, for restart);
* ``/time``: the times of the steps written so far.

``NAME.xdmf`` has one Uniform grid per step inside a Temporal collection, each with its own
Geometry and Topology items pointing at the shared ``/mesh`` datasets (no XInclude, which not
every reader resolves).

Nothing is lost, and nothing is left half-written: a step is appended to a copy of the HDF5
file (``NAME.h5.tmp``), which is flushed to disk and then renamed over ``NAME.h5``; the XDMF file
is rewritten the same way afterwards.  So at every instant ``NAME.h5`` is a complete, closed
HDF5 file, and ``NAME.xdmf`` lists only steps it holds: a kill -9, a crash or a full disk in the
middle of a write leaves the previous version.  HDF5 itself has no journal, which is why the
file is never modified in place.  The copy costs O(file size) per step; past
``COPY_LIMIT_BYTES`` (512 MiB) steps are appended in place instead (then a crash during a write
can still damage the file; the run prints a note when it switches).  SIGINT and SIGTERM are
held back while a step is written and delivered right after.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path
from xml.sax.saxutils import escape

import h5py
import numpy as np

from ..interrupt import deferred

Array = np.ndarray

COPY_LIMIT_BYTES = 512 * 2**20

XDMF_CELL = {3: "Triangle", 4: "Quadrilateral", 2: "Polyline", 1: "Polyvertex"}


def atomic_write_text(path: Path, text: str) -> None:
    """Write a text file through a temporary file and ``os.replace``."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class XdmfSeriesWriter:
    """Append-only writer of a time series of point fields on a fixed mesh (module docstring)."""

    def __init__(
        self,
        outdir: Path,
        name: str,
        points: Array,
        cells: Array,
        attrs: dict | None = None,
        restart: bool = False,
    ) -> None:
        self.xdmf_path = Path(outdir) / f"{name}.xdmf"
        self.h5_path = Path(outdir) / f"{name}.h5"
        self.points = np.ascontiguousarray(points, dtype=float)
        self.cells = np.ascontiguousarray(cells, dtype=np.int64)
        self.steps: list[tuple[float, list[str]]] = []
        if restart:
            self._reopen()
            return
        with deferred(), h5py.File(self.h5_path, "w") as f:
            f["mesh/points"] = self.points
            f["mesh/cells"] = self.cells
            f.create_dataset("time", shape=(0,), maxshape=(None,), dtype=float)
            for key, value in (attrs or {}).items():
                f.attrs[key] = value
        self._write_xdmf()

    def _reopen(self) -> None:
        with h5py.File(self.h5_path, "r") as f:
            times = f["time"][()]
            for i, t in enumerate(times):
                self.steps.append((float(t), sorted(f[f"steps/{i:06d}"].keys())))

    def write_step(self, t: float, fields: dict[str, Array], raw: dict[str, Array] | None = None):
        """Append step ``t`` with point ``fields`` and ``raw`` arrays (module docstring)."""
        i = len(self.steps)

        def append(path: Path) -> None:
            with h5py.File(path, "a") as f:
                for key, value in fields.items():
                    f[f"steps/{i:06d}/{key}"] = np.asarray(value, dtype=float)
                for key, value in (raw or {}).items():
                    f[f"raw/{i:06d}/{key}"] = np.asarray(value)
                f[f"steps/{i:06d}"].attrs["time"] = t
                ds = f["time"]
                ds.resize((i + 1,))
                ds[i] = t

        with deferred():
            self._update(append)
            self.steps.append((float(t), sorted(fields)))
            self._write_xdmf()

    def _update(self, change) -> None:
        """Apply ``change(path)`` to a copy of the HDF5 file and rename it into place."""
        if self.h5_path.stat().st_size > COPY_LIMIT_BYTES:
            if not getattr(self, "_noted", False):
                print(
                    f"dgseg: {self.h5_path.name} is over {COPY_LIMIT_BYTES >> 20} MiB: appending "
                    "steps in place from now on",
                    file=sys.stderr,
                )
                self._noted = True
            change(self.h5_path)
            return
        tmp = self.h5_path.with_name(self.h5_path.name + ".tmp")
        try:
            shutil.copyfile(self.h5_path, tmp)
            change(tmp)
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.replace(tmp, self.h5_path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def truncate(self, nsteps: int) -> None:
        """Forget steps after the first ``nsteps`` (used by restart)."""

        def cut(path: Path) -> None:
            with h5py.File(path, "a") as f:
                for i in range(nsteps, len(self.steps)):
                    for group in ("steps", "raw"):
                        if f"{group}/{i:06d}" in f:
                            del f[f"{group}/{i:06d}"]
                f["time"].resize((nsteps,))

        with deferred():
            self._update(cut)
            self.steps = self.steps[:nsteps]
            self._write_xdmf()

    def _write_xdmf(self) -> None:
        h5 = escape(self.h5_path.name)
        npts, nv = self.points.shape[0], self.cells.shape[1]
        ncell = self.cells.shape[0]
        topo = XDMF_CELL[nv]
        per = f' NodesPerElement="{nv}"' if topo in ("Polyline", "Polyvertex") else ""
        lines = [
            '<?xml version="1.0"?>',
            '<Xdmf Version="3.0">',
            "  <Domain>",
            '    <Grid Name="TimeSeries" GridType="Collection" CollectionType="Temporal">',
        ]
        for i, (t, names) in enumerate(self.steps):
            lines += [
                f'      <Grid Name="step{i:06d}" GridType="Uniform">',
                f'        <Time Value="{t!r}"/>',
                f'        <Topology TopologyType="{topo}" NumberOfElements="{ncell}"{per}>',
                f'          <DataItem DataType="Int" Precision="8" Format="HDF" '
                f'Dimensions="{ncell} {nv}">{h5}:/mesh/cells</DataItem>',
                "        </Topology>",
                '        <Geometry GeometryType="XYZ">',
                f'          <DataItem DataType="Float" Precision="8" Format="HDF" '
                f'Dimensions="{npts} 3">{h5}:/mesh/points</DataItem>',
                "        </Geometry>",
            ]
            for name in names:
                lines += [
                    f'        <Attribute Name="{escape(name)}" AttributeType="Scalar" '
                    'Center="Node">',
                    f'          <DataItem DataType="Float" Precision="8" Format="HDF" '
                    f'Dimensions="{npts}">{h5}:/steps/{i:06d}/{escape(name)}</DataItem>',
                    "        </Attribute>",
                ]
            lines.append("      </Grid>")
        lines += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
        atomic_write_text(self.xdmf_path, "\n".join(lines))


def read_series(xdmf_path: str | os.PathLike) -> tuple[Array, Array, list[float], list[dict]]:
    """Read a series back with meshio: points, cells, times, point data per step."""
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(xdmf_path)) as reader:
        points, cells = reader.read_points_cells()
        times, data = [], []
        for k in range(reader.num_steps):
            t, pd, _ = reader.read_data(k)
            times.append(t)
            data.append(pd)
    return points, cells[0].data, times, data
