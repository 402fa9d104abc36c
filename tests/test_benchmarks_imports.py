"""The benchmarks stand on the package alone: nothing in benchmarks/ reaches into tests/.

The verification problems both use live in ``dgseg.problems``; a benchmark that imported
``conftest`` or a test module would need pytest and would hide the problems in the tests again.
Checked on the source (ast), every import, also those inside functions: no imported module is a
module of tests/ (or ``tests`` itself), and no ``sys.path`` change or file-based import names a
path with ``tests`` in it.  ``dgseg.problems`` is held to the same rule and must not be imported
by any module of the package (it sits at the top of the import graph).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEST_MODULES = {p.stem for p in (ROOT / "tests").glob("*.py")} | {"tests", "conftest"}
SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py")) + [ROOT / "dgseg" / "problems.py"]


def _imported(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, top-level module name) of every import statement in the tree."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


def _dotted(node: ast.AST) -> str:
    """``a.b.c`` for an attribute chain (or a name), '' for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return ""


def _path_hacks(tree: ast.AST) -> list[tuple[int, str]]:
    """Calls that change sys.path or import from a file, and whose arguments mention tests."""
    hooks = ("sys.path.insert", "sys.path.append", "sys.path.extend", "spec_from_file_location")
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or not _dotted(node.func).endswith(hooks):
            continue
        for sub in ast.walk(node):
            if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                if "tests" in sub.value or "conftest" in sub.value:
                    out.append((node.lineno, _dotted(node.func)))
    return out


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_no_import_from_tests(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    bad = [(line, mod) for line, mod in _imported(tree) if mod in TEST_MODULES]
    assert not bad, f"{path.name} imports test modules: {bad}"
    hacks = _path_hacks(tree)
    assert not hacks, f"{path.name} puts tests/ on the import path: {hacks}"


def test_the_check_sees_the_old_pattern():
    """The two patterns the benchmarks once used are caught."""
    old = (
        'sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))\n'
        "from conftest import COLUMN\n"
        "def f():\n"
        "    from test_dg_smooth import exact\n"
    )
    tree = ast.parse(old)
    assert [m for _, m in _imported(tree) if m in TEST_MODULES] == ["conftest", "test_dg_smooth"]
    assert _path_hacks(tree) == [(1, "sys.path.insert")]


def test_the_package_does_not_import_problems():
    for path in sorted((ROOT / "dgseg").rglob("*.py")):
        if path.name == "problems.py" and path.parent.name == "dgseg":
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):  # also relative: from . import problems
                mod = node.module or ""
                names = [mod] + [f"{mod}.{a.name}" for a in node.names]
            assert not any("problems" in n.split(".") for n in names), (path, node.lineno)
