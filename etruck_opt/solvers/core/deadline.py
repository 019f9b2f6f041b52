"""Wall-clock budgets as small objects, in the manner of PyVRP's stopping criteria."""
from __future__ import annotations

import time


class Deadline:
    """A fixed end in wall-clock time: the seconds left, and sub-budgets carved from it."""

    __slots__ = ("end",)

    def __init__(self, seconds: float, *, end: float | None = None):
        self.end = time.perf_counter() + seconds if end is None else end

    def left(self) -> float:
        """Seconds until the end (negative once past it)."""
        return self.end - time.perf_counter()

    def passed(self, margin: float = 0.0) -> bool:
        """True when fewer than `margin` seconds are left."""
        return time.perf_counter() >= self.end - margin

    def share(self, fraction: float, cap: float | None = None) -> "Deadline":
        """A sub-budget of `fraction` of the time left (at most `cap` seconds), never past this end."""
        s = fraction * self.left()
        if cap is not None:
            s = min(s, cap)
        return Deadline(0.0, end=min(self.end, time.perf_counter() + s))

    def before(self, reserve: float) -> "Deadline":
        """This deadline less `reserve` seconds kept back for what follows."""
        return Deadline(0.0, end=self.end - reserve)
