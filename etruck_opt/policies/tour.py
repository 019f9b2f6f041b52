"""The paper's 1T20S heuristic: a nearest-neighbour + 2-opt tour, followed at run time.

At each decision: drive to the first remaining tour stop the feasible set allows (then the end
node); else charge for the shortest offered duration after which the next tour stop
is offered; else drive to the offered charger from
which the next tour stop is cheapest in energy. Sequential trucks keep their given order.
"""
from __future__ import annotations

from typing import Any

from ..sim.actions import CHARGE, NAV_CHARGER, precomputed
from ..solvers.heuristics.tsp import nn_2opt
from .base import Decision


class TourHeuristic:
    """Follows a nearest-neighbour + 2-opt tour per flexible truck, charging only when needed."""

    name = "nn2opt-tour"

    def __init__(self) -> None:
        self.tours: list[list[int]] = []

    def reset(self, sim: Any, seed: int) -> None:
        self.tours = []
        for i in range(sim.n_trucks):
            stops = sim.stops[i]
            if sim.flexible[i] and stops:
                end = sim.end_node[i] if sim.end_node[i] >= 0 else sim.start_node[i]
                self.tours.append(nn_2opt(sim.tau, sim.start_node[i], stops, end))
            else:
                self.tours.append(list(stops))

    def act(self, decision: Decision) -> int:
        sim, i, acts = decision.sim, decision.truck, decision.actions
        sp = sim.space
        offered = set(acts)
        rem = sim.remaining[i]
        slots = sim.stops[i]
        for v in self.tours[i]:
            if v in rem:
                a = sp.n_chargers + slots.index(v)
                if a in offered:
                    return a
        if not rem and sp.end_action in offered:
            return sp.end_action
        nxt = next((v for v in self.tours[i] if v in rem), sim.end_node[i])
        charges = [(a, b) for a, b in zip(acts, decision.est_energy) if sp.kind(a) == CHARGE]
        if charges:
            return next((a for a, b in charges if nxt < 0 or _can_continue(sim, i, nxt, b)), charges[-1][0])
        chargers = [a for a in acts if sp.kind(a) == NAV_CHARGER]
        if chargers and nxt >= 0:
            return min(chargers, key=lambda a: (sim.en[sim.charger_node[a]][nxt], a))
        return acts[0]


def tour_policy(instance: Any, arg: str | None, seed: int) -> TourHeuristic:
    """The 1T20S tour heuristic (policy 'nn2opt-tour')."""
    return TourHeuristic()


def _can_continue(sim: Any, i: int, v: int, energy: float) -> bool:
    """Would the trip to v be offered with `energy` on board (α-safety + a charger after)?"""
    avail = energy - sim.bmin[i]
    need = sim.alpha * sim.en[sim.node[i]][v]
    last = len(sim.remaining[i]) <= 1
    near = precomputed(sim).min_charger_energy[v]
    after = sim.alpha * (near if not last or sim.end_node[i] < 0 else min(near, sim.en[v][sim.end_node[i]]))
    return need + after < avail
