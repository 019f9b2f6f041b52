"""Route costs for the search: the pool vehicle's exact cost (label DP) behind a memo keyed by
the delivery tuple, and a lower bound for pruning moves that cannot improve: `Unit.lb` (direct
driving, the missing energy at the fastest rate) plus, when the route must charge, the smallest
detour through any charger on a leg it can still reach on the energy left."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..problem import Unit
from ..route_cost import INF


class RouteEval:
    """Exact cost and lower bound of a pool route (all pool vehicles are alike, so one unit prices
    every route); `calls` counts the exact evaluations asked, `dp_runs` those not memoised."""

    def __init__(self, unit: Unit, limit: int = 500000):
        self.unit = unit
        self._memo: dict[tuple[int, ...], float] = {}
        self._limit = limit
        self.calls = 0
        self.dp_runs = 0
        ev, v = unit.ev, unit.veh
        self.start, self.end = v.start, v.end
        self.avail = (ev.cap if v.initial_kwh is None else v.initial_kwh) - ev.bmin
        self.rate = ev.max_rate
        T = np.where(np.isfinite(ev.T), ev.T, 1e12)
        self.tl = T.tolist()
        self.el = np.where(np.isfinite(ev.E), ev.E, 1e12).tolist()
        if ev.S:
            cn = np.asarray(ev.cn)
            det = (T[:, cn][:, :, None] + T[cn, :][None, :, :]).min(axis=1) - T
            self.det = np.maximum(det, 0.0).tolist()
        else:
            self.det = None

    def cost(self, seq: Sequence[int]) -> float:
        """Driving + charging hours of the route `seq` (0 when empty, inf if infeasible)."""
        key = tuple(seq)
        self.calls += 1
        c = self._memo.get(key)
        if c is None:
            if not key:
                return 0.0
            self.dp_runs += 1
            c = self.unit.cost(key)
            if len(self._memo) > self._limit:
                self._memo.clear()
            self._memo[key] = c
        return c

    def lb(self, seq: Sequence[int]) -> float:
        """A lower bound on `cost(seq)`: direct driving, the missing energy at the fastest rate,
        and the cheapest charger detour on the legs before the energy runs out."""
        if not seq:
            return 0.0
        tl, el, det, avail = self.tl, self.el, self.det, self.avail
        u, t, e = self.start, 0.0, 0.0
        md, detour = INF, 0.0
        stops = list(seq)
        if self.end is not None and self.end != stops[-1]:
            stops.append(self.end)
        for v in stops:
            t += tl[u][v]
            e += el[u][v]
            if det is not None and not detour:
                d = det[u][v]
                if d < md:
                    md = d
                if e > avail:
                    detour = md
            u = v
        extra = e - avail
        if extra <= 0:
            return t
        return t + extra / self.rate + (detour if detour < INF else 0.0)

    def total(self, routes: Sequence[Sequence[int]]) -> float:
        """Sum of the routes' costs (inf if one is infeasible)."""
        return sum(self.cost(r) for r in routes)

    @property
    def infeasible(self) -> float:
        """The cost of an infeasible route."""
        return INF
