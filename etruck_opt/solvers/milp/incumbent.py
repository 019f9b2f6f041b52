"""A first route for every truck before the MILP: the label DP's charging of a heuristic order.

The incumbents make the MILP anytime. A truck the MILP cannot solve in time keeps its incumbent;
a sequential truck whose incumbent meets its lower bound needs no MILP at all; a flexible truck's
incumbent order is a MIP start. Incumbents are `TruckSolution`s in the model's terms (α-energies,
PWL charging times), so they mix with the MILP's routes in the port loop and in the totals.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.deadline import Deadline
from ..core.options import Option
from ..core.windows import PortWindows, start_times
from ..heuristics import tsp
from ..heuristics.problem import Problem
from ..heuristics.route_cost import RouteCost
from ..heuristics.search import Search
from .context import Ctx
from .specs import NULL
from .types import INF, ChargeVisit, Leg, PortVisit, TruckSolution, TruckSpec
from .windowed_dp import WindowedDP


@dataclass(frozen=True)
class Incumbent:
    """A truck's heuristic route and a valid lower bound on its finish (None when unknown)."""

    sol: TruckSolution
    lower: float | None

    @property
    def finish(self) -> float:
        """The route's finish time (model time)."""
        return self.sol.finish

    def proven(self, mip_gap: float) -> bool:
        """The route is within `mip_gap` (relative) of the lower bound: no MILP needed."""
        return self.lower is not None and self.finish - self.lower <= mip_gap * max(1e-9, abs(self.finish)) + 1e-9


def lower_bound(ctx: Ctx, spec: TruckSpec) -> float | None:
    """A valid lower bound on a sequential truck's finish: per leg its fastest option, plus the
    charging that the least nominal energy of the legs needs at the fastest PWL rate (the model
    times a charge from the nominal arrival level); None if flexible."""
    if spec.flexible or spec.empty or spec.start_charger >= 0:
        return None
    drive = energy = 0.0
    for p in range(len(spec.stops) - 1):
        opts = [o for q, os in spec.arcs.get(p, ()) for o in os if q == p + 1]
        if not opts:
            return None
        drive += min(sum(o.t) for o in opts)
        energy += min(sum(o.e_nom) for o in opts)
    unload = sum(s.unload for s in spec.stops if s.kind == "delivery")
    deficit = energy - (spec.b0 - spec.bmin)
    charge = 0.0
    if deficit > 0:
        rate = max_rate(ctx, spec)
        if rate <= 0:
            return None
        charge = deficit / rate
    return spec.t0 + drive + unload + charge


def max_rate(ctx: Ctx, spec: TruckSpec) -> float:
    """The fastest charging rate (kWh/h) of any PWL segment of any charger for this battery."""
    best = 0.0
    for g in range(len(ctx.group_curves)):
        pwl = ctx.pwl(g, spec.cap, spec.bmin)
        for s in pwl.slopes:
            if s > 0:
                best = max(best, 1.0 / s)
    return best


def _option(ctx: Ctx, u: int, v: int, chargers: tuple[int, ...]) -> Option:
    """The way u → v through `chargers` (indices), with the hops' α-energies and times."""
    nodes = [u, *(int(ctx.charger_nodes[k]) for k in chargers), v]
    hops = list(zip(nodes, nodes[1:]))
    return Option(tuple(chargers), tuple(float(ctx.energy_alpha[a, b]) for a, b in hops),
                  tuple(float(ctx.time[a, b]) for a, b in hops), en=tuple(float(ctx.energy[a, b]) for a, b in hops))


def as_solution(ctx: Ctx, spec: TruckSpec, positions: list[int], charges: list[list[tuple[int, float]]],
                K: int, ports: PortWindows | None = None) -> TruckSolution | None:
    """The route through the spec's stops `positions` (start first) with per leg the charges
    [(charger, target kWh)], timed as the model times it (a charge lasts from the nominal arrival
    level to the target; the α-level must stay above b_min); None if it breaks the battery's limits.
    With `ports`, each charge starts when the port-window rule lets it (None where it cannot, or
    when the waits push the finish past the horizon)."""
    t, b, bn = spec.t0, spec.b0, spec.b0
    legs, visits = [], []
    stops = spec.stops
    for n_leg, (p, q) in enumerate(zip(positions, positions[1:])):
        if stops[q].kind == "sink":
            legs.append(Leg(p, q, NULL, ()))
            continue
        ch = charges[n_leg] if n_leg < len(charges) else []
        o = _option(ctx, stops[p].node, stops[q].node, tuple(k for k, _ in ch))
        done = []
        for j, (k, target) in enumerate(ch):
            t += o.t[j]
            b, bn = min(spec.cap, b - o.e[j]), min(spec.cap, bn - o.e_nom[j])
            if b < spec.bmin:
                return None
            target = min(spec.cap, max(target, bn))
            pwl = ctx.pwl(ctx.curve_group[k], spec.cap, spec.bmin)
            dur = max(0.0, pwl(target) - pwl(bn))
            slot = (spec.index, p, K - o.m + j + 1)
            start = t
            if ports is not None and ports.of(k):
                start = float(start_times(np.array(t), np.array(dur), ports.of(k), ports.wait_ok))
                if start != start:  # NaN: no start the rule allows
                    return None
            done.append(ChargeVisit(k, target, None, start - t, t, start, start + dur, slot))
            visits.append(PortVisit(k, start, start + dur, slot))
            t, b, bn = start + dur, target, target
        t += o.t[o.m]
        b, bn = min(spec.cap, b - o.e[o.m]), min(spec.cap, bn - o.e_nom[o.m])
        if b < spec.bmin - 1e-9:
            return None
        t += stops[q].unload if stops[q].kind == "delivery" else 0.0
        legs.append(Leg(p, q, o, tuple(done)))
    if spec.max_finish is not None and t > spec.max_finish + 1e-9:
        return None
    if ports is not None and t > spec.horizon + 1e-9:
        return None
    return TruckSolution(spec.index, tuple(legs), tuple(visits), t)


def _positions(spec: TruckSpec, order: list[int]) -> list[int]:
    """The spec's stop positions of a delivery order (nodes), from the start to the terminal."""
    pos = {s.node: p for p, s in enumerate(spec.stops) if s.kind == "delivery"}
    out = [0] + [pos[n] for n in order]
    if out[-1] != spec.terminal:
        out.append(spec.terminal)
    return out


class Incumbents:
    """Label-DP routes for the trucks of a fleet, one evaluator per battery type."""

    def __init__(self, ctx: Ctx, mode: str | None, seed: int = 0):
        self.ctx, self.mode, self.seed = ctx, mode, seed
        st = ctx.settings
        self._evs: dict[tuple[float, float], RouteCost] = {}
        self._wdps: dict[tuple[float, float, int], WindowedDP] = {}
        self._prob: Problem | None = None
        self.K, self.respect = st.K, st.respect_mask

    def _ev(self, spec: TruckSpec) -> RouteCost:
        key = (spec.cap, spec.bmin)
        ev = self._evs.get(key)
        if ev is None:
            ev = self._evs[key] = RouteCost(self.ctx.inst, spec.cap, spec.bmin, K=self.K,
                                            respect_mask=self.respect, fleet=self.ctx)
        return ev

    def order(self, spec: TruckSpec, deadline: Deadline) -> list[int]:
        """A delivery order (nodes): the listed one (sequential), else nearest neighbour + 2-opt +
        or-opt on travel time, then 2-opt / or-opt on the exact route cost while time allows."""
        dels = [s.node for s in spec.stops if s.kind == "delivery"]
        if not spec.flexible or len(dels) < 2:
            return dels
        end = spec.stops[spec.terminal].node if spec.stops[spec.terminal].kind == "end" else None
        tau = self.ctx.inst.network.time_rows
        tour = tsp.or_opt(tau, spec.stops[0].node, tsp.nn_2opt(tau, spec.stops[0].node, dels, end), end)
        if self._prob is None:
            self._prob = Problem(self.ctx.inst, self.mode, K=self.K, respect_mask=self.respect)
        unit = self._prob.units[spec.index]
        cost = unit.cost(tour)
        if cost < INF and not deadline.passed():
            tour, _ = Search(self._prob, deadline.end, self.seed).improve_route(spec.index, tour, cost)
        return tour

    def route(self, spec: TruckSpec, order: list[int]) -> TruckSolution | None:
        """The DP's charging of `order` as the model's route (None if the DP finds none)."""
        stops = spec.stops
        end = stops[spec.terminal].node if stops[spec.terminal].kind == "end" else None
        max_dur = None if spec.max_finish is None else spec.max_finish - spec.t0
        cost, legs = self._ev(spec).charging_plan(stops[0].node, order, end, spec.b0, max_dur)
        if cost == INF:
            return None
        return as_solution(self.ctx, spec, _positions(spec, order), legs, self.K)

    def around(self, spec: TruckSpec, sol: TruckSolution, blocked: dict, wait_ok: bool,
               alternatives: int = 0) -> TruckSolution | None:
        """The truck's route `sol` (its delivery order kept) charged again around the windows
        `blocked` (charger → hours in which no port is free) by the windowed DP, with the
        `alternatives` fastest dominated detours of each leg too; None if it finds none."""
        if spec.empty or spec.start_charger >= 0:
            return None
        key = (spec.cap, spec.bmin, alternatives)
        dp = self._wdps.get(key)
        if dp is None:
            dp = self._wdps[key] = WindowedDP(self.ctx, spec.cap, spec.bmin, self.K, self.respect, alternatives)
        order = [spec.stops[leg.q].node for leg in sol.legs if spec.stops[leg.q].kind == "delivery"]
        stops = spec.stops
        end = stops[spec.terminal].node if stops[spec.terminal].kind == "end" else None
        last = min(spec.horizon, spec.max_finish if spec.max_finish is not None else INF)
        ports = PortWindows(blocked, wait_ok, spec.t0)
        hours, legs = dp.plan(stops[0].node, order, end, spec.b0, last - spec.t0, ports)
        if hours == INF:
            return None
        return as_solution(self.ctx, spec, _positions(spec, order), legs, self.K, ports)

    def of(self, spec: TruckSpec, deadline: Deadline, hint_order: list[int] | None = None) -> Incumbent | None:
        """The truck's incumbent (the better of its own order and `hint_order`), or None."""
        if spec.empty or spec.start_charger >= 0 or spec.blocked:
            return None
        best = None
        for order in ([hint_order] if hint_order else []) + [self.order(spec, deadline)]:
            sol = self.route(spec, order)
            if sol is not None and (best is None or sol.finish < best.finish - 1e-9):
                best = sol
        return None if best is None else Incumbent(best, lower_bound(self.ctx, spec))
