"""The case-schema engine: a :class:`Key` per case key (type, default, allowed values or range),
the check of one table against its keys, and the markdown tables that document them.

Every kind of case declares its keys with it: ``dgseg.case`` the DG and exact tables,
``dgseg.dpm.params`` the particle ``[dpm]`` and ``[sweep]`` tables.  A bad value raises one
:class:`dgseg.errors.CaseError` naming the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from .errors import CaseError, unknown_key_error

REQUIRED = object()  # marker: the key has no default
ABSENT = object()  # marker: optional key without a default (absent from the resolved case)


@dataclass(frozen=True)
class Key:
    """One case key: its type, default and allowed values or range.

    ``kind`` is "str", "float", "int", "choice", "bool", "floatlist" or "custom"; a custom key
    is checked by ``validate(name, value)`` (which returns the value or raises ``CaseError``)
    and described by ``allowed_text``.  ``default_text`` replaces the default in the docs (for a
    default that depends on other keys).
    """

    kind: str
    default: Any = REQUIRED
    choices: tuple[str, ...] = ()
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    doc: str = ""
    validate: Callable[[str, Any], Any] | None = None
    allowed_text: str = ""
    default_text: str = ""

    def allowed(self) -> str:
        """Human description of the allowed values."""
        if self.allowed_text:
            return self.allowed_text
        if self.kind == "choice":
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        if self.kind == "str":
            return "a string"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "floatlist":
            return "a list of numbers"
        what = "an integer" if self.kind == "int" else "a number"
        lt_lo = "<" if self.lo_open else "<="
        lt_hi = "<" if self.hi_open else "<="
        lo = "" if self.lo == -math.inf else f"{self._num(self.lo)} {lt_lo} "
        hi = "" if self.hi == math.inf else f" {lt_hi} {self._num(self.hi)}"
        rng = f"{lo}value{hi}" if (lo or hi) else ""
        return f"{what}" + (f" with {rng}" if rng else "")

    def _num(self, bound: float) -> str:
        # integers in full (2147483647, not 2.14748e+09)
        return str(int(bound)) if self.kind == "int" else f"{bound:g}"

    def check(self, name: str, value: Any) -> Any:
        """The validated value, or a CaseError naming ``name``."""
        if self.kind == "custom":
            assert self.validate is not None, f"custom key {name} needs a validate function"
            return self.validate(name, value)
        if self.kind in ("str", "choice"):
            if not isinstance(value, str):
                raise CaseError(name, value, self.allowed())
            if self.kind == "choice" and value not in self.choices:
                raise CaseError(name, value, self.allowed())
            return value
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise CaseError(name, value, self.allowed())
            return value
        if self.kind == "floatlist":
            ok = isinstance(value, list) and all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            )
            if not ok or any(v < self.lo or v > self.hi for v in value):
                raise CaseError(name, value, self.allowed() + _range_text(self))
            return [float(v) for v in value]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise CaseError(name, value, self.allowed())
        if self.kind == "int" and not isinstance(value, int):
            raise CaseError(name, value, self.allowed())
        if not math.isfinite(value):
            raise CaseError(name, value, self.allowed())
        below = value <= self.lo if self.lo_open else value < self.lo
        above = value >= self.hi if self.hi_open else value > self.hi
        if below or above:
            raise CaseError(name, value, self.allowed())
        return float(value) if self.kind == "float" else int(value)


def _range_text(key: Key) -> str:
    lo = "" if key.lo == -math.inf else f" >= {key.lo:g}"
    hi = "" if key.hi == math.inf else f" <= {key.hi:g}"
    return f" (each{lo}{' and' if lo and hi else ''}{hi})" if (lo or hi) else ""


def choice(default: Any, *choices: str, doc: str = "") -> Key:
    """A key taking one of ``choices``."""
    return Key("choice", default, choices=choices, doc=doc)


POSITIVE = {"lo": 0.0, "lo_open": True}
FRACTION = {"lo": 0.0, "hi": 1.0}


def check_table(table: str, given: Any, allowed_keys: dict[str, Key]) -> dict[str, Any]:
    """The resolved table ``[table]``: every key of ``given`` checked, defaults filled in;
    unknown keys and missing required ones raise ``CaseError``."""
    if not isinstance(given, dict):
        raise CaseError(table, given, "must be a table ([" + table + "])")
    out: dict[str, Any] = {}
    for key in given:
        if key not in allowed_keys:
            raise unknown_key_error(f"{table}.{key}", allowed_keys)
    for key, spec in allowed_keys.items():
        name = f"{table}.{key}"
        if key in given:
            out[key] = spec.check(name, given[key])
        elif spec.default is REQUIRED:
            raise CaseError(name, "<missing>", f"required: {spec.allowed()} ({spec.doc})")
        elif spec.default is not ABSENT:
            out[key] = spec.default
    return out


def default_markdown(k: Key) -> str:
    """The default column of a key's documentation row."""
    if k.default_text:
        return k.default_text
    if k.default is REQUIRED:
        return "required"
    if k.default is ABSENT:
        return "—"
    if isinstance(k.default, bool):
        return f"`{str(k.default).lower()}`"
    return "`" + repr(k.default).replace("'", '"') + "`"


HEAD = ["| key | default | allowed | meaning |", "|---|---|---|---|"]


def table_markdown(keys: dict[str, Key], prefix: str = "") -> list[str]:
    """The documentation rows of ``keys`` (names ``prefix.key``, or bare without a prefix)."""
    dot = f"{prefix}." if prefix else ""
    return [
        f"| `{dot}{n}` | {default_markdown(k)} | {k.allowed()} | {k.doc} |" for n, k in keys.items()
    ]


def schema_markdown(top: dict[str, Key], tables: Iterable[tuple[str, dict[str, Key]]]) -> str:
    """Markdown tables of the top-level keys ``top`` and of every ``(name, keys)`` table."""
    rows = [*HEAD, *table_markdown(top)]
    for table, keys in tables:
        rows += ["", f"### `[{table}]`", "", *HEAD, *table_markdown(keys, table)]
    return "\n".join(rows) + "\n"
