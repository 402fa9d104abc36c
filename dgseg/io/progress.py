"""One progress line for every long run: where it is, how long it took, how long is left.

The line is ``  t = 1.5 / 10 (15%)  steps 120  wall 3.2 s  left ~18 s`` followed by whatever the
run adds (``extra``).  The time left is extrapolated linearly from the share done so far,
``(value - start) / (total - start)``; ``bound = "<="`` marks runs that may stop before
``total`` (a steady-state stop).  Lines come at most every ``interval`` seconds of wall time.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import TextIO


class Progress:
    """Print the progress line (module docstring) to ``stream`` (default ``sys.stderr``).

    ``label`` names the marched variable (``"t"`` for time, ``"x"`` for x-marching); ``start`` is
    its value at the start of this run (a restart does not count the part done before).
    ``clock`` gives the wall time used for the ``interval`` gating (tests inject one).
    """

    def __init__(
        self,
        total: float,
        *,
        label: str = "t",
        start: float = 0.0,
        interval: float = 2.0,
        stream: TextIO | None = None,
        bound: str = "~",
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.total = total
        self.label = label
        self.start = start
        self.interval = interval
        self.stream = stream
        self.bound = bound
        self.clock = clock
        self.last = clock()

    def line(self, value: float, step: int, wall: float, extra: str = "") -> str:
        """The progress line for ``value`` after ``step`` steps and ``wall`` seconds."""
        frac = (value - self.start) / max(self.total - self.start, 1e-300)
        eta = wall * (1.0 - frac) / frac if frac > 0 else math.inf
        return (
            f"  {self.label} = {value:.4g} / {self.total:.4g} ({100 * frac:.0f}%)  steps {step}"
            f"  wall {wall:.1f} s  left {self.bound}{eta:.0f} s{extra}"
        )

    def update(
        self, value: float, step: int, wall: float, extra: str = "", *, force: bool = False
    ) -> None:
        """Print the line if ``interval`` seconds passed since the last one (or ``force``)."""
        now = self.clock()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        stream = self.stream if self.stream is not None else sys.stderr
        print(self.line(value, step, wall, extra), file=stream, flush=True)
