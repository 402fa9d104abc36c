"""The adaptive section against uniform meshes: L1 error, CPU time and elements per level.

    python benchmarks/adaptive_section.py [--quick] [--no-peer]

The problem is ``problems.section_error``'s: figure 2(a) with basal slip alpha = 0.5 (L = 1.4,
S = 1.5, homogeneous inflow phi0 = 0.6), p = 1 with the smooth limiter, time stepping to the
steady state (tolerance 1e-8, at most t = 20); L1 error against the exact steady section
(``dgseg.exact``, the JSON's ``l1_error``).  ``levels = 0..4`` on a 10 x 5 coarse mesh beside
uniform meshes of (10 x 5) 2^L elements (the finest elements of level L).  Each level runs
adaptively twice: with the default ``[adapt] every = 2`` (``adaptive``) and with
``every = EVERY`` (``adaptive_every``: the mesh is adapted 8x less often, with the wider band
of refined neighbours that ``AdaptiveSection2D.band_for`` gives for it; the steady state's
error is that of the default, docs/numerics.md gives the difference).  Times
are CPU seconds of the whole ``dgseg.run`` call (``time.process_time``: the machine is shared,
wall time is not comparable between runs), the medians of ``repeats`` runs alternating the
three; the first (compiling) run of each kind is discarded.

The FV peer (``peer/pyclaw_peer.py``, PyClaw classic, MC limiter, the same section with
alpha = 0.5, run to the same steady tolerance) runs once per uniform mesh of ``PEER_MESHES``
in the same run; its ``l1_error`` is the same 6 x 6 midpoint L1 as dgseg's (its cells
constant), its ``cpu_seconds`` the CPU time of its time loop only (setup and build excluded).
Skipped with ``--no-peer`` or without clawpack.

The cheaper configurations (``fast``, same problem, medians of ``repeats`` runs, alternating):

* ``p1_fast``: p = 1, ``solver.limiter = "venkat_fused"`` (venkat and bounds in one pass on the
  tree) and ``solver.integrator = "ssprk3_2"`` (a 1.43x longer step of two stages), adapted
  every ``EVERY`` steps, at ``FAST_P1_LEVELS``;
* ``p0``: p = 0 (one unknown per element, as the peer's cells), ``bounds`` (a no-op at p = 0),
  ``ssprk10_2`` (the 9x longer step of ten stages), adapted every ``P0_EVERY`` steps, at
  ``P0_LEVELS``.

Both use the band of refined neighbours of ``AdaptiveSection2D.band_for`` (the smallest elements
a wave can cross between adaptations), as every adaptive run here does.  Each runs also with
mesh sequencing (``*_seq``: ``[adapt] sequence = true`` with its defaults, ``dg/sequencing.py``:
the allowed level raised by one each time the run is steady on it, from level 0, the step that
of the current level, at most two refined neighbours above level 0 (``SEQUENCED_BAND``);
adapted every ``SEQ_EVERY`` steps),
alternating with the run without it at every repeat, and ``p0_seq_20x10``
is p = 0 sequenced on a 20 x 10 base mesh at ``P0_20_LEVELS`` (the finest elements of 10 x 5
with one level more).  Each is compared with the cheapest peer grid of ``PEER_MESHES`` (and
``PEER_FINE``, finer grids run once each, in turn, for the errors below the 320 x 160 grid's)
that reaches its error (``speedup_vs_peer``), and with the peer's CPU time interpolated in
log-log to the same error between the two grids that bracket it (``peer_interpolated``,
``speedup_vs_peer_interpolated``, as ``work_precision.crossover`` interpolates), the fairer
figure where the next grid up overshoots the error by much.

Writes ``benchmarks/results/adaptive_section.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import _common  # noqa: I001  (pins BLAS threads before numpy is imported; this checkout first)
import numpy as np

import dgseg
from dgseg.physics import LinearShear
from dgseg.problems import section_case

NX, NZ = 10, 5
EVERY = 16
PEER_MESHES = [(40, 20), (80, 40), (160, 80), (320, 160)]
#: finer peer grids, run in turn (once each) until one reaches the smallest dgseg error: the steps
#: between 320 x 160 and 640 x 320 keep the grid that "reaches the same error" from being up to
#: 2^3 times the cost of one that just misses it
PEER_FINE = [(400, 200), (480, 240), (560, 280), (640, 320)]
FAST_P1_LEVELS = (3, 4, 5)
P0_LEVELS = (4, 5, 6)
P0_EVERY = 2
P0_20_LEVELS = (3, 4, 5)
FAST = {
    "p1_fast": dict(solver__limiter="venkat_fused", solver__integrator="ssprk3_2"),
    "p0": dict(solver__order=0, solver__limiter="bounds", solver__integrator="ssprk10_2"),
}
SEQ = dict(adapt__sequence=True)  # mesh sequencing with the defaults of dgseg.case
#: ``[adapt] every`` of the sequenced rows: above the start level their shocks stand still and
#: the band is at most two neighbours whatever ``every`` is (``dg/sequencing.py``), so they adapt as
#: seldom as the p = 1 rows
SEQ_EVERY = EVERY


def case(levels: int, nx: int = NX, nz: int = NZ, every: int | None = None, **extra) -> dgseg.Case:
    """The benchmark problem (module docstring) on nx x nz coarse elements with ``levels``
    (``extra``: more case changes, ``FAST``)."""
    changes = dict(
        flow__alpha=0.5,
        mesh__nx=nx,
        mesh__nz=nz,
        solver__order=1,
        solver__limiter="venkat",
        time__end=20.0,
        time__steady_tol=1e-8,
        output__every=20.0,
        compare="exact",
    )
    if levels:
        changes["mesh__levels"] = levels
    if every is not None:
        changes["adapt__every"] = every
    return section_case(**(changes | extra))


def run_peer(nx: int, nz: int) -> dict:
    """The peer on the uniform nx x nz grid (module docstring)."""
    from peer import pyclaw_peer
    from work_precision import NMID, section_means_exact

    c = case(0, nx, nz)
    vel = LinearShear(c.flow.alpha)
    r = pyclaw_peer.run_section(
        c.k,
        c.S,
        vel.u,
        lambda z: np.full_like(z, c.inflow.phi0),
        c.initial.phi,
        c.mesh.length,
        nx,
        nz,
        c.time.end,
        c.time.steady_tol,
    )
    assert NMID == 6  # the midpoints of l1_error_section
    ex, _ = section_means_exact(c, nx, nz)
    err = float(np.abs(r["q"][:, :, None, None] - ex).mean(axis=(2, 3)).sum())
    return {
        "mesh": [nx, nz],
        "l1_error": err * c.mesh.length / (nx * nz),
        "cpu_seconds": r["cpu"],
        "steps": r["steps"],
        "steady": r["steady"],
        "final_time": r["final_time"],
    }


def cheapest_peer(peer: list[dict], error: float) -> dict | None:
    """The cheapest peer run with an L1 error at or below ``error`` (None if none)."""
    ok = [r for r in peer if r["l1_error"] <= error]
    return min(ok, key=lambda r: r["cpu_seconds"]) if ok else None


def peer_interpolated(peer: list[dict], error: float) -> float | None:
    """The peer's CPU seconds to ``error``, interpolated in log-log between the grids that
    bracket it (``work_precision.crossover`` on the peer's ladder, coarsest grid first)."""
    from work_precision import crossover

    runs = sorted(
        (
            {
                "error": r["l1_error"],
                "cpu": r["cpu_seconds"],
                "wall": r["cpu_seconds"],
                "nx": r["mesh"][0],
                "nz": r["mesh"][1],
            }
            for r in peer
        ),
        key=lambda r: r["nx"],
    )
    c = crossover(runs, error)
    return None if c is None else c["cpu_interpolated"]


def measure(c: dgseg.Case) -> tuple[float, dict]:
    t0 = time.process_time()
    res = dgseg.run(c, write=False, quiet=True)
    return time.process_time() - t0, res.summary


def row(s: dict, cpu: list[float]) -> dict:
    return {
        "l1_error": s["l1_error"],
        "cpu_seconds": statistics.median(cpu),
        "cpu_all": cpu,
        "steps": s["steps"],
        "final_time": s["final_time"],
        "steady": s["steady"],
        "elements_final": s["elements_final"],
        "elements_max": s["elements_max"],
        "dofs_max": s["dofs_max"],
        "mass_balance": s["mass_balance"],
    }


def fast_row(name: str, L: int, s: dict, cpu: list[float]) -> dict:
    """A row of ``fast`` (printed), with the levels started of a sequenced run."""
    r = {"levels": L, **row(s, cpu)}
    if "sequence" in s:
        r["sequence"] = s["sequence"]
    print(
        f"{name} L = {L}: L1 {r['l1_error']:.3e} in {r['cpu_seconds']:.2f} s CPU "
        f"({r['elements_final']} elements, max {r['elements_max']}, {r['steps']} steps)",
        flush=True,
    )
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="levels 0..1, one repeat, no peer")
    ap.add_argument("--no-peer", action="store_true", help="skip the PyClaw peer")
    args = ap.parse_args()
    top = 1 if args.quick else 4
    repeats = 1 if args.quick else 3
    measure(case(1))  # compile the kernels of both kinds
    measure(case(0))
    rows = []
    for L in range(top + 1):
        cpu = {"ada": [], "every": [], "uni": []}
        for _ in range(repeats):  # alternating, so a change of load hits all alike
            c, sa = measure(case(L))
            cpu["ada"].append(c)
            c, se = measure(case(L, every=EVERY))
            cpu["every"].append(c)
            c, su = measure(case(0, NX * 2**L, NZ * 2**L))
            cpu["uni"].append(c)
        ada, eve, uni = row(sa, cpu["ada"]), row(se, cpu["every"]), row(su, cpu["uni"])
        rows.append(
            {
                "levels": L,
                "adaptive": ada,
                "adaptive_every": eve,
                "uniform": uni,
                "uniform_mesh": [NX * 2**L, NZ * 2**L],
            }
        )
        print(
            f"L = {L}: adaptive L1 {ada['l1_error']:.3e} in {ada['cpu_seconds']:.2f} s CPU "
            f"({ada['elements_final']} elements, max {ada['elements_max']}, {ada['steps']} "
            f"steps); every {EVERY}: L1 {eve['l1_error']:.3e} in {eve['cpu_seconds']:.2f} s "
            f"(max {eve['elements_max']}); uniform {NX * 2**L} x {NZ * 2**L}: L1 "
            f"{uni['l1_error']:.3e} in {uni['cpu_seconds']:.2f} s CPU ({uni['steps']} steps)",
            flush=True,
        )
    fast = {}
    if not args.quick:
        measure(case(1, every=EVERY, **FAST["p1_fast"]))  # compile
        measure(case(1, every=P0_EVERY, **FAST["p0"]))
        for name, levels, every in (
            ("p1_fast", FAST_P1_LEVELS, EVERY),
            ("p0", P0_LEVELS, P0_EVERY),
        ):
            kinds = {name: (FAST[name], every), f"{name}_seq": (FAST[name] | SEQ, SEQ_EVERY)}
            for k, (changes, ev) in kinds.items():
                fast[k] = {"every": ev, "changes": changes, "rows": []}
            for L in levels:
                n = 1 if L == levels[-1] else repeats  # the finest: one run (minutes)
                cpu = {k: [] for k in kinds}
                s = {}
                for _ in range(n):  # alternating, so a change of load hits both alike
                    for k, (changes, ev) in kinds.items():
                        c, s[k] = measure(case(L, every=ev, **changes))
                        cpu[k].append(c)
                for k in kinds:
                    fast[k]["rows"].append(fast_row(k, L, s[k], cpu[k]))
        changes = FAST["p0"] | SEQ | dict(mesh__nx=2 * NX, mesh__nz=2 * NZ)
        fast["p0_seq_20x10"] = {"every": SEQ_EVERY, "changes": changes, "rows": []}
        for L in P0_20_LEVELS:
            n = 1 if L == P0_20_LEVELS[-1] else repeats
            cpu, s = [], None
            for _ in range(n):
                c, s = measure(case(L, 2 * NX, 2 * NZ, every=SEQ_EVERY, **FAST["p0"] | SEQ))
                cpu.append(c)
            fast["p0_seq_20x10"]["rows"].append(fast_row("p0_seq_20x10", L, s, cpu))
    peer = []
    if not (args.quick or args.no_peer):
        try:
            import clawpack  # noqa: F401
        except ImportError:
            print("no clawpack: the peer is skipped")
        else:
            for nx, nz in PEER_MESHES:
                r = run_peer(nx, nz)
                peer.append(r)
                print(
                    f"peer {nx} x {nz}: L1 {r['l1_error']:.3e} in {r['cpu_seconds']:.2f} s CPU",
                    flush=True,
                )
            need = min([r["l1_error"] for f in fast.values() for r in f["rows"]] + [np.inf])
            for nx, nz in PEER_FINE:  # finer grids until one reaches the smallest error
                if need >= min(r["l1_error"] for r in peer) / 1.02:
                    break
                r = run_peer(nx, nz)
                peer.append(r)
                print(
                    f"peer {nx} x {nz}: L1 {r['l1_error']:.3e} in {r['cpu_seconds']:.2f} s CPU",
                    flush=True,
                )
            for name, f in fast.items():
                for r in f["rows"]:
                    best = cheapest_peer(peer, 1.02 * r["l1_error"])
                    r["peer_same_error"] = best
                    interp = peer_interpolated(peer, r["l1_error"])
                    r["peer_interpolated"] = interp
                    if interp is not None:
                        r["speedup_vs_peer_interpolated"] = interp / r["cpu_seconds"]
                    if best is not None:
                        r["speedup_vs_peer"] = best["cpu_seconds"] / r["cpu_seconds"]
                        print(
                            f"{name} L = {r['levels']} {r['steps']} steps: peer "
                            f"{best['mesh'][0]} x {best['mesh'][1]} in "
                            f"{best['cpu_seconds']:.2f} s: "
                            f"{r['speedup_vs_peer']:.2f}x; interpolated to the same error "
                            f"{interp:.2f} s: {interp / r['cpu_seconds']:.2f}x",
                            flush=True,
                        )
            for r in rows:
                best = cheapest_peer(peer, 1.02 * r["adaptive_every"]["l1_error"])
                r["peer_same_error"] = best
                if best is not None:
                    r["speedup_vs_peer"] = best["cpu_seconds"] / r["adaptive_every"]["cpu_seconds"]
                    print(
                        f"L = {r['levels']}: peer {best['mesh'][0]} x {best['mesh'][1]} reaches "
                        f"it in {best['cpu_seconds']:.2f} s: {r['speedup_vs_peer']:.1f}x",
                        flush=True,
                    )
    out = {
        "coarse_mesh": [NX, NZ],
        "every": EVERY,
        "rows": rows,
        "fast": fast,
        "peer": peer,
        **_common.record(),
    }
    name = "adaptive_section_quick.json" if args.quick else "adaptive_section.json"
    path = _common.RESULTS / name
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path.relative_to(_common.ROOT)}")


if __name__ == "__main__":
    main()
