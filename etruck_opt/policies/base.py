"""The Policy protocol: map a decision (simulator state + active truck + feasible actions) to an action."""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


class Decision:
    """One decision point. `sim` is the simulator (read it, never mutate it); `truck` the active
    truck; `actions` the feasible action ids (see `sim.space`). `est_energy[k]` (kWh after) and
    `est_time[k]` (hour of completion) are the nominal estimates of `actions[k]`: lists in the order
    of `actions`, not indexed by action id; `estimate(a)` looks one up by action id."""

    __slots__ = ("sim", "truck", "actions", "est_energy", "est_time")

    def __init__(self, sim: Any):
        self.sim = sim
        self.truck = sim.active
        self.actions = sim.feasible
        self.est_energy = sim.est_energy
        self.est_time = sim.est_time

    def estimate(self, action: int) -> tuple[float, float]:
        """(energy after in kWh, hour of completion) of the feasible action id `action`."""
        try:
            k = self.actions.index(action)
        except ValueError:
            raise ValueError(f"action {action} is not feasible here (feasible: {self.actions})") from None
        return self.est_energy[k], self.est_time[k]


@runtime_checkable
class Policy(Protocol):
    """Anything with `reset(sim, seed)` (called at every episode start) and `act(decision) -> int`."""

    name: str

    def reset(self, sim: Any, seed: int) -> None: ...

    def act(self, decision: Decision) -> int: ...
