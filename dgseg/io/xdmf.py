"""XDMF 3 + HDF5 time series that ParaView, ``meshio.xdmf.TimeSeriesReader`` and pyvista read.

Layout of ``NAME.h5``:

* ``/mesh/points`` (npoints, 3) and ``/mesh/cells`` (ncells, nverts): the output mesh;
* ``/steps/NNNNNN/<field>``: point fields of step N (one dataset per step, as meshio expects);
* adapted meshes (``[mesh] levels > 0``): ``/steps/NNNNNN/points`` and ``cells`` for a step
  whose mesh differs from the one before (the attribute ``mesh`` of every step group names the
  group holding its mesh, ``/mesh`` or a step's), and cell fields (the refinement level) in
  ``/steps/NNNNNN/cell_data/<field>``;
* ``/raw/NNNNNN/<name>``: raw arrays of step N (the DG coefficients, for restart);
* ``/time``: the times of the steps written so far.

``NAME.xdmf`` has one Uniform grid per step inside a Temporal collection, each with its own
Geometry and Topology items pointing at the shared ``/mesh`` datasets, or at the step's own
mesh on an adapted mesh (no XInclude, which not every reader resolves).  ParaView and pyvista
read the mesh of every step; ``meshio.xdmf.TimeSeriesReader`` reads the mesh of the first step
only (its ``read_data(k)`` gives the fields of step k on its own mesh), so
:func:`read_series` takes the points and cells of each step from the HDF5 file.

Nothing is lost, and nothing is left half-written: a step is appended to a copy of the HDF5
file (``NAME.h5.tmp``), which is flushed to disk and then renamed over ``NAME.h5``; the XDMF file
is rewritten the same way afterwards (it appears with the first step: an empty Temporal
collection is not a series meshio reads).  So at every instant ``NAME.h5`` is a complete, closed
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

MESH_SETS = ("points", "cells")  # the datasets of a step's own mesh (not fields)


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
        # per step: the group holding its mesh and its cell fields (adapted meshes)
        self.step_mesh: list[str] = []
        self.step_cell_fields: list[list[str]] = []
        self._mesh_shapes: dict[str, tuple[int, int, int]] = {
            "/mesh": (self.points.shape[0], self.cells.shape[0], self.cells.shape[1])
        }
        self._last_mesh: tuple[Array, Array, str] = (self.points, self.cells, "/mesh")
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
                g = f[f"steps/{i:06d}"]
                names = [k for k in g if isinstance(g[k], h5py.Dataset) and k not in MESH_SETS]
                self.steps.append((float(t), sorted(names)))
                path = str(g.attrs.get("mesh", "/mesh"))
                self.step_mesh.append(path)
                cd = g.get("cell_data")
                self.step_cell_fields.append(sorted(cd.keys()) if cd is not None else [])
                if path not in self._mesh_shapes:
                    c = f[f"{path}/cells"]
                    self._mesh_shapes[path] = (f[f"{path}/points"].shape[0], *c.shape)
            if self.step_mesh:
                path = self.step_mesh[-1]
                self._last_mesh = (f[f"{path}/points"][()], f[f"{path}/cells"][()], path)

    def write_step(
        self,
        t: float,
        fields: dict[str, Array],
        raw: dict[str, Array] | None = None,
        mesh: tuple[Array, Array] | None = None,
        cell_fields: dict[str, Array] | None = None,
    ):
        """Append step ``t`` with point ``fields`` and ``raw`` arrays (module docstring); on an
        adapted mesh also its ``mesh`` (points, cells), stored only if it changed, and
        ``cell_fields``."""
        i = len(self.steps)
        mesh_path, new_mesh = self._mesh_of_step(i, mesh)
        cell_fields = cell_fields or {}
        for key in list(fields) + list(cell_fields):
            if key in MESH_SETS:
                raise ValueError(f"a field may not be called {key!r}")

        def append(path: Path) -> None:
            with h5py.File(path, "a") as f:
                for key, value in fields.items():
                    f[f"steps/{i:06d}/{key}"] = np.asarray(value, dtype=float)
                for key, value in cell_fields.items():
                    f[f"steps/{i:06d}/cell_data/{key}"] = np.asarray(value, dtype=float)
                if new_mesh is not None:
                    f[f"steps/{i:06d}/points"] = new_mesh[0]
                    f[f"steps/{i:06d}/cells"] = new_mesh[1]
                for key, value in (raw or {}).items():
                    f[f"raw/{i:06d}/{key}"] = np.asarray(value)
                f[f"steps/{i:06d}"].attrs["time"] = t
                if mesh is not None:
                    f[f"steps/{i:06d}"].attrs["mesh"] = mesh_path
                ds = f["time"]
                ds.resize((i + 1,))
                ds[i] = t

        with deferred():
            self._update(append)
            self.steps.append((float(t), sorted(fields)))
            self.step_mesh.append(mesh_path)
            self.step_cell_fields.append(sorted(cell_fields))
            if new_mesh is not None:
                self._last_mesh = (new_mesh[0], new_mesh[1], mesh_path)
                self._mesh_shapes[mesh_path] = (
                    new_mesh[0].shape[0],
                    *new_mesh[1].shape,
                )
            self._write_xdmf()

    def _mesh_of_step(
        self, i: int, mesh: tuple[Array, Array] | None
    ) -> tuple[str, tuple[Array, Array] | None]:
        """The group holding step i's mesh, and the arrays to store if it is a new one."""
        if mesh is None:
            return "/mesh", None
        pts = np.ascontiguousarray(mesh[0], dtype=float)
        cells = np.ascontiguousarray(mesh[1], dtype=np.int64)
        lp, lc, path = self._last_mesh
        if pts.shape == lp.shape and cells.shape == lc.shape:
            if np.array_equal(pts, lp) and np.array_equal(cells, lc):
                return path, None
        return f"/steps/{i:06d}", (pts, cells)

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
            self.step_mesh = self.step_mesh[:nsteps]
            self.step_cell_fields = self.step_cell_fields[:nsteps]
            self._write_xdmf()

    def _write_xdmf(self) -> None:
        if not self.steps:
            # an empty Temporal collection is not a readable series (meshio refuses it): the
            # XDMF file appears with the first step
            self.xdmf_path.unlink(missing_ok=True)
            return
        h5 = escape(self.h5_path.name)
        lines = [
            '<?xml version="1.0"?>',
            '<Xdmf Version="3.0">',
            "  <Domain>",
            '    <Grid Name="TimeSeries" GridType="Collection" CollectionType="Temporal">',
        ]
        for i, (t, names) in enumerate(self.steps):
            mpath = self.step_mesh[i] if i < len(self.step_mesh) else "/mesh"
            npts, ncell, nv = self._mesh_shapes[mpath]
            topo = XDMF_CELL[nv]
            per = f' NodesPerElement="{nv}"' if topo in ("Polyline", "Polyvertex") else ""
            lines += [
                f'      <Grid Name="step{i:06d}" GridType="Uniform">',
                f'        <Time Value="{t!r}"/>',
                f'        <Topology TopologyType="{topo}" NumberOfElements="{ncell}"{per}>',
                f'          <DataItem DataType="Int" Precision="8" Format="HDF" '
                f'Dimensions="{ncell} {nv}">{h5}:{mpath}/cells</DataItem>',
                "        </Topology>",
                '        <Geometry GeometryType="XYZ">',
                f'          <DataItem DataType="Float" Precision="8" Format="HDF" '
                f'Dimensions="{npts} 3">{h5}:{mpath}/points</DataItem>',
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
            cell_names = self.step_cell_fields[i] if i < len(self.step_cell_fields) else []
            for name in cell_names:
                lines += [
                    f'        <Attribute Name="{escape(name)}" AttributeType="Scalar" '
                    'Center="Cell">',
                    f'          <DataItem DataType="Float" Precision="8" Format="HDF" '
                    f'Dimensions="{ncell}">{h5}:/steps/{i:06d}/cell_data/{escape(name)}'
                    "</DataItem>",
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
        if not self.snap_times:
            self.xdmf_path.unlink(missing_ok=True)  # as XdmfSeriesWriter: none until a snapshot
            return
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


def read_series_meshes(
    xdmf_path: str | os.PathLike,
) -> list[tuple[float, Array, Array, dict[str, Array], dict[str, Array]]]:
    """Every step of a series on an adapted mesh: (time, points, cells, point data, cell data).

    The fields come through meshio's ``TimeSeriesReader``, the mesh of each step from the
    group the step's ``mesh`` attribute names (module docstring).
    """
    import meshio

    xdmf_path = Path(xdmf_path)
    out = []
    with meshio.xdmf.TimeSeriesReader(str(xdmf_path)) as reader:
        reader.read_points_cells()
        with h5py.File(xdmf_path.with_suffix(".h5"), "r") as f:
            for k in range(reader.num_steps):
                t, pd, cd = reader.read_data(k)
                path = str(f[f"steps/{k:06d}"].attrs.get("mesh", "/mesh"))
                pts, cells = f[f"{path}/points"][()], f[f"{path}/cells"][()]
                cdata = {name: v[0] for name, v in cd.items()}
                out.append((t, pts, cells, pd, cdata))
    return out
