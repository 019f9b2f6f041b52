"""Per-truck and per-episode metrics under the names every tool relies on (ARCHITECTURE.md)."""
from __future__ import annotations

import math
import statistics
from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

METRICS = ("reward", "success", "soc_at_finish", "deliveries", "charging_sessions", "charging_time_h",
           "waiting_time_h", "routing_time_h", "unloading_time_h", "total_time_h", "exec_time_s")
# what `summarize` reports by default (the table and JSON of `etruck simulate`)
SUMMARY_METRICS = (*METRICS, "failures", "steps", "plan_deviations")
# the metrics whose mean a model card lists beside reward and success; plan_deviations counts the
# decisions where an unmasked policy chose an infeasible action and was overridden
CARD_METRICS = ("total_time_h", "charging_time_h", "waiting_time_h", "deliveries", "failures", "exec_time_s",
                "plan_deviations")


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


@dataclass(frozen=True)
class Spread:
    """Mean and population standard deviation of one metric over episodes."""

    mean: float
    std: float


def summarize(episodes: Sequence[EpisodeMetrics | Mapping[str, Any]],
              names: Sequence[str] = SUMMARY_METRICS) -> dict[str, Spread]:
    """Mean and population std (0 for one episode) of each metric in `names`, over episodes given as
    EpisodeMetrics or as rows holding those names (e.g. `EpisodeMetrics.row()`)."""
    out = {}
    for name in names:
        vals = [float(e[name] if isinstance(e, Mapping) else getattr(e, name)) for e in episodes]
        out[name] = Spread(statistics.fmean(vals), statistics.pstdev(vals) if len(vals) > 1 else 0.0)
    return out


def card_summary(episodes: Sequence[EpisodeMetrics]) -> dict[str, float]:
    """A policy's figures in a model card (JSON): scenarios, mean reward and its std, success %, and
    the mean of every CARD_METRICS metric; the statistics are those of `summarize`."""
    s = summarize(episodes, ("reward", "success", *CARD_METRICS))
    return {"scenarios": len(episodes), "reward": s["reward"].mean, "reward_std": s["reward"].std,
            "success_pct": 100.0 * s["success"].mean, **{name: s[name].mean for name in CARD_METRICS}}
