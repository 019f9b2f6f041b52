"""The Policy protocol: map a decision (simulator state + active truck + feasible actions) to an action."""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


class Decision:
    """One decision point. `sim` is the simulator (read it, never mutate it); `truck` the active
    truck; `actions` the feasible action indices, with nominal estimates of the energy after and
    the completion time of each (`est_energy`, `est_time`)."""

    __slots__ = ("sim", "truck", "actions", "est_energy", "est_time")

    def __init__(self, sim: Any):
        self.sim = sim
        self.truck = sim.active
        self.actions = sim.feasible
        self.est_energy = sim.est_energy
        self.est_time = sim.est_time


@runtime_checkable
class Policy(Protocol):
    """Anything with `reset(sim, seed)` (called at every episode start) and `act(decision) -> int`."""

    name: str

    def reset(self, sim: Any, seed: int) -> None: ...

    def act(self, decision: Decision) -> int: ...
