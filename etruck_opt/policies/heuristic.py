"""The paper's fleet heuristic (PAPER_FACTS.md), queue-blind by design.

Go to the next delivery if the battery covers it plus reaching the nearest charger afterwards
(just the delivery if it is the last stop); else, at a charger, charge for the smallest listed
duration covering 1.05 × the shortfall at an assumed linear 42.5 kW; else drive to the reachable
charger that minimises that required charging time. Energies are conservative (× α).
One addition of ours: chargers already visited since the truck's last delivery are avoided
when another is offered (the paper's rule can shuttle between two chargers until the time limit).
"""
from __future__ import annotations

from typing import Any

from ..sim.actions import CHARGE, NAV_CHARGER, precomputed
from .base import Decision

ASSUMED_KW = 42.5


class FleetHeuristic:
    """The paper's fleet heuristic; `conservative` (heuristic+) keeps α-safe energies above the
    battery minimum."""

    def __init__(self, conservative: bool = False) -> None:
        self.conservative = conservative
        self.name = "heuristic+" if conservative else "heuristic"
        self.visited: dict[int, tuple[int, set[int]]] = {}

    def reset(self, sim: Any, seed: int) -> None:
        self.visited = {}

    def act(self, decision: Decision) -> int:
        sim, i, acts = decision.sim, decision.truck, decision.actions
        sp = sim.space
        st = precomputed(sim)
        alpha = sim.alpha if self.conservative else 1.0
        n = sim.node[i]
        avail = sim.energy[i] - (sim.bmin[i] if self.conservative else 0.0)
        rem = sim.remaining[i]
        if sim.flexible[i] and rem:
            d = min(rem, key=sim.tau[n].__getitem__)
        else:
            d = rem[0] if rem else sim.end_node[i]
        last = len(rem) <= 1 and (sim.end_node[i] < 0 or not rem)

        def need_from(u: int) -> float:
            return alpha * sim.en[u][d] + (0.0 if last else alpha * st.min_charger_energy[d])

        goal = (sp.n_chargers + sim.stops[i].index(d)) if rem else sp.end_action
        need = need_from(n)
        if need < avail and goal in acts:
            return goal
        charges = [a for a in acts if sp.kind(a) == CHARGE]
        if charges:
            hours = 1.05 * (need - avail) / ASSUMED_KW
            for a in charges:
                if sp.durations[a - sp.charge0] >= hours:
                    return a
            return charges[-1]
        done, seen = self.visited.get(i, (-1, set()))
        if done != sim.done_count[i]:
            seen = set()
        if sim.charger_at[n] >= 0:
            seen.add(n)
        self.visited[i] = (sim.done_count[i], seen)
        options = [a for a in acts if sp.kind(a) == NAV_CHARGER]
        fresh = [a for a in options if sim.charger_node[a] not in seen]
        best, best_key = None, None
        for a in fresh or options:
            c = sim.charger_node[a]
            shortfall = need_from(c) - (avail - alpha * sim.en[n][c])
            key = (max(0.0, shortfall) / ASSUMED_KW, sim.tau[n][c])
            if best_key is None or key < best_key:
                best, best_key = a, key
        if best is not None:
            return best
        return goal if goal in acts else acts[0]


def heuristic_policy(instance: Any, arg: str | None, seed: int) -> FleetHeuristic:
    """The paper's fleet heuristic (policy 'heuristic')."""
    return FleetHeuristic()


def conservative_heuristic_policy(instance: Any, arg: str | None, seed: int) -> FleetHeuristic:
    """The α-conservative fleet heuristic (policy 'heuristic+')."""
    return FleetHeuristic(conservative=True)
