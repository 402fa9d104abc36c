"""Case files: parse and validate, the one place for every key, its default and its range.

A case is a TOML file (``tomllib``) or the same nested dict in Python.  Validation happens before
any work starts and stops at the first problem with a :class:`dgseg.errors.CaseError` that
names the key, the value and what is allowed.  ``docs/case-format.md`` documents every key;
``tests/test_case.py`` checks that the two agree.

The keys are declared on the engine of ``dgseg.schema``.  ``kind = "dpm"`` and ``kind = "sweep"``
cases belong to the particle model: their ``[dpm]`` and ``[sweep]`` tables are declared and
checked by ``dgseg.dpm.params`` on the same engine and land resolved in ``case.data``
(docs/case-format-dpm.md).
"""

from __future__ import annotations

import copy
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from .dpm import params as dpm_params
from .errors import CaseError, unknown_key_error
from .physics import FLUX_LAWS, make_flux, mixture_k
from .schema import ABSENT, FRACTION, POSITIVE, REQUIRED, Key, check_table
from .schema import choice as _choice
from .schema import schema_markdown as _schema_markdown

#: The values of ``solver.integrator`` (``dgseg.dg.timestepping.INTEGRATORS``, kept here as a
#: literal so that validating a case loads no numerics; tests/test_integrators.py compares).
INTEGRATORS = (
    "euler",
    "ssprk2",
    "ssprk3",
    "ssprk3_2",
    "ssprk4_2",
    "ssprk5_2",
    "ssprk10_2",
    "ssprk4_3",
    "ssprk9_3",
    "ssprk10_4",
    "ck2n54",
)

#: ``[adapt] sequence``: the allowed level at t = 0 and the steadiness (mean |dphi/dt|) at which
#: the next level is allowed (``dgseg.dg.sequencing``; docs/numerics.md gives the measurements).
SEQUENCE_START = 0
SEQUENCE_TOL = 1e-2

TOP: dict[str, Key] = {
    "name": Key("str", doc="basename of the outputs (letters, digits, '.', '_', '-')"),
    "kind": _choice("dg", "dg", "exact", "dpm", "sweep", doc="what to compute"),
    "scene": _choice(REQUIRED, "z", "xz", doc="x-independent column or chute section"),
    "compare": _choice("none", "none", "exact", doc="report errors against the exact solution"),
}

TABLES: dict[str, dict[str, Key]] = {
    "mixture": {
        "flux": _choice("tunuguntla", *FLUX_LAWS, doc="F(phi), TBT14 (2.9)"),
        "size_ratio": Key("float", REQUIRED, **POSITIVE, doc="s = s2/s1"),
        "density_ratio": Key("float", 1.0, **POSITIVE, doc="r = rho2/rho1"),
        "a": Key("float", 3.0, **POSITIVE, doc="pressure-scaling exponent, k = s**a"),
    },
    "flow": {
        "velocity": _choice("linear", "linear", "bagnold", doc="bulk velocity u(z)"),
        "alpha": Key("float", 0.0, **FRACTION, doc="basal slip of the linear profile"),
        "shear_rate": _choice("constant", "constant", "bagnold", doc="constant S or (3.12)"),
        "S": Key("float", ABSENT, doc="segregation number (constant shear rate)"),
        "S0": Key("float", ABSENT, doc="S = S0 (s**a - r)"),
        "M": Key("float", ABSENT, **POSITIVE, doc="material parameter of (3.12)"),
        "D": Key("float", 0.0, lo=0.0, doc="remixing diffusivity, (D phi_z)_z (at the base)"),
    },
    "inflow": {
        "kind": _choice("homogeneous", "homogeneous", "normally-graded", doc="inflow at x = 0"),
        "phi0": Key("float", REQUIRED, **FRACTION, doc="species-1 flux fraction of the inflow"),
    },
    "initial": {
        "kind": _choice("uniform", "uniform", "normally-graded", doc="initial fill"),
        "phi": Key("float", REQUIRED, **FRACTION, doc="species-1 share of the fill"),
    },
    "mesh": {
        "length": Key("float", REQUIRED, **POSITIVE, doc="x in [0, length]"),
        "nx": Key("int", REQUIRED, lo=1, doc="elements along x"),
        "nz": Key("int", REQUIRED, lo=1, doc="elements along z"),
        "levels": Key(
            "int",
            ABSENT,
            lo=0,
            hi=12,
            default_text="`0`",
            doc="adaptive mesh: halve elements up to this often where needed (0: uniform)",
        ),
    },
    "adapt": {
        "indicator": _choice(
            "jump", "jump", "modal", doc="refinement indicator (see docs/numerics.md)"
        ),
        "refine": Key("float", 0.02, **POSITIVE, doc="refine where the indicator is above"),
        "coarsen": Key("float", 0.005, lo=0.0, doc="coarsen where it is below (< refine)"),
        "every": Key("int", 2, lo=1, doc="adapt the mesh every this many time steps"),
        "stepping": _choice(
            "python",
            "python",
            "compiled",
            "local",
            doc="column loop: adapt in Python, compiled, or local time steps (numerics.md)",
        ),
        "kink": Key(
            "float",
            0.0,
            lo=0.0,
            doc="also refine where the slope of the element means changes by more than this"
            " (h times its jump; 0: off; stepping compiled or local)",
        ),
        "kink_level": Key(
            "int",
            ABSENT,
            lo=1,
            default_text="mesh.levels",
            doc="the kink indicator refines below this level only (stepping local)",
        ),
        "lts_K": Key(
            "int", 3, lo=1, hi=12, doc="stepping local: 2^K smallest steps per macro step"
        ),
        "buffer": _choice(
            "symmetric",
            "symmetric",
            "directed",
            doc="stepping local: marks spread both ways, or ahead of a feature by its speed",
        ),
        "sequence": Key(
            "bool",
            False,
            doc="mesh sequencing: raise the allowed level by one each time the run is steady"
            " on it to adapt.sequence_tol (scene xz, numerics.md)",
        ),
        "sequence_start": Key(
            "int",
            ABSENT,
            lo=0,
            default_text=f"`{SEQUENCE_START}`",
            doc="sequence: the allowed level at t = 0 (below mesh.levels)",
        ),
        "sequence_tol": Key(
            "float",
            ABSENT,
            **POSITIVE,
            default_text=f"`{SEQUENCE_TOL:g}`",
            doc="sequence: raise the level when steady to this (as time.steady_tol, and above it)",
        ),
    },
    "solver": {
        "order": Key("int", 1, lo=0, hi=3, doc="polynomial degree p"),
        "limiter": _choice(
            "auto",
            "auto",
            "none",
            "bounds",
            "tvb",
            "venkat",
            "subcell",
            "venkat_fused",
            doc="auto: subcell (p >= 2, column, x-march), bounds (D > 0), else venkat",
        ),
        "tvb_M": Key("float", 0.0, lo=0.0, doc="TVB constant M (0: TVD minmod)"),
        "venkat_K": Key("float", 5.0, lo=0.0, doc="smooth limiter: eps^2 = (K h)^3"),
        "subcell_alpha_max": Key(
            "float", 1.0, lo=0.0, hi=1.0, doc="subcell: largest finite-volume share per element"
        ),
        "cfl": Key("float", 0.9, lo=0.0, lo_open=True, hi=10.0, doc="fraction of stable step"),
        "integrator": _choice("ssprk3", *INTEGRATORS, doc="Runge-Kutta scheme, docs/numerics.md"),
        "dt": _choice("global", "global", "local", doc="step from global or per-element speeds"),
        "stepper": _choice(
            "python",
            "python",
            "compiled",
            doc="time loop in Python or compiled (xz)",
        ),
    },
    "time": {
        "end": Key("float", REQUIRED, **POSITIVE, doc="final time"),
        "steady_tol": Key("float", 0.0, lo=0.0, doc="stop when the mean |dphi/dt| is below"),
        "mode": _choice("transient", "transient", "steady", doc="time stepping or x-marching"),
    },
    "plot": {
        "figure": _choice("field", "field", "shock-lines", doc="phi snapshots or figure 1"),
        "times": Key("floatlist", ABSENT, lo=0.0, doc="snapshot times besides the last step"),
        "exact_lines": Key("bool", True, doc="draw the exact shock lines where they exist"),
        "mesh": Key("bool", False, doc="draw the element edges (the mesh of the step shown)"),
        "phi0": Key("floatlist", ABSENT, lo=0.0, hi=1.0, doc="inflow fractions (shock-lines)"),
    },
    "output": {
        "every": Key("float", ABSENT, **POSITIVE, doc="time between saved steps"),
        "subcells": Key("int", ABSENT, lo=1, hi=8, doc="sub-cells per element edge in XDMF"),
    },
}

# Which tables each (kind, scene) takes, and which are required.
SCENE_TABLES: dict[tuple[str, str], tuple[set[str], set[str]]] = {
    ("dg", "z"): (
        {"mixture", "flow", "initial", "mesh", "adapt", "solver", "time", "output", "plot"},
        {"mixture", "flow", "initial", "mesh", "time"},
    ),
    ("dg", "xz"): (
        {
            "mixture",
            "flow",
            "inflow",
            "initial",
            "mesh",
            "adapt",
            "solver",
            "time",
            "output",
            "plot",
        },
        {"mixture", "flow", "inflow", "initial", "mesh", "time"},
    ),
    ("exact", "z"): (
        {"mixture", "flow", "initial", "mesh", "time", "output", "plot"},
        {"mixture", "flow", "initial", "mesh", "time"},
    ),
    ("exact", "xz"): (
        {"mixture", "flow", "inflow", "mesh", "output", "plot"},
        {"mixture", "flow", "inflow", "mesh"},
    ),
}

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")

# The working set of the solver: coefficients, RK stages, quadrature values and output points,
# about 60 doubles per degree of freedom (measured: tracemalloc on a 160 x 60 p = 3 run).
BYTES_PER_DOF = 60 * 8


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 8 * 1024**3


class _View:
    """Read-only attribute view of one table of a resolved case (``case.mixture.size_ratio``)."""

    def __init__(self, table: str, data: dict[str, Any]) -> None:
        self._table = table
        self._data = data

    def __getattr__(self, key: str) -> Any:
        try:
            return self._data[key]
        except KeyError:
            raise AttributeError(f"{self._table}.{key} is not set in this case") from None

    def get(self, key: str, default: Any = None) -> Any:
        """The value of ``key`` or ``default``."""
        return self._data.get(key, default)

    def __repr__(self) -> str:
        return f"{self._table}({self._data})"


class Case:
    """A validated case: the resolved nested dict, defaults filled in (see module docstring).

    ``Case.from_toml(path)`` and ``Case.from_dict(d)`` validate; ``case.replace({"mesh.nx": 80})``
    gives a modified, re-validated copy (for scripts and refinement studies).
    """

    def __init__(self, data: dict[str, Any]) -> None:
        self.data = data

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Case:
        """Read and validate a TOML case file."""
        p = Path(path)
        try:
            text = p.read_bytes()
        except OSError as e:
            raise CaseError("case file", str(p), f"cannot be read ({e.strerror})") from None
        try:
            doc = tomllib.loads(text.decode("utf-8"))
        except UnicodeDecodeError:
            raise CaseError("case file", str(p), "must be UTF-8 text") from None
        except tomllib.TOMLDecodeError as e:
            raise CaseError("case file", str(p), f"is not valid TOML ({e})") from None
        return cls.from_dict(doc)

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Case:
        """Validate a case given as a nested dict (the TOML document)."""
        return cls(validate(doc))

    def replace(self, changes: dict[str, Any]) -> Case:
        """A re-validated copy with dotted keys changed, e.g. ``{"mesh.nx": 80}``."""
        raw = copy.deepcopy(self.data.get("_input", self.data))
        for dotted, value in changes.items():
            parts = dotted.split(".")
            node = raw
            for part in parts[:-1]:
                node = node.setdefault(part, {})
            node[parts[-1]] = value
        return Case.from_dict(raw)

    # -- access -------------------------------------------------------------------------------
    def __getattr__(self, key: str) -> Any:
        data = self.__dict__["data"]
        if key in data and isinstance(data[key], dict) and key != "_input":
            return _View(key, data[key])
        if key in data:
            return data[key]
        raise AttributeError(key)

    def to_dict(self) -> dict[str, Any]:
        """The resolved case as plain data (what the JSON output records)."""
        return {k: copy.deepcopy(v) for k, v in self.data.items() if k != "_input"}

    @property
    def k(self) -> float:
        """The flux law's ``k``: ``s**a``, or 1 for Gray & Thornton's flux (``FLUX_LAWS``)."""
        m = self.data["mixture"]
        return make_flux(m["flux"], mixture_k(m["size_ratio"], m["a"])).k

    @property
    def S(self) -> float | None:
        """The constant segregation number (None for the Bagnold shear rate)."""
        return self.data["flow"].get("S_resolved")

    def __repr__(self) -> str:
        return f"Case({self.data.get('name')!r}, kind={self.data.get('kind')!r})"


def validate(doc: dict[str, Any]) -> dict[str, Any]:
    """Validate a case document; returns the resolved dict (see module docstring)."""
    if not isinstance(doc, dict):
        raise CaseError("case", doc, "must be a TOML document (a table)")
    kind = TOP["kind"].check("kind", doc.get("kind", "dg"))
    if "name" not in doc:
        raise CaseError("name", "<missing>", "required: a string, the basename of the outputs")
    name = TOP["name"].check("name", doc["name"])
    if not NAME_RE.match(name):
        raise CaseError("name", name, "letters, digits, '.', '_' and '-', starting with a letter")
    if kind in ("dpm", "sweep"):
        # the particle tables, fully checked on the same engine (dgseg.dpm.params)
        return {"name": name, "kind": kind, **dpm_params.resolve(kind, doc)}

    top_keys = set(TOP)
    for key, value in doc.items():
        if not isinstance(value, dict) and key not in top_keys:
            raise unknown_key_error(key, top_keys | set(TABLES))
        if isinstance(value, dict) and key not in TABLES:
            raise unknown_key_error(key, top_keys | set(TABLES))
    if "scene" not in doc:
        raise CaseError("scene", "<missing>", f"required: {TOP['scene'].allowed()}")
    scene = TOP["scene"].check("scene", doc["scene"])
    compare = TOP["compare"].check("compare", doc.get("compare", "none"))
    allowed, required = SCENE_TABLES[(kind, scene)]
    for table in TABLES:
        if table in doc and table not in allowed:
            raise CaseError(
                f"[{table}]", "<table>", f"not used with kind = '{kind}', scene = '{scene}'"
            )
        if table in required and table not in doc:
            raise CaseError(f"[{table}]", "<missing>", f"required for scene = '{scene}'")

    data: dict[str, Any] = {"name": name, "kind": kind, "scene": scene, "compare": compare}
    mesh_keys = dict(TABLES["mesh"])
    if scene == "z":
        for key in ("length", "nx"):
            if key in doc.get("mesh", {}):
                raise CaseError(f"mesh.{key}", doc["mesh"][key], "only for scene 'xz'")
            mesh_keys.pop(key)
    for table in TABLES:
        if table not in allowed or (table in ("plot", "adapt") and table not in doc):
            continue
        keys = mesh_keys if table == "mesh" else TABLES[table]
        data[table] = check_table(table, doc.get(table, {}), keys)
    plot = data.get("plot", {})
    if plot.get("figure") == "shock-lines" and (kind, scene) != ("exact", "xz"):
        raise CaseError("plot.figure", "shock-lines", "only for kind = 'exact', scene = 'xz'")

    _resolve_limiter(data)
    _resolve_adapt(data)
    _resolve_solver_pairs(data)
    _resolve_flow(data)
    if compare == "exact" and kind != "dg":
        raise CaseError("compare", compare, "only for kind = 'dg'")
    if (kind == "exact" or compare == "exact") and data["flow"]["shear_rate"] != "constant":
        raise CaseError("flow.shear_rate", "bagnold", "exact solutions exist for 'constant' only")
    _check_diffusion(data, kind, compare)
    if kind == "dg":
        _resolve_solver(data)
    out = data.setdefault("output", {})
    if "time" in data:
        out.setdefault("every", data["time"]["end"] / 20.0)
    p = data["solver"]["order"] if kind == "dg" else 1
    out.setdefault("subcells", max(1, p))
    data["_input"] = copy.deepcopy(doc)
    return data


#: Integrators with an IMEX partner for ``flow.D > 0`` (``dgseg.dg.diffusion.IMEX_SCHEMES``).
IMEX_INTEGRATORS = ("euler", "ssprk2", "ssprk3", "ck2n54")


def _resolve_limiter(data: dict[str, Any]) -> None:
    """``solver.limiter = "auto"`` (the default): ``subcell``, the sub-cell shock capturing of
    ``dg/subcell.py``, at p >= 2 in the column and the section's x-marching steady mode with
    the constant shear rate, on uniform meshes with the Python stepper, no diffusion and the
    global step; ``bounds`` with diffusion (a slope limiter biases the smooth layers);
    ``venkat`` everywhere else: p <= 1, the time-stepped section, the Bagnold shear rate.

    Why (``docs/numerics.md``, *Which limiter by default*): there ``subcell`` is 2-3x more
    accurate than ``venkat`` at p >= 2 and makes p = 2, 3 beat p = 1; at p = 1 the two are
    within 10 % and ``venkat`` runs in the compiled column loop, about 3x faster; on the
    time-stepped section with the Bagnold shear rate (figure 2(e) at p = 2) ``subcell`` does
    not reach the steady state that ``venkat`` reaches, and with the Bagnold rate there is no
    exact solution to choose by.  The resolved name is what the run uses and what its JSON
    records."""
    solver = data.get("solver")
    if solver is None or solver["limiter"] != "auto":
        return
    time_stepped_section = data["scene"] == "xz" and data["time"]["mode"] == "transient"
    diffusive = data.get("flow", {}).get("D", 0.0) > 0.0
    runs = (
        solver["order"] >= 2
        and not time_stepped_section
        and data.get("flow", {}).get("shear_rate", "constant") == "constant"
        and data["mesh"].get("levels", 0) == 0
        and solver.get("stepper", "python") == "python"
        and not diffusive
        and solver["dt"] == "global"
    )
    solver["limiter"] = "subcell" if runs else "bounds" if diffusive else "venkat"


def _resolve_solver_pairs(data: dict[str, Any]) -> None:
    """Solver keys that exist only for some of the other choices: diffusion is stepped by the
    IMEX pairs of ``dg/diffusion.py`` with the global step; adapted meshes take the global step."""
    solver = data.get("solver")
    if solver is None:
        return
    diffusive = data.get("flow", {}).get("D", 0.0) > 0.0
    if diffusive and solver["integrator"] not in IMEX_INTEGRATORS:
        raise CaseError(
            "solver.integrator",
            solver["integrator"],
            f"with flow.D > 0 one of {', '.join(IMEX_INTEGRATORS)} (the IMEX pairs)",
        )
    if solver["dt"] == "local" and (diffusive or data["mesh"].get("levels", 0) > 0):
        raise CaseError("solver.dt", "local", "with flow.D > 0 or mesh.levels > 0: 'global'")
    if solver.get("stepper") == "compiled":
        _check_compiled_stepper(data, solver, diffusive)


def _check_compiled_stepper(data: dict[str, Any], solver: dict[str, Any], diffusive: bool) -> None:
    """``solver.stepper = "compiled"`` (``dgseg.dg.section_stepper``) runs the uniform x-z
    section's time stepping without diffusion, with the global step, the Shu-Osher schemes
    and the limiters none/bounds/venkat/venkat_fused."""
    allowed = (
        "'python' unless scene = 'xz', time.mode = 'transient', mesh.levels = 0, flow.D = 0, "
        "solver.dt = 'global', solver.limiter in none/bounds/venkat/venkat_fused and "
        "solver.integrator not ck2n54"
    )
    ok = (
        data.get("scene") == "xz"
        and data.get("time", {}).get("mode", "transient") == "transient"
        and data["mesh"].get("levels", 0) == 0
        and not diffusive
        and solver["dt"] == "global"
        and solver["limiter"] in ("none", "bounds", "venkat", "venkat_fused")
        and solver["integrator"] != "ck2n54"
    )
    if not ok:
        raise CaseError("solver.stepper", "compiled", allowed)


def _resolve_adapt(data: dict[str, Any]) -> None:
    """``[mesh] levels`` and ``[adapt]``: adaptive meshes exist for time-dependent runs (both
    scenes) and the steady mode's psi march; the ``[adapt]`` defaults are filled in when
    levels > 0 (with levels = 0 a given ``[adapt]`` is checked and left unused, so that a case
    can switch adaptation off)."""
    levels = data["mesh"].get("levels", 0)
    adapt = data.get("adapt")
    if adapt is not None and adapt["coarsen"] >= adapt["refine"]:
        raise CaseError(
            "adapt.coarsen", adapt["coarsen"], f"must be below adapt.refine = {adapt['refine']:g}"
        )
    if levels == 0:
        return  # a given [adapt] is checked, and unused: levels = 0 is the uniform mesh
    if data["kind"] != "dg":
        raise CaseError("mesh.levels", levels, "only for kind = 'dg' (0 otherwise)")
    if data["solver"]["limiter"] == "subcell":
        raise CaseError(
            "mesh.levels", levels, "adaptive meshes take limiter none, bounds, tvb or venkat so far"
        )
    if data["flow"].get("D", 0.0) > 0.0:
        raise CaseError(
            "mesh.levels", levels, "adaptive meshes have no diffusion yet: use 0 with flow.D > 0"
        )
    adapt = data.setdefault("adapt", check_table("adapt", {}, TABLES["adapt"]))
    _resolve_sequence(data, adapt, levels)


def _resolve_sequence(data: dict[str, Any], adapt: dict[str, Any], levels: int) -> None:
    """``adapt.sequence`` (``dgseg.dg.sequencing``): the time-dependent section only (the
    column's loops are compiled around a fixed step), from a level below ``mesh.levels``, to a
    tolerance looser than the steady stop's; its defaults filled in."""
    if not adapt["sequence"]:
        for key in ("sequence_start", "sequence_tol"):
            if key in adapt:
                raise CaseError(f"adapt.{key}", adapt[key], "applies to adapt.sequence = true only")
        return
    if data["scene"] != "xz" or data["time"]["mode"] != "transient":
        where = f"scene = {data['scene']!r}, time.mode = {data['time']['mode']!r}"
        why = f"for scene 'xz', mode 'transient' only, not {where}"
        raise CaseError("adapt.sequence", True, why)
    start = adapt.setdefault("sequence_start", SEQUENCE_START)
    if start >= levels:
        raise CaseError("adapt.sequence_start", start, f"must be below mesh.levels = {levels}")
    tol = adapt.setdefault("sequence_tol", SEQUENCE_TOL)
    steady = data["time"]["steady_tol"]
    if tol <= steady:
        raise CaseError("adapt.sequence_tol", tol, f"must be above time.steady_tol = {steady:g}")


def _resolve_flow(data: dict[str, Any]) -> None:
    flow, mix = data["flow"], data["mixture"]
    k = mixture_k(mix["size_ratio"], mix["a"])
    if not 1e-12 <= k <= 1e12:
        raise CaseError(
            "mixture.a",
            mix["a"],
            f"k = size_ratio**a = {k:.3g} must lie in [1e-12, 1e12] (a is usually 1 to 3)",
        )
    k_minus_r = k - mix["density_ratio"]
    if flow["shear_rate"] == "constant":
        if "M" in flow:
            raise CaseError("flow.M", flow["M"], "only with shear_rate = 'bagnold'")
        if "S" in flow and "S0" in flow:
            raise CaseError("flow.S0", flow["S0"], "give either flow.S or flow.S0, not both")
        if "S" not in flow and "S0" not in flow:
            raise CaseError("flow.S", "<missing>", "required: a number (or give flow.S0)")
        flow["S_resolved"] = flow["S"] if "S" in flow else flow["S0"] * k_minus_r
    else:
        for key in ("S", "S0"):
            if key in flow:
                raise CaseError(f"flow.{key}", flow[key], "not used with shear_rate = 'bagnold'")
        if "M" not in flow:
            raise CaseError("flow.M", "<missing>", "required with shear_rate = 'bagnold'")
        flow["S_resolved"] = None
    if data["scene"] == "z":
        flow.pop("velocity", None)  # ignored for the column (no transport)
        flow.pop("alpha", None)


def _check_diffusion(data: dict[str, Any], kind: str, compare: str) -> None:
    """``flow.D > 0`` needs the time-dependent DG run (docs/numerics.md, "Diffusion")."""
    D = data["flow"]["D"]
    if D == 0.0:
        return
    if kind == "exact":
        raise CaseError("flow.D", D, "kind = 'exact' draws the sharp solution: D must be 0")
    if compare == "exact":
        raise CaseError("flow.D", D, "compare = 'exact' has no diffusive reference: D must be 0")
    if data.get("time", {}).get("mode") == "steady":
        raise CaseError(
            "flow.D", D, "the steady mode (x-marching) has no diffusion: D = 0 or mode 'transient'"
        )


def _resolve_solver(data: dict[str, Any]) -> None:
    solver = data.setdefault("solver", check_table("solver", {}, TABLES["solver"]))
    if data["time"]["mode"] == "steady" and data["scene"] != "xz":
        raise CaseError("time.mode", "steady", "only for scene 'xz' (the column has no x)")
    p = solver["order"]
    mesh = data["mesh"]
    dofs = mesh["nz"] * (p + 1) * (mesh.get("nx", 1) * (p + 1) if data["scene"] == "xz" else 1)
    # an adapted mesh may be refined everywhere (halving in z, and in x in the section)
    dofs *= (2 if data["scene"] == "z" else 4) ** mesh.get("levels", 0)
    need = dofs * BYTES_PER_DOF
    have = _available_memory()
    if need > 0.8 * have:
        raise CaseError(
            "mesh",
            f"{dofs} degrees of freedom",
            f"needs about {need / 2**30:.1f} GiB, more than the {have / 2**30:.1f} GiB available",
        )


def schema_markdown() -> str:
    """The key tables of ``docs/case-format.md`` (``python -m dgseg.case`` prints them)."""
    return _schema_markdown(TOP, TABLES.items())


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown(), end="")
