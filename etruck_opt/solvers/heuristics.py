"""Heuristic planners: nn2opt (the paper's 1T20S heuristic), nn2opt+, ortools, construct.

All return a `Plan` (etruck_opt.plan) whose `objective` is the plan's predicted driving +
charging + waiting + unloading hours (its `predicted_totals()["total_time_h"]`).

- ``nn2opt``: nearest-neighbour tour by travel time from the start, first-improvement 2-opt on
  start→…→end time (≤ 50 passes), and the paper's run-time charging rule (the `nn2opt-tour`
  policy) simulated with noise off; the simulated trajectory is the plan.
- ``nn2opt+``: the same tour, improved by 2-opt / or-opt on travel time and then on the exact
  route cost (driving + optimal charging, by the label DP below), with the optimal charging stops
  of the final order from the sequential MILP (`solve_instance(..., "milp", mode="sequential")`).
- ``ortools``: OR-Tools routing with charge copies (`ortools_routing`), started from the
  construction below, then a local search / ruin-and-recreate on customer orders evaluated by the
  label DP, then the exact charging of every route by the sequential MILP; the best of the
  variants (OR-Tools routes, improved routes) after exact charging is the plan.
- ``construct``: for deliveries not assigned to trucks (`Instance.deliveries_pool`), a sweep /
  nearest-neighbour construction (several sweep starts; routes ordered by NN + 2-opt and kept
  while the label DP finds them feasible), charged by the sequential MILP.

Plans of pool instances name their routes after vehicles (V0, V1, …); `assign_routes(inst, plan)`
turns them into trucks (sequential order, the plan's delivery order) so the simulator can run it.

The label DP (`RouteCost`) charges a fixed order optimally up to a battery grid: per leg drive
direct or through one or two chargers (as the MILP, screened by dominance), charge to grid
levels; labels (exact level, cost) are Pareto-pruned and bucketed on the grid. Every label is a
real charging plan, so a feasible DP route is feasible for the MILP (which may only do better).
"""
from __future__ import annotations

import dataclasses
import math
import random
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import SolverError
from ..instance import Instance, Truck
from ..plan import Plan, Step, TruckRoute
from . import tsp
from .ortools_routing import Vehicle, vehicles_of

EPS_KWH = 1e-5  # as the MILP: arrival energies stay this much above b_min
INF = math.inf


# ====================================================================== label DP (fixed order)

@dataclass
class _Opt:
    chargers: tuple[int, ...]  # charger indices
    e: tuple[float, ...]  # α-scaled energies of the hops
    t: tuple[float, ...]  # travel times of the hops


def _charge_stage(cost: np.ndarray, arrive: np.ndarray, knots: tuple, t_target: np.ndarray, t_drive: float,
                  L: np.ndarray, floor_e: float, trace: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """One charger stop of the label DP: labels with costs `cost` arrive with energies `arrive`
    (sorted) after `t_drive` hours; charging to each target level L costs T(L) − T(arrive). Returns
    the best cost per target (INF when no label can reach it; t_target = T(L)) and, with `trace`,
    the label used."""
    b, t = knots
    vals = cost + (t_drive - np.interp(arrive, b, t))
    vals[arrive < floor_e] = INF
    pm = np.minimum.accumulate(vals)
    ix = np.searchsorted(arrive, L, side="right")
    W = np.concatenate(([INF], pm))[ix] + t_target
    if not trace:
        return W, None
    arg = np.maximum.accumulate(np.where(vals <= pm, np.arange(len(vals)), -1))
    return W, np.concatenate(([-1], arg))[ix]


class RouteCost:
    """Driving + charging hours of a fixed delivery order with optimal charging stops (up to the
    battery grid), for one battery type. `cost(...)` is inf when no plan keeps the battery above
    b_min (α-conservative, as the MILP) or meets the maximum duration."""

    def __init__(self, inst: Instance, cap: float, bmin: float, grid: int | None = None, K: int = 2,
                 respect_mask: bool = True, max_singles: int = 6):
        net = inst.network
        self.inst = inst
        self.alpha = a = float(inst.decision.alpha)
        e = np.where(np.isnan(net.energy_kwh), np.inf, net.energy_kwh)
        with np.errstate(invalid="ignore"):
            self.E = np.where(e >= 0, a * e, e / a)
        self.T = np.where(np.isnan(net.time_h), np.inf, net.time_h)
        self.Tl = self.T.tolist()
        self.cap, self.bmin, self.K = float(cap), float(bmin), int(K)
        idx = net.index
        self.cn = np.array([idx[c.node] for c in inst.chargers], dtype=int)
        self.S = len(self.cn)
        self.G = int(grid or (160 if cap <= 100 else 200))
        self.levels = np.linspace(0.0, self.cap, self.G + 1)
        self.delta = self.cap / self.G
        self.knots = []
        for c in inst.chargers:
            tab = c.curve.table(self.cap)
            self.knots.append((np.asarray(tab.b, dtype=float), np.asarray(tab.t, dtype=float)))
        self.TL = [np.interp(self.levels, b, t) for b, t in self.knots]
        groups: dict[Any, int] = {}
        self.group = [groups.setdefault(c.curve, len(groups)) for c in inst.chargers]
        u_by = dict(inst.unloading_h_by_node)
        self.unload = [u_by.get(n, inst.unloading_h) for n in net.nodes]
        if self.S:
            ec = e[:, self.cn].copy()
            ec[self.cn, np.arange(self.S)] = np.inf
            self.mce = (a * ec.min(axis=1)).tolist()
        else:
            self.mce = [INF] * net.n
        self.require = respect_mask and inst.decision.require_reachable_charger
        self.max_singles = max_singles
        self._opts: dict[tuple[int, int], list[_Opt]] = {}
        self._cache: dict[tuple, float] = {}
        self._prefix: dict[tuple, tuple] = {}
        self.evaluations = 0

    # ------------------------------------------------------------------ options
    def options(self, u: int, v: int) -> list[_Opt]:
        key = (u, v)
        got = self._opts.get(key)
        if got is not None:
            return got
        E, T, cn = self.E, self.T, self.cn
        R = self.cap - self.bmin - EPS_KWH
        out: list[_Opt] = []
        if E[u, v] <= R and np.isfinite(T[u, v]):
            out.append(_Opt((), (float(E[u, v]),), (float(T[u, v]),)))
        if self.K >= 1 and self.S:
            ok = (cn != u) & (cn != v)
            e1, e2 = E[u, cn], E[cn, v]
            ts = T[u, cn] + T[cn, v]
            good = np.flatnonzero(ok & (e1 <= R) & (e2 <= R) & np.isfinite(ts))
            keep = []
            grp = np.array(self.group)
            for k in good:
                same = good[grp[good] == grp[k]]
                dom = ((ts[same] <= ts[k]) & (e1[same] <= e1[k]) & (e2[same] <= e2[k])
                       & ((ts[same] < ts[k]) | (e1[same] < e1[k]) | (e2[same] < e2[k]) | (same < k)))
                if not dom.any():
                    keep.append(int(k))
            keep.sort(key=lambda k: ts[k])
            for k in keep[: self.max_singles]:
                c = int(cn[k])
                out.append(_Opt((k,), (float(e1[k]), float(e2[k])), (float(T[u, c]), float(T[c, v]))))
            if self.K >= 2 and (self.S <= 6 or not out):
                first = np.flatnonzero(ok & (e1 <= R) & np.isfinite(T[u, cn]))
                last = np.flatnonzero(ok & (e2 <= R) & np.isfinite(T[cn, v]))
                pairs = []
                for k1 in first:
                    for k2 in last:
                        if k1 == k2:
                            continue
                        c1, c2 = int(cn[k1]), int(cn[k2])
                        if not (E[c1, c2] <= R and np.isfinite(T[c1, c2])):
                            continue
                        pt = float(T[u, c1] + T[c1, c2] + T[c2, v])
                        # dominated by one stop at a charger of the same curve (as in the MILP)
                        if E[c1, c2] >= 0 and grp[k1] == grp[k2] and any(
                                grp[k] == grp[k1] and ts[k] <= pt and e1[k] <= e1[k1] and e2[k] <= e2[k2]
                                for k in keep):
                            continue
                        pairs.append((pt, int(k1), int(k2)))
                pairs.sort()
                for _, k1, k2 in pairs[: 16 if self.S <= 6 else 6]:
                    c1, c2 = int(cn[k1]), int(cn[k2])
                    out.append(_Opt((k1, k2), (float(e1[k1]), float(E[c1, c2]), float(e2[k2])),
                                    (float(T[u, c1]), float(T[c1, c2]), float(T[c2, v]))))
        self._opts[key] = out
        return out

    def mask_lb(self, v: int, last: bool, end: int | None) -> float:
        """The simulator's reachable-charger rule as extra energy on arrival at delivery v."""
        if not self.require or (last and end is None):
            return 0.0
        lb = self.mce[v]
        if last:
            lb = min(lb, 0.0 if end == v else self.alpha * max(0.0, float(self.E[v, end] if self.E[v, end] >= 0 else 0.0)))
        return max(0.0, lb) if lb < INF else 0.0

    # ------------------------------------------------------------------ the DP
    def cost(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None,
             max_dur: float | None = None) -> float:
        """Driving + charging hours (inf if infeasible)."""
        key = (start, tuple(seq), end, b0, max_dur)
        c = self._cache.get(key)
        if c is None:
            c = self._run(start, list(seq), end, self.cap if b0 is None else b0, max_dur, False)[0]
            if len(self._cache) > 400000:
                self._cache.clear()
            self._cache[key] = c
        return c

    def charging_plan(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None,
                      max_dur: float | None = None) -> tuple[float, list[list[tuple[int, float]]]]:
        """(cost, per leg the charges [(charger index, target kWh), …]) of the best DP plan."""
        return self._run(start, list(seq), end, self.cap if b0 is None else b0, max_dur, True)

    def stops_of(self, start: int, seq: list[int], end: int | None) -> list[int]:
        stops = [start, *seq]
        if end is not None and end != stops[-1]:
            stops.append(end)
        return stops

    def _run(self, start: int, seq: list[int], end: int | None, b0: float, max_dur: float | None, trace: bool):
        self.evaluations += 1
        stops = self.stops_of(start, seq, end)
        if len(stops) == 1:
            return 0.0, []
        cap = self.cap
        floor_e = self.bmin + EPS_KWH
        L, TL, knots = self.levels, self.TL, self.knots
        Tl = self.Tl
        n_del = len(seq)
        limit = INF if max_dur is None else max_dur + 1e-9
        unload = self.unload
        # labels after a prefix of the deliveries do not depend on what follows: reuse them
        p0, lev, cost, done_service = 0, np.array([min(cap, b0)]), np.array([0.0]), 0.0
        base = (start, b0, max_dur)
        pc = self._prefix
        if not trace:
            for q in range(n_del, 0, -1):
                got = pc.get((base, tuple(seq[:q])))
                if got is not None:
                    p0, (lev, cost, done_service) = q, got
                    break
        lb_left = sum(Tl[x][y] for x, y in zip(stops[p0:], stops[p0 + 1:]))
        service_left = sum(unload[v] for v in seq[p0:])
        hist = []
        for p in range(p0, len(stops) - 1):
            u, v = stops[p], stops[p + 1]
            is_del = p + 1 <= n_del
            lb_left -= Tl[u][v]
            req = floor_e + (self.mask_lb(v, p + 1 == n_del, end) if is_del else 0.0)
            if is_del:
                done_service += unload[v]
                service_left -= unload[v]
            own = limit - done_service  # no label may cost more than this (prefix-only bound)
            slack_t = own - lb_left - max(0.0, service_left)  # nor more than this, to finish in time
            c_lev, c_cost, c_info = [], [], []
            cmin = float(cost[0])
            for oi, o in enumerate(self.options(u, v)):
                m = len(o.chargers)
                if cmin + sum(o.t) > own:
                    continue
                if m == 0:
                    c_lev.append(np.minimum(cap, lev - o.e[0]))
                    c_cost.append(cost + o.t[0])
                    if trace:
                        c_info.append((oi, np.arange(len(lev)), None, None))
                    continue
                k = o.chargers[0]
                W, par1 = _charge_stage(cost, np.minimum(cap, lev - o.e[0]), knots[k], TL[k], o.t[0], L, floor_e, trace)
                if m == 2:
                    k2 = o.chargers[1]
                    W, j1 = _charge_stage(W, np.minimum(cap, L - o.e[1]), knots[k2], TL[k2], o.t[1], L, floor_e, trace)
                    if trace:
                        c_info.append((oi, np.where(j1 >= 0, par1[np.maximum(j1, 0)], -1), j1, np.arange(len(L))))
                elif trace:
                    c_info.append((oi, par1, np.arange(len(L)), None))
                c_lev.append(np.minimum(cap, L - o.e[m]))
                c_cost.append(W + o.t[m])
            if not c_lev:
                return INF, []
            nl = np.concatenate(c_lev) if len(c_lev) > 1 else c_lev[0]
            nc = np.concatenate(c_cost) if len(c_cost) > 1 else c_cost[0]
            sel = np.flatnonzero((nl >= req) & (nc <= own))
            if not len(sel):
                return INF, []
            nl, nc = nl[sel], nc[sel]
            # Pareto: sort by level descending (cost ascending on ties), keep strictly cheaper
            order = np.lexsort((nc, -nl))
            nl, nc = nl[order], nc[order]
            keep = np.empty(len(nc), dtype=bool)
            keep[0] = True
            if len(nc) > 1:
                keep[1:] = nc[1:] < np.minimum.accumulate(nc)[:-1] - 1e-12
            kept = np.flatnonzero(keep)
            # bucket on the grid: the cheapest (= lowest) label per bucket survives
            kb = np.floor(nl[kept] / self.delta + 1e-9).astype(np.int64)
            last = np.ones(len(kept), dtype=bool)
            last[:-1] = kb[:-1] != kb[1:]
            fin = kept[last][::-1]  # ascending level
            if trace:
                src = sel[order][fin]
                sizes = np.cumsum([0] + [len(x) for x in c_lev])
                rec = []
                for s_ in src:
                    g = int(np.searchsorted(sizes, s_, side="right") - 1)
                    r = int(s_ - sizes[g])
                    oi, par, j1, j2 = c_info[g]
                    rec.append((oi, int(par[r]), None if j1 is None else int(j1[r]), None if j2 is None else int(j2[r])))
                hist.append((u, v, rec))
            lev, cost = nl[fin], nc[fin]
            if not trace and is_del and p + 1 < n_del:
                if len(pc) > 6000:
                    pc.clear()
                pc[(base, tuple(seq[:p + 1]))] = (lev, cost, done_service)
            if not trace or True:
                ok = cost <= slack_t
                if not ok.any():
                    return INF, []
                if not ok.all():
                    if trace:
                        # keep indices aligned with hist: mark dropped labels as unusable
                        cost = np.where(ok, cost, INF)
                    else:
                        lev, cost = lev[ok], cost[ok]
        best = int(np.argmin(cost))
        total = float(cost[best])
        if not trace:
            return total, []
        legs: list[list[tuple[int, float]]] = []
        i = best
        for u, v, rec in reversed(hist):
            oi, par, j1, j2 = rec[i]
            o = self.options(u, v)[oi]
            ch = []
            if len(o.chargers) >= 1:
                ch.append((o.chargers[0], float(L[j1])))
            if len(o.chargers) == 2:
                ch.append((o.chargers[1], float(L[j2])))
            legs.append(ch)
            i = par
        legs.reverse()
        return total, legs

    # ------------------------------------------------------------------ bounds
    @property
    def max_rate(self) -> float:
        """Fastest charging rate (kWh/h) of any charger for this battery."""
        r = getattr(self, "_max_rate", None)
        if r is None:
            r = 0.0
            for b, t in self.knots:
                db, dt = np.diff(b), np.diff(t)
                ok = dt > 0
                if ok.any():
                    r = max(r, float((db[ok] / dt[ok]).max()))
            self._max_rate = r = r or INF
        return r

    def lower_bound(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None) -> float:
        """Direct driving time plus the charging the direct energy needs at the fastest rate."""
        Tl = self.Tl
        El = self._El()
        u, t, e = start, 0.0, 0.0
        for v in seq:
            t += Tl[u][v]
            e += El[u][v]
            u = v
        if end is not None and end != u:
            t += Tl[u][end]
            e += El[u][end]
        b0 = self.cap if b0 is None else b0
        extra = e - (b0 - self.bmin)
        return t + (extra / self.max_rate if extra > 0 else 0.0)

    def _El(self) -> list[list[float]]:
        el = getattr(self, "_el", None)
        if el is None:
            self._el = el = np.where(np.isfinite(self.E), self.E, 1e12).tolist()
        return el


# ====================================================================== routes and their costs

@dataclass
class Unit:
    """Something that drives one route: an instance truck or a pool vehicle."""

    veh: Vehicle
    ev: RouteCost
    flexible: bool
    pool: bool

    def cost(self, seq: Sequence[int]) -> float:
        if not seq and self.pool:
            return 0.0
        v = self.veh
        return self.ev.cost(v.start, seq, v.end, v.initial_kwh, v.max_duration_h)

    def lb(self, seq: Sequence[int]) -> float:
        if not seq and self.pool:
            return 0.0
        v = self.veh
        return self.ev.lower_bound(v.start, seq, v.end, v.initial_kwh)

    def service(self, seq: Sequence[int]) -> float:
        return sum(self.ev.unload[c] for c in seq)


class Problem:
    """The routing units of an instance (trucks, then pool vehicles) with their route costs."""

    def __init__(self, inst: Instance, mode: str | None = None, K: int = 2, respect_mask: bool = True,
                 grid: int | None = None):
        self.inst = inst
        self.vehicles = vehicles_of(inst, mode)
        evs: dict[tuple[float, float], RouteCost] = {}
        self.units: list[Unit] = []
        for v in self.vehicles:
            key = (v.battery_kwh, v.min_energy_kwh)
            if key not in evs:
                evs[key] = RouteCost(inst, v.battery_kwh, v.min_energy_kwh, grid=grid, K=K, respect_mask=respect_mask)
            order = "flexible" if v.truck < 0 else (mode or inst.trucks[v.truck].order)
            self.units.append(Unit(v, evs[key], order == "flexible", v.truck < 0))
        self.pool = [inst.network.index[d] for d in inst.deliveries_pool]
        self.tau = inst.network.time_rows
        self.exact_units = self.units
        if K >= 2:
            self._fast(grid, respect_mask)

    def _fast(self, grid: int | None, respect_mask: bool) -> None:
        """Search with one charger stop per leg (twice as fast) when nothing seems to need two:
        every pooled delivery alone and every truck's initial route are as good with one."""
        fast: dict[int, RouteCost] = {}
        units = []
        for u in self.units:
            ev = fast.get(id(u.ev))
            if ev is None:
                ev = fast[id(u.ev)] = RouteCost(self.inst, u.ev.cap, u.ev.bmin, grid=grid, K=1, respect_mask=respect_mask)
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
        return [k for k, u in enumerate(self.units) if u.pool]

    def total(self, routes: list[list[int]]) -> float:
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


# ====================================================================== local search on customer orders

class Search:
    """First-improvement local search (or-opt, 2-opt, relocate, swap, 2-opt*) and ruin-and-recreate
    on the routes of a Problem; candidate moves are screened by the route cost lower bound."""

    def __init__(self, prob: Problem, deadline: float, seed: int = 0):
        self.p = prob
        self.deadline = deadline
        self.rng = random.Random(seed)

    def out_of_time(self) -> bool:
        return time.perf_counter() >= self.deadline

    # ------------------------------------------------------------------ intra-route
    def improve_route(self, k: int, seq: list[int], cur: float) -> tuple[list[int], float]:
        u = self.p.units[k]
        if not u.flexible or len(seq) < 2:
            return seq, cur
        while not self.out_of_time():
            cands = []
            n = len(seq)
            for i in range(n - 1):  # 2-opt
                for j in range(i + 1, n):
                    cands.append(seq[:i] + seq[i:j + 1][::-1] + seq[j + 1:])
            for length in (1, 2, 3):  # or-opt
                for i in range(n - length + 1):
                    seg = seq[i:i + length]
                    rest = seq[:i] + seq[i + length:]
                    for pos in range(len(rest) + 1):
                        if pos != i:
                            cands.append(rest[:pos] + seg + rest[pos:])
            scored = sorted(((u.lb(c), c) for c in cands), key=lambda x: x[0])
            found = False
            for lb, c in scored:
                if lb >= cur - 1e-9 or self.out_of_time():
                    break
                v = u.cost(c)
                if v < cur - 1e-7:
                    seq, cur, found = c, v, True
                    break
            if not found:
                break
        return seq, cur

    # ------------------------------------------------------------------ inter-route
    def _pair_moves(self, a: int, b: int, ra: list[int], rb: list[int]):
        for length in (1, 2):
            for i in range(len(ra) - length + 1):
                seg = ra[i:i + length]
                na = ra[:i] + ra[i + length:]
                for pos in range(len(rb) + 1):
                    yield na, rb[:pos] + seg + rb[pos:]
                    if length == 2:
                        yield na, rb[:pos] + seg[::-1] + rb[pos:]
        for i in range(len(ra)):
            for j in range(len(rb)):
                yield ra[:i] + [rb[j]] + ra[i + 1:], rb[:j] + [ra[i]] + rb[j + 1:]
        for i in range(len(ra) + 1):
            for j in range(len(rb) + 1):
                if (i, j) != (0, 0) and (i, j) != (len(ra), len(rb)):
                    yield ra[:i] + rb[j:], rb[:j] + ra[i:]

    def improve_pair(self, routes: list[list[int]], costs: list[float], a: int, b: int) -> bool:
        ua, ub = self.p.units[a], self.p.units[b]
        cur = costs[a] + costs[b]
        cands = []
        for na, nb in self._pair_moves(a, b, routes[a], routes[b]):
            lb = ua.lb(na) + ub.lb(nb)
            if lb < cur - 1e-9:
                cands.append((lb, na, nb))
        cands.sort(key=lambda x: x[0])
        for lb, na, nb in cands:
            if lb >= cur - 1e-9 or self.out_of_time():
                break
            ca = ua.cost(na)
            if ca == INF or ca + ub.lb(nb) >= cur - 1e-7:
                continue
            cb = ub.cost(nb)
            if ca + cb < cur - 1e-7:
                routes[a], routes[b], costs[a], costs[b] = na, nb, ca, cb
                return True
        return False

    def local_search(self, routes: list[list[int]]) -> tuple[list[list[int]], list[float]]:
        routes = [list(r) for r in routes]
        costs = [u.cost(r) for u, r in zip(self.p.units, routes)]
        pool = self.p.pool_units
        improved = True
        while improved and not self.out_of_time():
            improved = False
            for k in range(len(routes)):
                nr, nc = self.improve_route(k, routes[k], costs[k])
                if nc < costs[k] - 1e-7:
                    routes[k], costs[k], improved = nr, nc, True
            used = [k for k in pool if routes[k]]
            empty = [k for k in pool if not routes[k]][:1]
            pairs = [(a, b) for a in used for b in used + empty if a != b]
            self.rng.shuffle(pairs)
            for a, b in pairs:
                if self.out_of_time():
                    break
                if self.improve_pair(routes, costs, a, b):
                    improved = True
                    nr, nc = self.improve_route(a, routes[a], costs[a])
                    routes[a], costs[a] = nr, nc
                    nr, nc = self.improve_route(b, routes[b], costs[b])
                    routes[b], costs[b] = nr, nc
        return routes, costs

    # ------------------------------------------------------------------ ruin and recreate
    def insert(self, routes: list[list[int]], costs: list[float], c: int, allowed: list[int]) -> bool:
        """Cheapest feasible insertion of customer c into one of the allowed routes (an empty pool
        route opens a new one); False if none is feasible."""
        cands = []
        opened = False
        for k in allowed:
            u, r = self.p.units[k], routes[k]
            if not r:
                if opened:
                    continue
                opened = True
            for pos in range(len(r) + 1):
                nr = r[:pos] + [c] + r[pos:]
                cands.append((u.lb(nr) - costs[k], k, nr))
        cands.sort(key=lambda x: x[0])
        best = None
        for lbd, k, nr in cands:
            if best is not None and lbd >= best[0] - 1e-12:
                break
            v = self.p.units[k].cost(nr)
            if v < INF and (best is None or v - costs[k] < best[0]):
                best = (v - costs[k], k, nr, v)
        if best is None:
            return False
        _, k, nr, v = best
        routes[k], costs[k] = nr, v
        return True

    def ruin_recreate(self, routes: list[list[int]], costs: list[float]) -> tuple[list[list[int]], list[float]] | None:
        pool = self.p.pool_units
        custs = [c for k in pool for c in routes[k]]
        if len(custs) < 2:
            return None
        rng = self.rng
        q = rng.randint(2, max(2, min(8, len(custs) // 3 + 1)))
        tau = self.p.tau
        if rng.random() < 0.5:
            seed = rng.choice(custs)
            removed = sorted(custs, key=lambda x: tau[seed][x] + tau[x][seed])[:q]
        elif rng.random() < 0.5:
            k = rng.choice([k for k in pool if routes[k]])
            removed = list(routes[k])
        else:
            removed = rng.sample(custs, q)
        rs = set(removed)
        new = [[c for c in r if c not in rs] if k in pool else list(r) for k, r in enumerate(routes)]
        nc = [self.p.units[k].cost(r) if k in pool else costs[k] for k, r in enumerate(new)]
        rng.shuffle(removed)
        if rng.random() < 0.5:
            removed.sort(key=lambda x: -(tau[self.p.units[pool[0]].veh.start][x]))
        for c in removed:
            if self.out_of_time() or not self.insert(new, nc, c, pool):
                return None
        return new, nc

    def kick(self, routes: list[list[int]], costs: list[float]) -> tuple[list[list[int]], list[float]] | None:
        """Perturb one flexible truck's order (double bridge or a random segment move); None if
        the result is infeasible."""
        ks = [k for k, u in enumerate(self.p.units) if u.flexible and not u.pool and len(routes[k]) >= 4]
        if not ks:
            return None
        rng = self.rng
        k = rng.choice(ks)
        r = routes[k]
        n = len(r)
        if rng.random() < 0.5 and n >= 6:
            a, b, c = sorted(rng.sample(range(1, n), 3))
            nr = r[:a] + r[b:c] + r[a:b] + r[c:]
        else:
            i = rng.randrange(n - 1)
            ln = rng.randint(1, min(3, n - i))
            seg, rest = r[i:i + ln], r[:i] + r[i + ln:]
            j = rng.randrange(len(rest) + 1)
            nr = rest[:j] + (seg[::-1] if rng.random() < 0.5 else seg) + rest[j:]
        c = self.p.units[k].cost(nr)
        if c == INF:
            return None
        new, nc = [list(x) for x in routes], list(costs)
        new[k], nc[k] = nr, c
        return new, nc

    def run(self, routes: list[list[int]]) -> tuple[list[list[int]], float]:
        routes, costs = self.local_search(routes)
        best, best_cost = [list(r) for r in routes], sum(costs)
        cur, cur_cost = routes, costs
        has_pool = bool(self.p.pool_units) and any(routes[k] for k in self.p.pool_units)
        has_tours = any(u.flexible and not u.pool and len(r) >= 4 for u, r in zip(self.p.units, routes))
        if not has_pool and not has_tours:
            return best, best_cost
        fails = 0
        while not self.out_of_time():
            if has_pool and (not has_tours or self.rng.random() < 0.7):
                got = self.ruin_recreate(cur, cur_cost)
            else:
                got = self.kick(cur, cur_cost)
            if got is None:
                fails += 1
                if fails > 200:
                    break
                continue
            r2, c2 = self.local_search(got[0])
            tot = sum(c2)
            if tot < best_cost - 1e-7:
                best, best_cost = [list(r) for r in r2], tot
            if tot < sum(cur_cost) * (1.0 + 0.003 * self.rng.random()):
                cur, cur_cost = r2, c2
            elif self.rng.random() < 0.1:
                cur, cur_cost = [list(r) for r in best], list(self.p.units[k].cost(r) for k, r in enumerate(best))
        return best, best_cost


# ====================================================================== construction for the pool

def _sweep_orders(prob: Problem, n_starts: int) -> list[list[int]]:
    inst = prob.inst
    pool = prob.pool
    if not pool:
        return []
    k0 = prob.pool_units[0]
    depot = prob.units[k0].veh.start
    coords = inst.network.coordinates
    if coords is not None:
        x0, y0 = coords[depot]
        ang = {c: math.atan2(coords[c][1] - y0, coords[c][0] - x0) for c in pool}
        base = sorted(pool, key=lambda c: (ang[c], c))
    else:
        base = tsp.nearest_neighbour(prob.tau, depot, pool)
    n = len(base)
    offs = sorted({int(round(i * n / max(1, n_starts))) % n for i in range(max(1, n_starts))})
    out = []
    for o in offs:
        r = base[o:] + base[:o]
        out.append(r)
        out.append(r[::-1])
    return out


def construct_routes(prob: Problem, n_starts: int = 8, deadline: float = INF) -> tuple[list[list[int]] | None, float, list[int]]:
    """Sweep construction of the pool (trucks keep their initial orders): (routes, cost, unservable)."""
    base = prob.initial_truck_routes()
    pool_units = prob.pool_units
    if not prob.pool:
        return base, prob.total(base), []
    unservable = [c for c in prob.pool if prob.units[pool_units[0]].cost([c]) == INF]
    if unservable:
        return None, INF, unservable
    best, best_cost = None, INF
    tau = prob.tau
    for order in _sweep_orders(prob, n_starts):
        if best is not None and time.perf_counter() > deadline:
            break
        routes = [list(r) for r in base]
        free = list(pool_units)
        k = free.pop(0)
        u = prob.units[k]
        cur: list[int] = []
        cur_cost = 0.0
        ok = True
        for c in order:
            # insertion positions by driving-time increase, DP-checked in that order (first 4)
            pos = sorted(range(len(cur) + 1), key=lambda p: u.lb(cur[:p] + [c] + cur[p:]))
            placed = False
            for p in pos[:4]:
                nr = cur[:p] + [c] + cur[p:]
                v = u.cost(nr)
                if v < INF:
                    cur, cur_cost, placed = nr, v, True
                    break
            if not placed:
                routes[k] = cur
                if not free:
                    ok = False
                    break
                k = free.pop(0)
                u = prob.units[k]
                cur = [c]
                cur_cost = u.cost(cur)
        if not ok:
            continue
        routes[k] = cur
        # 2-opt each route on the exact cost
        total = prob.total(routes)
        if total < best_cost:
            best, best_cost = routes, total
    del tau
    return best, best_cost, []


# ====================================================================== plans

def _names(inst: Instance, seq: Sequence[int]) -> tuple[str, ...]:
    nodes = inst.network.nodes
    return tuple(nodes[c] for c in seq)


def routed_instance(inst: Instance, prob: Problem, routes: list[list[int]]) -> Instance:
    """The instance with one truck per route in its order (sequential): the instance's trucks with
    their new order, then the used pool vehicles as trucks named after them; no pool left."""
    trucks = []
    for u, r in zip(prob.units, routes):
        v = u.veh
        if not u.pool:
            trucks.append(dataclasses.replace(inst.trucks[v.truck], deliveries=_names(inst, r), order="sequential"))
        elif r:
            nodes = inst.network.nodes
            trucks.append(Truck(id=v.label, battery_kwh=v.battery_kwh, min_energy_kwh=v.min_energy_kwh,
                                initial_energy_kwh=v.initial_kwh, start=nodes[v.start], deliveries=_names(inst, r),
                                order="sequential", end=nodes[v.end] if v.end is not None else None,
                                max_duration_h=v.max_duration_h))
    return dataclasses.replace(inst, trucks=tuple(trucks), deliveries_pool=(), fleet=())


def assign_routes(inst: Instance, plan: Plan) -> Instance:
    """Turn a plan's routes into trucks, so that the simulator can execute the plan: each route's
    deliveries (its unload steps, in plan order) become a sequential truck of that name (an
    instance truck keeps its battery, start and end; a pool vehicle gets the fleet's)."""
    by_id = {t.id: t for t in inst.trucks}
    idx = inst.network.index
    fleet = dict(inst.fleet)
    trucks = []
    seen = set()
    for r in plan.routes:
        dels = tuple(s.node for s in r.steps if s.kind == "unload")
        seen.add(r.truck)
        if r.truck in by_id:
            trucks.append(dataclasses.replace(by_id[r.truck], deliveries=dels, order="sequential"))
            continue
        if not inst.deliveries_pool:
            raise SolverError(f"plan route {r.truck!r} names no truck of the instance and the instance has no pool")
        cap = float(fleet.get("battery_kwh", 400.0))
        start = fleet.get("start", inst.trucks[0].start if inst.trucks else inst.network.nodes[0])
        if start not in idx:
            raise SolverError(f"fleet start {start!r} is not a network node")
        trucks.append(Truck(id=r.truck, battery_kwh=cap, min_energy_kwh=float(fleet.get("min_energy_kwh", 0.05 * cap)),
                            initial_energy_kwh=float(fleet.get("initial_energy_kwh", cap)), start=start,
                            deliveries=dels, order="sequential", end=fleet.get("end"),
                            max_duration_h=fleet.get("max_duration_h")))
    for t in inst.trucks:
        if t.id not in seen:
            trucks.append(t)
    pool = set(inst.deliveries_pool)
    served = {d for t in trucks for d in t.deliveries}
    missing = sorted(pool - served)
    if missing:
        raise SolverError(f"the plan ({plan.status}) leaves {len(missing)} pooled deliveries unserved: "
                          f"{', '.join(missing[:5])}" + (f" ({plan.reason})" if plan.reason else ""))
    return dataclasses.replace(inst, trucks=tuple(trucks), deliveries_pool=(), fleet=())


def dp_steps(prob: Problem, k: int, seq: list[int]) -> list[Step] | None:
    """Nominal replay (the simulator's rules, as PlanFollower executes it) of the DP's charging
    plan for route `seq` of unit k; None if the DP finds it infeasible."""
    u = prob.exact_units[k]
    v = u.veh
    ev = u.ev
    cost, legs = ev.charging_plan(v.start, seq, v.end, v.initial_kwh, v.max_duration_h)
    if cost == INF:
        return None
    inst = prob.inst
    net = inst.network
    names = net.nodes
    en, tau = net.energy_rows, net.time_rows
    alpha = inst.decision.alpha
    stops = ev.stops_of(v.start, seq, v.end)
    cap, bmin = v.battery_kwh, v.min_energy_kwh
    b, t, here = min(cap, v.initial_kwh), 0.0, v.start
    steps: list[Step] = []
    n_del = len(seq)
    for p in range(len(stops) - 1):
        nxt = stops[p + 1]
        hops = [(int(ev.cn[kc]), target, kc) for kc, target in legs[p]] + [(nxt, None, -1)]
        for q, (node, target, kc) in enumerate(hops):
            dt, de = tau[here][node], en[here][node]
            b, t = min(cap, b - de), t + dt
            steps.append(Step("drive", names[node], dt, b, t))
            here = node
            if target is not None:
                after = hops[q + 1][0]
                need = bmin + max(0.0, alpha * en[node][after]) + 1e-6
                goal = min(max(target, need), cap)
                table = inst.chargers[kc].curve.table(cap)
                h = table.time_to(b, goal)
                if h > 1e-9:
                    b1 = table.energy_after(b, h)
                    t += h
                    steps.append(Step("charge", names[node], h, b1, t, target_kwh=goal))
                    b = b1
        if p + 1 <= n_del:
            uh = ev.unload[nxt]
            t += uh
            steps.append(Step("unload", names[nxt], uh, b, t))
    return steps


def _plan(method: str, inst: Instance, status: str, routes: list[TruckRoute], t0: float, reason: str = "",
          info: dict | None = None, bound: float | None = None) -> Plan:
    p = Plan(method=method, status=status, routes=tuple(routes), instance=inst.name, reason=reason,
             runtime_s=time.perf_counter() - t0, info=tuple(sorted((info or {}).items())))
    if routes:
        obj = p.predicted_totals()["total_time_h"]
        gap = None
        if bound is not None:
            gap = max(0.0, (obj - bound) / max(1e-9, abs(obj)))
        p = dataclasses.replace(p, objective=obj, bound=bound, gap=gap)
    return p


def _dp_plan_routes(prob: Problem, routes: list[list[int]]) -> tuple[list[TruckRoute] | None, str]:
    out = []
    for k, (u, r) in enumerate(zip(prob.units, routes)):
        if u.pool and not r:
            continue
        steps = dp_steps(prob, k, r)
        if steps is None:
            return None, f"route of {u.veh.label}"
        out.append(TruckRoute(u.veh.label, tuple(steps)))
    return out, ""


def _ports_suffice(inst: Instance, routes: list[TruckRoute]) -> bool:
    """No station can be over capacity: each has at least as many ports as routes charging there."""
    users: dict[str, int] = {}
    for r in routes:
        for node in {s.node for s in r.steps if s.kind == "charge"}:
            users[node] = users.get(node, 0) + 1
    ports = {c.node: c.ports for c in inst.chargers}
    return all(n <= ports.get(node, 0) for node, n in users.items())


def exact_charging(inst: Instance, prob: Problem, routes: list[list[int]], time_limit: float, opts: dict,
                   method: str, t0: float, info: dict | None = None) -> Plan:
    """The routes' orders charged by the sequential MILP; the label DP's plan instead where the MILP
    has none or a worse one (the DP plan has no queueing model: used only where ports suffice)."""
    from . import solve_instance

    derived = routed_instance(inst, prob, routes)
    info = dict(info or {})
    milp = None
    if derived.trucks:
        milp = solve_instance(derived, "milp", mode="sequential", time_limit=max(0.5, time_limit),
                              mip_gap=opts.get("mip_gap", 1e-4), threads=opts.get("threads", 1),
                              seed=opts.get("seed", 0), port_capacity=opts.get("port_capacity", True),
                              discrete=opts.get("discrete", False),
                              max_chargers_per_leg=opts.get("max_chargers_per_leg", 2))
    milp_ok = milp is not None and milp.status in ("optimal", "feasible") and bool(milp.routes)
    dp_routes, dp_why = (None, "") if opts.get("discrete") else _dp_plan_routes(prob, routes)
    if dp_routes is not None and (not opts.get("port_capacity", True) or _ports_suffice(inst, dp_routes)):
        dp_total = Plan("dp", "feasible", routes=tuple(dp_routes)).predicted_totals()["total_time_h"]
    else:
        dp_total = INF
    if milp_ok and milp.predicted_totals()["total_time_h"] <= dp_total + 1e-9:
        info["charging"] = "milp"
        return _plan(method, inst, "feasible", list(milp.routes), t0, milp.reason, info)
    if dp_total < INF:
        info["charging"] = "dp"
        reason = "" if not milp_ok else "the sequential MILP's plan was worse (time limit)"
        if milp is not None and not milp_ok:
            reason = f"sequential MILP: {milp.status} ({milp.reason}); charged by the label DP"
        return _plan(method, inst, "feasible", dp_routes, t0, reason, info)
    if milp_ok:
        info["charging"] = "milp"
        return _plan(method, inst, "feasible", list(milp.routes), t0, milp.reason, info)
    why = milp.reason if milp is not None else "no feasible charging plan"
    return _plan(method, inst, "infeasible", [], t0, f"{dp_why or 'the routes'}: {why}", info)


def _options(kw: dict) -> dict:
    known = {"mode", "time_limit", "mip_gap", "threads", "seed", "verbose", "port_capacity", "discrete",
             "max_chargers_per_leg", "n_starts", "ortools_share", "duration_tol_h"}
    bad = set(kw) - known
    if bad:
        raise SolverError(f"unknown option(s): {', '.join(sorted(bad))}")
    K = kw.get("max_chargers_per_leg", 2)
    if K not in (0, 1, 2):
        raise SolverError(f"max_chargers_per_leg must be 0, 1 or 2 (got {K})")
    mode = kw.get("mode")
    if mode not in (None, "sequential", "flexible"):
        raise SolverError(f"mode must be 'sequential' or 'flexible' (got {mode!r})")
    tl = kw.get("time_limit", 60.0)
    if tl is None or tl <= 0:
        raise SolverError(f"time_limit must be > 0 (got {tl})")
    return kw


def _unservable_plan(method: str, inst: Instance, prob: Problem, bad: list[int], t0: float) -> Plan:
    names = inst.network.nodes
    u = prob.units[prob.pool_units[0]].veh
    lim = f" within max_duration_h = {u.max_duration_h:g}" if u.max_duration_h is not None else ""
    return _plan(method, inst, "infeasible", [], t0,
                 f"{len(bad)} pooled deliveries cannot be served even alone (start → delivery → end with at most "
                 f"2 charger stops per leg{lim}): {', '.join(names[c] for c in bad[:5])}")


def _check_trucks(prob: Problem, routes: list[list[int]]) -> str:
    for u, r in zip(prob.exact_units, routes):
        if not u.pool and u.cost(r) == INF:
            v = u.veh
            lim = f" within max_duration_h = {v.max_duration_h:g}" if v.max_duration_h is not None else ""
            return (f"truck {v.label}: no charging plan for its deliveries in the order found keeps the battery "
                    f"above min_energy_kwh under α = {prob.inst.decision.alpha:g}{lim}")
    return ""


# ---------------------------------------------------------------------------------- nn2opt

def _simulate_tours(inst: Instance) -> tuple[list[TruckRoute], str]:
    """Run the paper's tour policy with noise off and record what happens as plan steps."""
    from ..plan import step_decision
    from ..policies.base import Decision
    from ..policies.tour import TourHeuristic
    from ..sim.engine import DONE, Simulator

    sim = Simulator(inst, trace=True, deterministic=True)
    pol = TourHeuristic()
    sim.reset(0)
    pol.reset(sim, 0)
    commands: dict[str, list[float]] = {t.id: [] for t in inst.trucks}
    sp = sim.space
    while not sim.done:
        a = pol.act(Decision(sim))
        if isinstance(a, int) and a >= sp.charge0:
            commands[inst.trucks[sim.active].id].append(sp.durations[a - sp.charge0])
        step_decision(sim, a)
    steps: dict[str, list[Step]] = {t.id: [] for t in inst.trucks}
    state: dict[str, dict] = {t.id: {"dep": 0.0, "arr": 0.0, "queue": None, "cs": 0.0, "k": 0} for t in inst.trucks}
    for t, tid, event, node, energy, *_ in sim.trace_rows:
        s = state[tid]
        if event == "depart":
            s["dep"] = t
        elif event == "arrive":
            steps[tid].append(Step("drive", node, t - s["dep"], energy, t))
            s["arr"] = t
            s["queue"] = None
        elif event == "queue":
            s["queue"] = t
        elif event == "charge_start":
            s["cs"] = t
            s["wait"] = (t - s["queue"]) if s["queue"] is not None else 0.0
        elif event == "charged":
            cmds = commands[tid]
            cmd = cmds[s["k"]] if s["k"] < len(cmds) else None
            s["k"] += 1
            steps[tid].append(Step("charge", node, t - s["cs"], energy, t, wait_h=s.get("wait", 0.0), command_h=cmd))
            s["queue"] = None
        elif event == "unloaded":
            steps[tid].append(Step("unload", node, t - s["arr"], energy, t))
    fails = [f"truck {inst.trucks[i].id}: {sim.fail_reason[i] or 'did not finish'}"
             for i in range(sim.n_trucks) if sim.status[i] != DONE]
    if sim.truncated:
        fails.append("the episode hit its time / step limit")
    return [TruckRoute(t.id, tuple(steps[t.id])) for t in inst.trucks], "; ".join(fails)


def plan_nn2opt(inst: Instance, **kw: Any) -> Plan:
    """The paper's 1T20S heuristic, as a plan (pool deliveries are first split by `construct`)."""
    kw = _options(kw)
    t0 = time.perf_counter()
    mode = kw.get("mode")
    work = inst
    if inst.deliveries_pool:
        prob = Problem(inst, mode, K=kw.get("max_chargers_per_leg", 2))
        routes, _, bad = construct_routes(prob, kw.get("n_starts", 8))
        if bad:
            return _unservable_plan("nn2opt", inst, prob, bad, t0)
        if routes is None:
            return _plan("nn2opt", inst, "infeasible", [], t0, "the construction found no routes for the pool")
        work = routed_instance(inst, prob, routes)
        # the pool's routes are tours to order (flexible), the trucks keep their own order
        pool_ids = {prob.units[k].veh.label for k in prob.pool_units}
        work = dataclasses.replace(work, trucks=tuple(
            dataclasses.replace(t, order="flexible") if t.id in pool_ids else
            dataclasses.replace(t, order=mode or inst.trucks[[x.id for x in inst.trucks].index(t.id)].order)
            for t in work.trucks))
    elif mode is not None:
        work = dataclasses.replace(inst, trucks=tuple(dataclasses.replace(t, order=mode) for t in inst.trucks))
    work = work.deterministic()
    routes, fails = _simulate_tours(work)
    status = "infeasible" if fails else "feasible"
    reason = f"the run-time rule does not complete the tour: {fails}" if fails else ""
    return _plan("nn2opt", inst, status, routes, t0, reason, {"rule": "paper 1T20S run-time rule"})


# ---------------------------------------------------------------------------------- nn2opt+

@dataclass
class _Constructed:
    kw: dict
    t0: float
    tl: float
    prob: "Problem"
    routes: list
    cost: float


def _constructed(method: str, inst: Instance, kw: dict, share: float, none_reason: str) -> "_Constructed | Plan":
    """The start of the pool planners: options, the problem, and a construction within `share` of
    the time limit; a Plan instead when some delivery cannot be served or nothing was found."""
    kw = _options(kw)
    t0 = time.perf_counter()
    tl = float(kw.get("time_limit", 60.0))
    prob = Problem(inst, kw.get("mode"), K=kw.get("max_chargers_per_leg", 2))
    routes, cost, bad = construct_routes(prob, kw.get("n_starts", 8), deadline=t0 + share * tl)
    if bad:
        return _unservable_plan(method, inst, prob, bad, t0)
    if routes is None:
        return _plan(method, inst, "infeasible", [], t0, none_reason)
    return _Constructed(kw, t0, tl, prob, routes, cost)


def plan_nn2opt_plus(inst: Instance, **kw: Any) -> Plan:
    """NN + 2-opt + or-opt on travel time, then 2-opt / or-opt on the exact route cost (label DP),
    then the optimal charging stops of that order (sequential MILP)."""
    st = _constructed("nn2opt+", inst, kw, 0.2, "the construction found no routes for the pool")
    if isinstance(st, Plan):
        return st
    kw, t0, tl, prob, routes = st.kw, st.t0, st.tl, st.prob, st.routes
    reserve = _milp_reserve(prob, routes, tl)
    search = Search(prob, t0 + tl - reserve, kw.get("seed", 0))
    for k, u in enumerate(prob.units):
        if u.flexible and routes[k]:
            c = u.cost(routes[k])
            if c < INF:
                routes[k], _ = search.improve_route(k, routes[k], c)
    why = _check_trucks(prob, routes)
    if why:
        return _plan("nn2opt+", inst, "infeasible", [], t0, why)
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, prob, routes, left, kw, "nn2opt+", t0, {"dp_cost_h": prob.total(routes)})


def _milp_reserve(prob: Problem, routes: list[list[int]], tl: float) -> float:
    """Seconds kept for the sequential MILP (model building dominates: per route and per stop)."""
    n = sum(1 for u, r in zip(prob.units, routes) if r or not u.pool)
    stops = sum(len(r) + 1 for r in routes)
    s = min(10, len(prob.inst.chargers))
    return min(0.3 * tl, 0.4 + 0.35 * max(1, n) + 0.01 * stops * s)


# ---------------------------------------------------------------------------------- ortools

def plan_ortools(inst: Instance, **kw: Any) -> Plan:
    """OR-Tools (charge copies) from the construction, then local search / ruin-and-recreate on the
    exact route cost, then exact charging (sequential MILP) of the best variant."""
    from .ortools_routing import solve_routing

    kw = _options(kw)
    t0 = time.perf_counter()
    tl = float(kw.get("time_limit", 60.0))
    seed = int(kw.get("seed", 0))
    prob = Problem(inst, kw.get("mode"), K=kw.get("max_chargers_per_leg", 2))
    routes, c0, bad = construct_routes(prob, kw.get("n_starts", 8), deadline=t0 + 0.1 * tl)
    if bad:
        return _unservable_plan("ortools", inst, prob, bad, t0)
    info: dict[str, Any] = {"construct_h": c0}
    has_choice = bool(prob.pool) or any(u.flexible and len(r) > 1 for u, r in zip(prob.units, routes or []))
    reserve = _milp_reserve(prob, routes or [[0]] * 3, tl)
    deadline = t0 + tl - reserve
    variants: list[list[list[int]]] = []
    if has_choice:
        share = float(kw.get("ortools_share", 0.3))
        budget = max(0.2, share * (deadline - time.perf_counter()))
        initial = None
        if routes is not None and prob.total(routes) < INF:
            initial = _dp_initial(prob, routes)
        dmax = max((u.veh.max_duration_h or 0.0) for u in prob.units) if prob.units else 0.0
        res = solve_routing(inst, budget, mode=kw.get("mode"), seed=seed, verbose=bool(kw.get("verbose")),
                            initial=initial, duration_tol_h=float(kw.get("duration_tol_h", 0.02 * dmax)))
        info.update({"ortools_status": res.status, "ortools_proxy_h": res.objective_h,
                     "ortools_s": res.runtime_s, "ortools_started_from_construction": res.started_from_initial,
                     "ortools_nodes": res.n_model_nodes})
        found = _routes_from_ortools(prob, res) if res.status == "feasible" else None
        if found is not None:
            found = _repair(prob, found, deadline)
        if found is not None:
            info["ortools_dp_h"] = prob.total(found)
            variants.append(found)
        if routes is not None and (found is None or prob.total(routes) < prob.total(found)):
            variants.append(routes)
        if not variants:
            why = res.reason or "OR-Tools found no routes and the construction failed"
            return _plan("ortools", inst, "infeasible", [], t0, why, info)
        start = min(variants, key=prob.total)
        search = Search(prob, deadline, seed)
        best, best_cost = search.run(start)
        info["search_h"] = best_cost
        info["dp_evaluations"] = sum({id(u.ev): u.ev.evaluations for u in prob.units}.values())
    else:
        if routes is None:
            return _plan("ortools", inst, "infeasible", [], t0, "no routes")
        best = routes
    why = _check_trucks(prob, best)
    if why:
        return _plan("ortools", inst, "infeasible", [], t0, why, info)
    left = tl - (time.perf_counter() - t0)
    plan = exact_charging(inst, prob, best, left, kw, "ortools", t0, info)
    return plan


def _dp_initial(prob: Problem, routes: list[list[int]]):
    out = []
    for u, r in zip(prob.units, routes):
        if not r:
            continue
        v = u.veh
        cost, legs = u.ev.charging_plan(v.start, r, v.end, v.initial_kwh, v.max_duration_h)
        if cost == INF:
            return None
        visits: list[tuple[int, float | None]] = []
        for c, leg in zip(r, legs):
            visits += [(int(u.ev.cn[kc]), target) for kc, target in leg]
            visits.append((c, None))
        if len(legs) > len(r):  # the leg to the end node
            visits += [(int(u.ev.cn[kc]), target) for kc, target in legs[len(r)]]
        out.append((v.label, visits))
    return out


def _routes_from_ortools(prob: Problem, res) -> list[list[int]] | None:
    label_k = {u.veh.label: k for k, u in enumerate(prob.units)}
    routes = [[] for _ in prob.units]
    customers = set(prob.pool) | {c for u in prob.units if u.veh.customers for c in u.veh.customers}
    for label, seq in res.routes:
        k = label_k.get(label)
        if k is None:
            return None
        routes[k] = [n for n in seq if n in customers]
    return routes


def _repair(prob: Problem, routes: list[list[int]], deadline: float) -> list[list[int]] | None:
    """Routes the DP finds infeasible (the OR-Tools proxy may accept some): their deliveries are
    re-inserted elsewhere (pool) — None if that fails or a truck's own route is infeasible."""
    costs = [u.cost(r) for u, r in zip(prob.units, routes)]
    bad = [k for k, c in enumerate(costs) if c == INF]
    if not bad:
        return routes
    if any(not prob.units[k].pool for k in bad):
        return None
    search = Search(prob, deadline)
    out = [list(r) for r in routes]
    removed = []
    for k in bad:
        removed += out[k]
        out[k] = []
        costs[k] = 0.0
    for c in removed:
        if not search.insert(out, costs, c, prob.pool_units):
            return None
    return out


# ---------------------------------------------------------------------------------- construct

def plan_construct(inst: Instance, **kw: Any) -> Plan:
    """Sweep / nearest-neighbour construction of the pool (trucks: their order, NN + 2-opt when
    flexible), charged optimally for the routes found (sequential MILP)."""
    st = _constructed("construct", inst, kw, 0.5, "the construction found no routes (fleet too small?)")
    if isinstance(st, Plan):
        return st
    kw, t0, tl, prob, routes, cost = st.kw, st.t0, st.tl, st.prob, st.routes, st.cost
    why = _check_trucks(prob, routes)
    if why:
        return _plan("construct", inst, "infeasible", [], t0, why)
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, prob, routes, left, kw, "construct", t0, {"dp_cost_h": cost})


PLANNERS = {"nn2opt": plan_nn2opt, "nn2opt+": plan_nn2opt_plus, "ortools": plan_ortools, "construct": plan_construct}
