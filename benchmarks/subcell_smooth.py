"""The smooth column with sub-cell shock capturing: L1 errors and observed orders, p = 2, 3.

    python benchmarks/subcell_smooth.py

The smooth problem of ``dgseg.problems`` (``SMOOTH_SEQUENCES``: meshes and CFL per p, oracle
``smooth_exact``) with ``solver.limiter = "bounds"`` (no shock capturing), ``"subcell"`` (the
default weight) and ``"subcell"`` with the bounds part of the weight
(``dgseg.dg.subcell.BOUNDS``); the largest weight left on the finest mesh.  Writes
benchmarks/results/subcell_smooth.json.
"""

from __future__ import annotations

import _common as C  # noqa: I001  (pins BLAS threads before numpy is imported)
import numpy as np

import dgseg
from dgseg import problems as P
from dgseg.dg import subcell
from dgseg.dg.fields import project_initial
from dgseg.dg.timestepping import integrate
from dgseg.runs.compose import build_semidiscretisation, make_limiter

VARIANTS = (("bounds", False), ("subcell", False), ("subcell", True))


def sequence(p: int, limiter: str, bounds: bool) -> dict:
    subcell.BOUNDS = bounds
    _, meshes, cfl = P.SMOOTH_SEQUENCES[p]
    errs, alpha_max = [], 0.0
    for nz in meshes:
        case = P.column_case(
            mixture__size_ratio=P.SMOOTH_K,
            mesh__nz=nz,
            solver__order=p,
            solver__limiter=limiter,
            solver__cfl=cfl,
            time__end=P.SMOOTH_T_END,
        )
        semi = build_semidiscretisation(case)
        U0 = project_initial(semi, P.smooth_phi_initial)
        dt = cfl * semi.stable_dt()
        st = integrate(U0, 0.0, P.SMOOTH_T_END, dt, semi.rhs, make_limiter(case, semi), "ssprk3")
        res = dgseg.Result({}, U=st.U, semi=semi, case=case)
        errs.append(P.l1_error_column(res, P.smooth_exact))
        if semi.subcell is not None:
            alpha_max = float(semi.subcell.alpha(st.U).max())
    subcell.BOUNDS = False
    orders = P.observed_orders(1.0 / np.array(meshes), errs)
    return {
        "p": p,
        "limiter": limiter,
        "bounds": bounds,
        "meshes": list(meshes),
        "errors": errs,
        "orders": [float(o) for o in orders],
        "alpha_max_finest": alpha_max,
    }


def main() -> None:
    C.set_threads(1)
    rows = [sequence(p, lim, b) for p in (2, 3) for lim, b in VARIANTS]
    for r in rows:
        name = r["limiter"] + (" + bounds part" if r["bounds"] else "")
        errs = ", ".join(f"{e:.2e}" for e in r["errors"])
        orders = ", ".join(f"{o:.2f}" for o in r["orders"])
        print(
            f"p = {r['p']} {name:>22}: {errs}  orders {orders}  alpha {r['alpha_max_finest']:.2f}"
        )
    out = {"runs": rows}
    out.update(C.record())
    print(f"wrote {C.write_json('subcell_smooth', out, None, False)}")


if __name__ == "__main__":
    main()
