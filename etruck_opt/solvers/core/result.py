"""The typed outcome of one solver run (a MILP solve, a bound, a portfolio of both)."""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

STATUSES = ("optimal", "feasible", "infeasible", "time_limit")


@dataclass(frozen=True)
class SolveResult:
    """Status, objective and bound of a run; `optimal` means proven within the requested gap.

    `infeasible` is a proof that no solution exists (below the cutoff, when one was given);
    `time_limit` means no solution was found in time and nothing was proven.
    """

    status: str
    objective: float | None = None
    bound: float | None = None
    runtime: float = 0.0
    termination: str = ""
    info: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"unknown status {self.status!r}")
        if self.status in ("optimal", "feasible") and self.objective is None:
            raise ValueError(f"status {self.status!r} without an objective")

    @property
    def has_solution(self) -> bool:
        """A solution was found (optimal or feasible)."""
        return self.status in ("optimal", "feasible")

    def with_(self, **changes: Any) -> "SolveResult":
        """A copy with some fields changed."""
        return replace(self, **changes)

    def proven(self, mip_gap: float, slack: float = 1e-9) -> bool:
        """The objective is within `mip_gap` (relative) of the bound."""
        return (self.objective is not None and self.bound is not None
                and self.objective - self.bound <= mip_gap * max(1e-9, abs(self.objective)) + slack)
