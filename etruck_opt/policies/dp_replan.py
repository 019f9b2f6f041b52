"""Closed-loop re-planning by the label DP (policy ``dp-replan``): milp-replan's loop at a heuristic's cost.

At every decision the truck's remaining deliveries are planned again from the realised state (its
node, energy, clock). The charging along an order is the heuristics' label DP (`RouteCost`: the
best stations and amounts for the order, α-conservative, on the battery grid). A sequential truck
keeps its listed order; a flexible one takes the cheapest by the DP of a few (`orders`): a short
tour from where it is to its end (`tsp.short_tour`, by travel time), its reverse, and the order it
last planned (a fresh tour alone ignores the stations and can undo a good plan step by step). Every
leg may use two stations (`RouteCost(pairs=True)`): a truck re-planned far from its deliveries can
need two charges before the next one. At a station where the truck may charge, charging there
first (to one of `HERE_LEVELS` levels, or to the level its last plan meant to reach there) is
weighed against leaving. The first step is taken.

With noise off the plan in force at each decision is never worse than the rest of the last one (a
continuation is always among the candidates, and the DP's α-energies are the most a trip uses), so
the route driven is at most as long as the first plan. It knows nothing of the ports other trucks
hold (the simulator queues it, first come, first served). Where the DP finds no plan, or its first
drive breaks the simulator's α rule, `plan_step` gives None and `act` falls back to the paper's
heuristic, counted as a deviation.
"""
from __future__ import annotations

from typing import Any

from ..sim.actions import drive_action
from ..solvers.heuristics.route_cost import INF, RouteCost
from ..solvers.heuristics.tsp import short_tour
from .heuristic import FleetHeuristic

HERE_LEVELS = 8  # charge-here targets tried at a station: b + (cap − b)·k / HERE_LEVELS, k = 1 … 8
FIRST_EACH = 8  # with at most this many deliveries left, a tour starting with each is weighed too
_TOL_H = 1e-9


class DPReplan:
    """Closed-loop policy: at each decision, the truck's remaining route re-planned by tour + label DP."""

    name = "dp-replan"

    def __init__(self) -> None:
        self.deviations = 0
        self._inst: Any = None
        self._costs: dict[tuple[float, float], RouteCost] = {}
        self._last: dict[int, list[int]] = {}  # truck → the order it last planned
        self._target: dict[int, tuple[int, float]] = {}  # truck → (station, kWh) its plan charges at next
        self.planned: dict[int, float] = {}  # truck → hours driving and charging of the plan in force
        self._fallback = FleetHeuristic()

    def reset(self, sim: Any, seed: int) -> None:
        """Start an episode (the DP tables are kept for the same instance)."""
        if self._inst is not sim.instance:
            self._inst = sim.instance
            self._costs = {}
        self.deviations = 0
        self._last = {}
        self._target = {}
        self.planned = {}
        self._fallback.reset(sim, seed)

    def _route_cost(self, sim: Any, i: int) -> RouteCost:
        key = (float(sim.cap[i]), float(sim.bmin[i]))
        rc = self._costs.get(key)
        if rc is None:
            rc = self._costs[key] = RouteCost(sim.instance, *key, pairs=True)
        return rc

    def orders(self, sim: Any, i: int) -> list[list[int]]:
        """The orders of the remaining deliveries weighed by the DP: the listed one (sequential), or
        (flexible) a short tour from here, its reverse, the order the truck last planned (without
        the deliveries served since) and, with at most `FIRST_EACH` left, a short tour that starts
        with each of them (where the stations are can make another first delivery the only way)."""
        rem = list(sim.remaining[i])
        if not sim.flexible[i] or len(rem) < 2:
            return [rem]
        here, tau = sim.node[i], sim.tau
        end = sim.end_node[i] if sim.end_node[i] >= 0 else None
        tour = short_tour(tau, here, rem, end)
        out = [tour, tour[::-1]]
        left = set(rem)
        kept = [v for v in self._last.get(i, ()) if v in left]
        if len(kept) == len(rem):
            out.append(kept)
        if len(rem) <= FIRST_EACH:
            out += [[v, *short_tour(tau, v, [u for u in rem if u != v], end)] for v in rem if v != tour[0]]
        seen: set[tuple[int, ...]] = set()
        return [o for o in out if not (tuple(o) in seen or seen.add(tuple(o)))]

    def plan_step(self, sim: Any, i: int, acts: list[int]) -> Any:
        """The first step of truck i's re-planned route, as the runner takes it (an action id, or
        ("charge", hours)); None when the DP finds no plan from here or its first drive is not allowed."""
        if self._inst is not sim.instance:
            self.reset(sim, 0)
        rc = self._route_cost(sim, i)
        here, b = sim.node[i], float(sim.energy[i])
        end = sim.end_node[i] if sim.end_node[i] >= 0 else None
        left = None if sim.max_dur[i] is None else float(sim.max_dur[i]) - float(sim.t)
        costs = {tuple(o): rc.cost(here, o, end, b, left) for o in self.orders(sim, i)}
        seq = list(min(costs, key=costs.__getitem__))
        if not seq and (end is None or end == here):
            return None
        best = (costs[tuple(seq)], 0.0, seq)  # (planned hours, charge here first, order)
        k = sim.port[i]
        if k >= 0 and sim.charger_node[k] == here and not sim.just_charged[i] and b < sim.cap[i]:
            best = min(best, self._charge_here(sim, i, k, rc, costs, seq, left), key=lambda r: r[0])
        cost, hours, seq = best
        if cost == INF:
            return None
        self._last[i] = seq
        self.planned[i] = cost
        self._target.pop(i, None)
        if hours > 0.0:
            return ("charge", hours)
        _, legs = rc.charging_plan(here, seq, end, b, left)
        first = legs[0] if legs else []
        v = int(rc.cn[first[0][0]]) if first else (seq[0] if seq else end)
        if not sim.alpha * sim.en[here][v] < b - sim.bmin[i]:
            return None
        if first:
            self._target[i] = first[0]
        return drive_action(sim, i, v, acts)

    def _charge_here(self, sim: Any, i: int, k: int, rc: RouteCost, costs: dict, seq: list[int],
                     left: float | None) -> tuple[float, float, list[int]]:
        """The best (planned hours, hours charged here, order) among charging at station k first to
        one of `HERE_LEVELS` levels or to the level the last plan meant to reach here, followed by
        the best order or by the last plan's order."""
        table, b, cap = sim.tables[i][k], float(sim.energy[i]), float(sim.cap[i])
        end = sim.end_node[i] if sim.end_node[i] >= 0 else None
        goals = [b + (cap - b) * j / HERE_LEVELS for j in range(1, HERE_LEVELS + 1)]
        meant = self._target.get(i)
        if meant is not None and meant[0] == k and meant[1] > b:
            goals.append(min(cap, meant[1]))
        todo = set(seq)
        kept = [v for v in self._last.get(i, ()) if v in todo]
        orders = [seq] + ([kept] if len(kept) == len(seq) and kept != seq and tuple(kept) in costs else [])
        best = (INF, 0.0, seq)
        for goal in goals:
            h = table.time_to(b, goal)
            if h <= _TOL_H:
                continue
            rest = None if left is None else left - h
            after = table.energy_after(b, h)
            for o in orders:
                c = h + rc.cost(sim.node[i], o, end, after, rest)
                if c < best[0] - _TOL_H:
                    best = (c, h, o)
        return best

    def act(self, decision: Any) -> Any:
        """The first step of a fresh DP plan from the realised state (the fleet heuristic if none)."""
        a = self.plan_step(decision.sim, decision.truck, decision.actions)
        if a is None:
            self.deviations += 1
            return self._fallback.act(decision)
        return a


def dp_replan_policy(instance: Any = None, arg: str | None = None, seed: int = 0) -> DPReplan:
    """The `dp-replan` policy (no options)."""
    return DPReplan()


__all__ = ["DPReplan", "dp_replan_policy"]
