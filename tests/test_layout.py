"""The layout keeps its promises: no import cycle among dgseg's modules (imports inside
functions included), and the command line is a thin shell over ``dgseg.api``."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).parents[1] / "dgseg"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every dgseg module that ``path`` imports, at any depth of its code."""
    here = _module_name(path)
    package = here if path.name == "__init__.py" else here.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "dgseg"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "dgseg":
                continue
            found.add(mod)
            for a in node.names:  # ``from . import kernels`` names a module
                found.add(f"{mod}.{a.name}")
    # a module's own packages are loaded before it whatever it imports: not an edge
    ancestors = {".".join(here.split(".")[:i]) for i in range(1, here.count(".") + 1)}
    if path.name == "__init__.py":
        ancestors.discard(here)
    found -= ancestors
    return found


def import_graph() -> dict[str, set[str]]:
    """Module -> the dgseg modules it imports (only names that are modules)."""
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        graph[name] = {m for m in _imports(path) if m in files and m != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_no_import_cycle_among_dgseg_modules():
    graph = import_graph()
    assert len(graph) > 20  # the parser found the package
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_cycle_finder_finds_a_planted_cycle():
    graph = import_graph()
    graph["dgseg.physics"] = graph["dgseg.physics"] | {"dgseg.api"}
    assert _cycle(graph) is not None


def test_cli_calls_only_the_api():
    deps = import_graph()["dgseg.cli"]
    allowed = {"dgseg", "dgseg.api", "dgseg.case", "dgseg.errors", "dgseg.interrupt"}
    assert deps <= allowed, deps - allowed
