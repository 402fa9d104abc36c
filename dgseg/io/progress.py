"""One progress line for every long run (DG time stepping, x-marching, DEM)."""

from __future__ import annotations

import math
import sys
import time


class Progress:
    """Print ``label = value / total (pct%)  steps N  wall W s  left ~E s`` every few seconds."""

    def __init__(
        self,
        total: float,
        *,
        label: str = "t",
        start: float = 0.0,
        interval: float = 2.0,
        stream=None,
        bound: str = "~",
    ) -> None:
        self.total = total
        self.label = label
        self.start = start
        self.interval = interval
        self.stream = stream or sys.stderr
        self.bound = bound
        self.last = time.perf_counter()

    def update(self, value: float, step: int, wall: float, extra: str = "") -> None:
        """Print the line if ``interval`` wall seconds passed since the last one."""
        now = time.perf_counter()
        if now - self.last < self.interval:
            return
        self.last = now
        frac = (value - self.start) / max(self.total - self.start, 1e-300)
        eta = wall * (1.0 - frac) / frac if frac > 0 else math.inf
        print(
            f"  {self.label} = {value:.4g} / {self.total:.4g} ({100 * frac:.0f}%)  steps {step}"
            f"  wall {wall:.1f} s  left {self.bound}{eta:.0f} s{extra}",
            file=self.stream,
            flush=True,
        )
