"""Per-truck and per-episode metrics under the names every tool relies on (ARCHITECTURE.md)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

METRICS = ("reward", "success", "soc_at_finish", "deliveries", "charging_sessions", "charging_time_h",
           "waiting_time_h", "routing_time_h", "unloading_time_h", "total_time_h", "exec_time_s")


@dataclass(frozen=True)
class TruckMetrics:
    truck: str
    status: str  # completed | failed | truncated
    success: bool
    deliveries: int
    charging_sessions: int
    routing_time_h: float
    charging_time_h: float
    waiting_time_h: float
    unloading_time_h: float
    finish_time_h: float
    soc_at_finish: float
    fail_reason: str = ""

    @property
    def total_time_h(self) -> float:
        return self.routing_time_h + self.charging_time_h + self.waiting_time_h + self.unloading_time_h


@dataclass(frozen=True)
class EpisodeMetrics:
    """Fleet totals of one episode (times summed over trucks; SoC averaged)."""

    reward: float
    success: bool
    soc_at_finish: float
    deliveries: int
    charging_sessions: int
    charging_time_h: float
    waiting_time_h: float
    routing_time_h: float
    unloading_time_h: float
    total_time_h: float
    exec_time_s: float
    failures: int
    steps: int
    truncated: bool
    trucks: tuple[TruckMetrics, ...] = ()
    plan_deviations: int = 0

    @staticmethod
    def of(trucks: list[TruckMetrics], reward: float, steps: int, truncated: bool,
           exec_time_s: float = 0.0, plan_deviations: int = 0) -> "EpisodeMetrics":
        def total(name: str) -> float:
            return math.fsum(getattr(t, name) for t in trucks)

        return EpisodeMetrics(
            reward=reward,
            success=bool(trucks) and all(t.success for t in trucks),
            soc_at_finish=total("soc_at_finish") / len(trucks) if trucks else math.nan,
            deliveries=sum(t.deliveries for t in trucks),
            charging_sessions=sum(t.charging_sessions for t in trucks),
            charging_time_h=total("charging_time_h"), waiting_time_h=total("waiting_time_h"),
            routing_time_h=total("routing_time_h"), unloading_time_h=total("unloading_time_h"),
            total_time_h=total("total_time_h"), exec_time_s=exec_time_s,
            failures=sum(t.status == "failed" for t in trucks), steps=steps, truncated=truncated,
            trucks=tuple(trucks), plan_deviations=plan_deviations,
        )

    def row(self) -> dict:
        """Flat dict of the episode metrics (no per-truck detail)."""
        d = asdict(self)
        d.pop("trucks")
        d["success"] = float(d["success"])
        return d
