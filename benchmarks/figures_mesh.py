"""The README's figure-2(a) picture with the mesh edges (``[plot] mesh = true``).

Runs a case in a temporary directory with ``plot.mesh = true`` and the snapshot time ``--time``
added to ``plot.times``, draws its figures with ``dgseg.api.plot`` and copies the picture of the
step nearest ``--time`` (scene z: the space-time picture) to ``--out``.  The defaults make
``docs/img/fig2a-mesh.png``: figure 2(a) of TBT14 (the homogeneous-inflow section at t = 1) on a
coarse uniform 40 x 15 mesh, so that the elements can be seen.  An adaptive case takes the same
command, with its own mesh::

    python benchmarks/figures_mesh.py
    python benchmarks/figures_mesh.py --case cases/OTHER.toml --set            # the case as is
    python benchmarks/figures_mesh.py --case cases/column-graded-adaptive.toml --set \\
        --out docs/img/column-graded-adaptive-mesh.png

``--set KEY=VALUE ...`` replaces the default changes (TOML values: ``mesh.nx=80``,
``plot.exact_lines=false``); ``--set`` alone runs the case unchanged.  It prints what it drew and
writes ``benchmarks/results/figures_mesh.json`` (``--name``) with the element and edge counts.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)
import numpy as np

import dgseg
from dgseg import api

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CASE = ROOT / "cases" / "fig2a-homogeneous-simple-shear.toml"
DEFAULT_SET = ["mesh.nx=40", "mesh.nz=15", "time.end=1.0", "plot.exact_lines=false"]


def parse_set(items: list[str]) -> dict:
    """``KEY=VALUE`` pairs as dotted changes for ``Case.replace`` (values parsed as TOML)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"figures_mesh: --set {item!r}: expected KEY=VALUE")
        out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", type=Path, default=DEFAULT_CASE)
    ap.add_argument("--set", nargs="*", default=DEFAULT_SET, metavar="KEY=VALUE")
    ap.add_argument("--time", type=float, default=1.0, help="snapshot time (scene xz)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "fig2a-mesh.png")
    ap.add_argument("--name", default="figures_mesh", help="results file name")
    ap.add_argument("--outdir", type=Path, default=_common.RESULTS)
    args = ap.parse_args(argv)
    case = dgseg.Case.from_toml(args.case)
    changes = parse_set(args.set) | {"plot.mesh": True}
    if case.scene == "xz":
        times = list(case.data.get("plot", {}).get("times", []))
        changes.setdefault("plot.times", sorted(set(times) | {args.time}))
    case = case.replace(changes)
    with tempfile.TemporaryDirectory() as tmp:
        result = dgseg.run(case, tmp, quiet=True)
        drawn = api.plot(case, tmp)
        if case.scene == "xz":
            pick = min(drawn, key=lambda d: abs(d["time"] - args.time))
        else:
            pick = drawn[0]
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(pick["path"], args.out)
    edges = np.asarray(pick["edges"])
    row = {
        "case": args.case.name,
        "changes": changes,
        "picture": str(args.out.resolve().relative_to(ROOT))
        if args.out.resolve().is_relative_to(ROOT)
        else str(args.out),
        "time": pick.get("time"),
        "elements": pick.get("elements", result.summary.get("elements_final")),
        "edges": int(edges.shape[0]),
        "elements_max": result.summary.get("elements_max"),
        "wall_time": result.summary.get("wall_time"),
    }
    print(f"{'case':<40} {'t':>6} {'elements':>9} {'edges':>7}  picture")
    t = "-" if row["time"] is None else f"{row['time']:g}"
    print(f"{row['case']:<40} {t:>6} {row['elements']!s:>9} {row['edges']:>7}  {row['picture']}")
    args.outdir.mkdir(parents=True, exist_ok=True)
    doc = {"picture": row, **_common.record()}
    (args.outdir / f"{args.name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
