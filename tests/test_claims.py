"""The numbers the README and docs/ quote are the numbers of the results files behind them.

``benchmarks/check_claims.py`` holds the table of claims; here it runs on the repository as it is
(every claim must hold, every README timing must have a claim) and on a copy of the README with
one number changed, which it must catch.
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "check_claims.py"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120
    )


def test_every_claim_matches_its_results_file():
    res = run()
    assert res.returncode == 0, res.stdout + res.stderr
    n = int(re.search(r"(\d+) claims checked, 0 problems", res.stdout).group(1))
    assert n >= 50, res.stdout


def _copy_docs(tmp_path: Path) -> Path:
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    return tmp_path


def test_a_wrong_readme_timing_is_caught(tmp_path):
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import check_claims
    finally:
        sys.path.pop(0)
    root = _copy_docs(tmp_path)
    readme = (root / "README.md").read_text()
    # the first README claim with a timing: plant a wrong number inside it
    claim = next(
        c for c in check_claims.CLAIMS if c.doc == "README.md" and re.search(r"\{\} s\b", c.text)
    )
    printed = check_claims.render(claim, lambda f: _load(check_claims.RESULTS / f))
    number = re.search(r"(\d+(?:\.\d+)?) s\b", printed).group(1)
    wrong = printed.replace(number + " s", _bump(number) + " s", 1)
    flat = re.sub(r"\s+", " ", readme)
    assert printed in flat
    (root / "README.md").write_text(flat.replace(printed, wrong, 1))
    res = run("--docs-root", str(root))
    assert res.returncode == 1, res.stdout
    assert repr(re.sub(r"\s+", " ", printed)) in res.stdout


def test_a_timing_without_a_claim_is_caught(tmp_path):
    root = _copy_docs(tmp_path)
    text = (root / "README.md").read_text()
    (root / "README.md").write_text(
        text.replace("## Results\n", "## Results\n\nIt ran in 3.7 s.\n", 1)
    )
    res = run("--docs-root", str(root))
    assert res.returncode == 1
    assert "timing '3.7 s' has no claim" in res.stdout


def test_a_wrong_table_row_is_caught(tmp_path):
    root = _copy_docs(tmp_path)
    text = (root / "README.md").read_text()
    rows = re.findall(r"^\| z \| const \| 1 \| <=1 \| (\d+) \|.*$", text, flags=re.M)
    assert rows, "the stability table has no z/const/p=1 row"
    row = re.search(r"^\| z \| const \| 1 \| <=1 \| .*$", text, flags=re.M).group(0)
    (root / "README.md").write_text(text.replace(row, row.replace(f"| {rows[0]} |", "| 7 |", 1)))
    res = run("--docs-root", str(root))
    assert res.returncode == 1
    assert "table row" in res.stdout


def _load(path: Path) -> dict:
    import json

    return json.loads(path.read_text())


def _bump(number: str) -> str:
    """The same number printed with its last digit changed."""
    last = int(number[-1])
    return number[:-1] + str((last + 1) % 10)
