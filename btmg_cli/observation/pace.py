"""Watching at the pace of a person: simulated time shown at `speed` times real time (the viewer, Groot2)."""

from __future__ import annotations

import time


class Pace:
    """Sleeps until the wall clock has caught up with simulated time / speed (from the first call)."""

    def __init__(self, speed: float) -> None:
        self.speed = speed
        self.start: float | None = None

    def wait(self, simulated: float) -> None:
        now = time.perf_counter()
        if self.start is None:
            self.start = now - simulated / self.speed
        ahead = self.start + simulated / self.speed - now
        if ahead > 0:
            time.sleep(ahead)
