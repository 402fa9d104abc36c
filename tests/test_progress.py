"""The one progress printer (``dgseg.io.progress.Progress``): its line, its gating, its bound."""

from __future__ import annotations

import io

from dgseg.io.progress import Progress


class Clock:
    """A wall clock the test moves by hand."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_line_format_matches_the_dg_line():
    out = io.StringIO()
    p = Progress(10.0, stream=out, interval=0.0)
    p.update(2.5, 40, 3.0)
    # a quarter done in 3 s: 9 s left
    assert out.getvalue() == "  t = 2.5 / 10 (25%)  steps 40  wall 3.0 s  left ~9 s\n"


def test_start_label_bound_and_extra():
    out = io.StringIO()
    p = Progress(3.0, label="x", start=1.0, interval=0.0, stream=out, bound="<=")
    p.update(1.5, 7, 2.0, "  D_com +0.0100")
    # (1.5 - 1) / (3 - 1) = 25 %: 6 s left of at most
    assert out.getvalue() == (
        "  x = 1.5 / 3 (25%)  steps 7  wall 2.0 s  left <=6 s  D_com +0.0100\n"
    )


def test_nothing_done_yet_has_no_estimate():
    out = io.StringIO()
    Progress(5.0, start=5.0, interval=0.0, stream=out).update(5.0, 0, 0.0)
    assert out.getvalue().endswith("left ~inf s\n")


def test_interval_gates_lines_by_wall_clock():
    out = io.StringIO()
    clock = Clock()
    p = Progress(10.0, interval=2.0, stream=out, clock=clock)
    p.update(1.0, 1, 0.5)  # 0 s since construction: too early
    clock.now += 1.9
    p.update(2.0, 2, 1.9)  # still inside the interval
    assert out.getvalue() == ""
    clock.now += 0.1
    p.update(3.0, 3, 2.0)  # 2 s: printed
    clock.now += 1.0
    p.update(4.0, 4, 3.0)  # 1 s after that line: held back
    p.update(4.0, 4, 3.0, force=True)  # a final line is always printed
    lines = out.getvalue().splitlines()
    assert [line.split("steps ")[1].split()[0] for line in lines] == ["3", "4"]


def test_default_stream_is_stderr(capsys):
    Progress(1.0, interval=0.0).update(0.5, 1, 1.0)
    captured = capsys.readouterr()
    assert captured.out == "" and "t = 0.5 / 1 (50%)" in captured.err
