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

Particles (:class:`ParticleSeriesWriter`) move, so each snapshot has its own point set: a
Polyvertex grid per snapshot on ``/snapshots/NNNNN/position`` with point fields beside it and the
shared ``/snapshots/connectivity``; root 1-D datasets hold a time series measured more often than
snapshots are taken (they are buffered and stored with the next snapshot and at ``close``).  The
same copy-and-rename and signal holding apply.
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
    """Write a text file (UTF-8) through a temporary file and ``os.replace``."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write a binary file through a temporary file and ``os.replace``."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class _AtomicH5:
    """An HDF5 file changed only through a renamed copy (module docstring); ``h5_path`` is set
    by the subclass."""

    h5_path: Path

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


class XdmfSeriesWriter(_AtomicH5):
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


class ParticleSeriesWriter(_AtomicH5):
    """Particle snapshots and a measured time series in ``NAME.h5`` + ``NAME.xdmf`` (module
    docstring): root datasets ``series`` (1-D, one entry per :meth:`append` row) and
    ``/snapshots/NNNNN/{position, radius, species, velocity}`` with ``time`` attributes."""

    def __init__(
        self, h5_path: Path, xdmf_path: Path, series: tuple[str, ...], attrs: dict | None = None
    ) -> None:
        self.h5_path = Path(h5_path)
        self.xdmf_path = Path(xdmf_path)
        self.series = tuple(series)
        self.rows: list[dict[str, float]] = []  # measured, not yet in the file
        self.nrows = 0  # rows in the file
        self.snap_times: list[float] = []
        self.npoints = 0
        self.closed = False
        with deferred(), h5py.File(self.h5_path, "w") as f:
            for key, value in (attrs or {}).items():
                f.attrs[key] = value
            for name in self.series:
                f.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            f.create_group("snapshots")
        self._write_xdmf()

    def append(self, row: dict[str, float]) -> None:
        """One measurement (a value for every name in ``series``), stored with the next write."""
        self.rows.append({name: float(row[name]) for name in self.series})

    def _store_rows(self, f: h5py.File) -> None:
        n = self.nrows + len(self.rows)
        for name in self.series:
            ds = f[name]
            ds.resize((n,))
            ds[self.nrows : n] = [row[name] for row in self.rows]

    def snapshot(self, t: float, x: Array, radius: Array, species: Array, velocity: Array) -> None:
        """Append a snapshot at time ``t`` (and the rows measured so far)."""
        k = len(self.snap_times)
        n = x.shape[0]

        def change(path: Path) -> None:
            with h5py.File(path, "a") as f:
                self._store_rows(f)
                snap = f["snapshots"]
                if "connectivity" not in snap:
                    snap["connectivity"] = np.arange(n, dtype=np.int64)[:, None]
                g = snap.create_group(f"{k:05d}")
                g.attrs["time"] = t
                g["position"] = x
                g["radius"] = radius
                g["species"] = species.astype(np.int32)
                g["velocity"] = velocity

        with deferred():
            self._update(change)
            self.nrows += len(self.rows)
            self.rows.clear()
            self.npoints = self.npoints or n
            self.snap_times.append(float(t))
            self._write_xdmf()

    def close(self, attrs: dict | None = None) -> None:
        """Store the remaining rows and the root ``attrs``; later calls do nothing."""
        if self.closed:
            return

        def change(path: Path) -> None:
            with h5py.File(path, "a") as f:
                self._store_rows(f)
                for key, value in (attrs or {}).items():
                    f.attrs[key] = value

        with deferred():
            self._update(change)
            self.nrows += len(self.rows)
            self.rows.clear()
            self.closed = True

    def _write_xdmf(self) -> None:
        h5 = escape(self.h5_path.name)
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
        atomic_write_text(self.xdmf_path, text)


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
