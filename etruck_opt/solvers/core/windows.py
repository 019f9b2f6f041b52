"""Port windows: when a truck may charge at a station whose ports other trucks hold at times.

A re-planned truck meets, per charger, the windows in which every port is held by trucks already
planned: (open, close, last arrival), the last being the latest arrival at the charger of the
trucks that start charging inside the window. The rule is the MILP's (`milp.arc_model`, blocked
intervals): a visit of `d` hours that starts on arrival must end PORT_SEP before a window opens,
or start once it has closed; with `wait_ok` the truck may wait through a window only when it
arrived after every truck that starts charging in it (FCFS would serve it first otherwise and
delay a truck already planned), else it charges in free time only. The label DP and the
incumbent's timing both apply it through `start_times`, so they agree with each other and with
the model.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PORT_SEP = 1e-4  # h: a visit before a window ends this much before it opens (a pass still takes a port)


@dataclass(frozen=True)
class PortWindows:
    """The windows one truck must respect: per charger index the sorted (open, close, last arrival)
    hours in which no port is free, whether it may wait behind them, and the truck's start time."""

    blocked: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)
    wait_ok: bool = False
    t0: float = 0.0

    def of(self, charger: int) -> list[tuple[float, float, float]]:
        """The windows of one charger (empty when its ports are never all held)."""
        return self.blocked.get(charger, [])


def start_times(arrive: np.ndarray, dur: np.ndarray, windows: list[tuple[float, float, float]],
                wait_ok: bool) -> np.ndarray:
    """When charging starts for arrivals `arrive` and durations `dur` (broadcast together) at a
    charger with these windows; NaN where the rule allows no start."""
    A = np.asarray(arrive, dtype=float)
    S = np.broadcast_to(A, np.broadcast(A, np.asarray(dur)).shape).copy()
    dur = np.asarray(dur, dtype=float)
    bad = np.zeros(S.shape, dtype=bool)
    for a, b, last in windows:  # sorted and disjoint: the start only moves later
        hit = (S + dur > a - PORT_SEP) & (S < b)
        if not hit.any():
            continue
        bad |= hit & (A < last) if wait_ok else hit
        S = np.where(hit, b, S)
    S[bad] = np.nan
    return S
