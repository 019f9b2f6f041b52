"""The routing problem of an instance: its units (trucks, then pool vehicles), each with the label
DP of its battery type as route cost."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ...instance import Instance
from ..core.fleet import FleetData
from . import tsp
from .route_cost import INF, RouteCost
from .vehicles import Vehicle, vehicles_of


@dataclass
class Unit:
    """Something that drives one route: an instance truck or a pool vehicle."""

    veh: Vehicle
    ev: RouteCost
    flexible: bool
    pool: bool

    def cost(self, seq: Sequence[int]) -> float:
        """Driving + charging hours of the deliveries `seq` in this order (inf if infeasible)."""
        if not seq and self.pool:
            return 0.0
        v = self.veh
        return self.ev.cost(v.start, seq, v.end, v.initial_kwh, v.max_duration_h)

    def lb(self, seq: Sequence[int]) -> float:
        """A lower bound on `cost(seq)` (direct driving, charging at the fastest rate)."""
        if not seq and self.pool:
            return 0.0
        v = self.veh
        return self.ev.lower_bound(v.start, seq, v.end, v.initial_kwh)

    def service(self, seq: Sequence[int]) -> float:
        """Unloading hours of the deliveries `seq`."""
        return sum(self.ev.unload[c] for c in seq)


class Problem:
    """The routing units of an instance (trucks, then pool vehicles) with their route costs."""

    def __init__(self, inst: Instance, mode: str | None = None, K: int = 2, respect_mask: bool = True,
                 grid: int | None = None):
        self.inst = inst
        self.vehicles = vehicles_of(inst, mode)
        self.fleet = FleetData(inst)
        evs: dict[tuple[float, float], RouteCost] = {}
        self.units: list[Unit] = []
        for v in self.vehicles:
            key = (v.battery_kwh, v.min_energy_kwh)
            if key not in evs:
                evs[key] = RouteCost(inst, v.battery_kwh, v.min_energy_kwh, grid=grid, K=K, respect_mask=respect_mask,
                                     fleet=self.fleet)
            order = "flexible" if v.truck < 0 else (mode or inst.trucks[v.truck].order)
            self.units.append(Unit(v, evs[key], order == "flexible", v.truck < 0))
        self.pool = [inst.network.index[d] for d in inst.deliveries_pool]
        self.tau = inst.network.time_rows
        self.exact_units = self.units
        if K >= 2:
            self._fast(grid, respect_mask)

    def _fast(self, grid: int | None, respect_mask: bool) -> None:
        """Search with one charger stop per leg when nothing seems to need two: every pooled
        delivery alone and every truck's initial route are as good with one."""
        fast: dict[int, RouteCost] = {}
        units = []
        for u in self.units:
            ev = fast.get(id(u.ev))
            if ev is None:
                ev = fast[id(u.ev)] = RouteCost(self.inst, u.ev.cap, u.ev.bmin, grid=grid, K=1,
                                                respect_mask=respect_mask, fleet=self.fleet)
            units.append(Unit(u.veh, ev, u.flexible, u.pool))
        init = self.initial_truck_routes()
        for u, f, r in zip(self.units, units, init):
            if not u.pool and abs(u.cost(r) - f.cost(r)) > 1e-9 and u.cost(r) < INF:
                return
        for k in self.pool_units[:1]:
            for c in self.pool:
                a, b = self.units[k].cost([c]), units[k].cost([c])
                if a < INF and b > a + 1e-9:
                    return
        self.units = units

    @property
    def pool_units(self) -> list[int]:
        """Indices of the pool vehicles among the units."""
        return [k for k, u in enumerate(self.units) if u.pool]

    def total(self, routes: list[list[int]]) -> float:
        """Sum of the units' route costs (inf if one is infeasible)."""
        return sum(u.cost(r) for u, r in zip(self.units, routes))

    def initial_truck_routes(self) -> list[list[int]]:
        """Truck deliveries in their given order (sequential) or NN + 2-opt + or-opt (flexible)."""
        out = []
        for u in self.units:
            if u.pool:
                out.append([])
                continue
            v = u.veh
            stops = list(v.customers or ())
            if u.flexible and len(stops) > 1:
                end = v.end if v.end is not None else None
                tour = tsp.nn_2opt(self.tau, v.start, stops, end)
                tour = tsp.or_opt(self.tau, v.start, tour, end)
                stops = tour
            out.append(stops)
        return out

    def truck_failure(self, routes: list[list[int]]) -> str:
        """Why a truck's route (in the order found) has no charging plan; "" if every one has."""
        for u, r in zip(self.exact_units, routes):
            if not u.pool and u.cost(r) == INF:
                v = u.veh
                lim = f" within max_duration_h = {v.max_duration_h:g}" if v.max_duration_h is not None else ""
                return (f"truck {v.label}: no charging plan for its deliveries in the order found keeps the battery "
                        f"above min_energy_kwh under α = {self.inst.decision.alpha:g}{lim}")
        return ""

    def unservable_reason(self, bad: list[int]) -> str:
        """The message for pooled deliveries (node indices `bad`) that no vehicle can serve even alone."""
        names = self.inst.network.nodes
        u = self.units[self.pool_units[0]].veh
        lim = f" within max_duration_h = {u.max_duration_h:g}" if u.max_duration_h is not None else ""
        return (f"{len(bad)} pooled deliveries cannot be served even alone (start → delivery → end with at most "
                f"2 charger stops per leg{lim}): {', '.join(names[c] for c in bad[:5])}")
