"""The order layer: delivery orders per unit from the construction, OR-Tools routing with charge
copies and a local search / ruin-and-recreate on the label DP's cost, without the exact charging.

`ortools_orders` is what the "ortools" planner does before it charges the orders found; the MILP
uses it for the orders of its MIP starts.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from ...instance import Instance
from .construct import construct_routes
from .ortools import RoutingResult, solve_routing
from .problem import Problem
from .route_cost import INF
from .search import Search

# the exact charging's time, fitted from above on generated E-VRP-NL pools (10–320 deliveries) and
# the California fleets (1T3S–100T3S, 1T20S), at least the slowest charging of a handful of routes
# measured (2.85 s, a public 20-customer pool) where the limit is long enough for that to be a
# small share of it: see docs/benchmarks.md
RESERVE_MIN_S = 3.0
RESERVE_MIN_SHARE = 0.1
RESERVE_S = 0.3
RESERVE_PER_ROUTE_S = 0.1
RESERVE_PER_STOP_CHARGER_S = 0.003


@dataclass
class OrderSearch:
    """The outcome of `ortools_orders`: the problem, per unit its deliveries in order (network node
    indices; None when nothing was found), a status with its reason ("feasible"; "infeasible" when
    some delivery cannot be served or the routes found fail; "time_limit" when OR-Tools found no
    solution in its time and the construction none either), the stages' facts (`info`), the
    start time (`time.perf_counter()`) and, where the order layer is a search that can go on from
    where it stopped (`hgs_orders`: its `HGS`, with `resume`), that search."""

    prob: Problem
    routes: list[list[int]] | None
    status: str
    reason: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    t0: float = 0.0
    search: Any = None

    @property
    def ok(self) -> bool:
        """Whether orders were found for every unit."""
        return self.status == "feasible" and self.routes is not None


def charging_reserve_s(prob: Problem, routes: list[list[int]], tl: float) -> float:
    """Seconds of the time limit `tl` kept for the exact charging by the sequential MILP: an upper
    estimate of its time for these routes (a setup per route, the models grow with stops × charger
    options; never below `RESERVE_MIN_S` or `RESERVE_MIN_SHARE` of the limit, whichever is less:
    that costs a small instance's converged search nothing), at most half the limit. The MILP is
    anytime per truck (each keeps its label-DP charging until the MILP finds better), so a reserve
    cut short loses only part of its gain."""
    n = sum(1 for u, r in zip(prob.units, routes) if r or not u.pool)
    stops = sum(len(r) + 1 for r in routes)
    fit = RESERVE_S + RESERVE_PER_ROUTE_S * max(1, n) + RESERVE_PER_STOP_CHARGER_S * stops * len(prob.inst.chargers)
    return min(0.5 * tl, max(min(RESERVE_MIN_S, RESERVE_MIN_SHARE * tl), fit))


def ortools_orders(inst: Instance, *, time_limit: float, seed: int = 0, mode: str | None = None,
                   max_chargers_per_leg: int = 2, n_starts: int = 8, ortools_share: float = 0.3,
                   duration_tol_h: float | None = None, verbose: bool = False) -> OrderSearch:
    """Delivery orders for every unit: the sweep construction, OR-Tools routing started from it
    (charge copies), then local search / ruin-and-recreate on the label DP's cost until the
    deadline, which leaves `charging_reserve_s` of `time_limit` for the exact charging."""
    t0 = time.perf_counter()
    tl = float(time_limit)
    seed = int(seed)
    prob = Problem(inst, mode, K=max_chargers_per_leg)
    routes, c0, bad = construct_routes(prob, n_starts, deadline=t0 + 0.1 * tl)
    if bad:
        return OrderSearch(prob, None, "infeasible", prob.unservable_reason(bad), {}, t0)
    info: dict[str, Any] = {"construct_h": c0}
    has_choice = bool(prob.pool) or any(u.flexible and len(r) > 1 for u, r in zip(prob.units, routes or []))
    reserve = charging_reserve_s(prob, routes or [[0]] * 3, tl)
    deadline = t0 + tl - reserve
    variants: list[list[list[int]]] = []
    if has_choice:
        budget = max(0.2, float(ortools_share) * (deadline - time.perf_counter()))
        initial = None
        if routes is not None and prob.total(routes) < INF:
            initial = _dp_initial(prob, routes)
        dmax = max((u.veh.max_duration_h or 0.0) for u in prob.units) if prob.units else 0.0
        tol = float(0.02 * dmax if duration_tol_h is None else duration_tol_h)
        res = solve_routing(inst, budget, mode=mode, seed=seed, verbose=bool(verbose), initial=initial,
                            duration_tol_h=tol)
        info.update({"ortools_status": res.status, "ortools_proxy_h": res.objective_h,
                     "ortools_s": res.runtime_s, "ortools_started_from_construction": res.started_from_initial,
                     "ortools_nodes": res.n_model_nodes})
        found = _routes_from_ortools(prob, res) if res.status == "feasible" else None
        if found is not None:
            found = _reinsert_infeasible(prob, found, deadline)
        if found is not None:
            info["ortools_dp_h"] = prob.total(found)
            variants.append(found)
        if routes is not None and (found is None or prob.total(routes) < prob.total(found)):
            variants.append(routes)
        if not variants:
            why = res.reason or "OR-Tools found no routes and the construction failed"
            # OR-Tools routing proves nothing: without any solution it simply ran out of time
            status = "time_limit" if not res.routes else "infeasible"
            return OrderSearch(prob, None, status, f"{why}; the construction found no routes either", info, t0)
        start = min(variants, key=prob.total)
        search = Search(prob, deadline, seed)
        best, best_cost = search.run(start)
        info["search_h"] = best_cost
        info["dp_evaluations"] = sum({id(u.ev): u.ev.evaluations for u in prob.units}.values())
    else:
        if routes is None:
            return OrderSearch(prob, None, "infeasible", "no routes", {}, t0)
        best = routes
    why = prob.truck_failure(best)
    if why:  # the exact charging (MILP) plans that truck or says why not, one truck at a time
        info["dp_infeasible"] = why
    return OrderSearch(prob, best, "feasible", "", info, t0)


def _dp_initial(prob: Problem, routes: list[list[int]]) -> list[tuple[str, list[tuple[int, float | None]]]] | None:
    """The routes with the label DP's charging as an OR-Tools start solution (per vehicle label its
    visits: (delivery, None) and (charger node, level to charge to)); None if one is infeasible."""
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


def _routes_from_ortools(prob: Problem, res: RoutingResult) -> list[list[int]] | None:
    """Per unit the deliveries of OR-Tools' routes (chargers and the end left out); None if a route
    names a vehicle that is not a unit."""
    label_k = {u.veh.label: k for k, u in enumerate(prob.units)}
    routes = [[] for _ in prob.units]
    customers = set(prob.pool) | {c for u in prob.units if u.veh.customers for c in u.veh.customers}
    for label, seq in res.routes:
        k = label_k.get(label)
        if k is None:
            return None
        routes[k] = [n for n in seq if n in customers]
    return routes


def _reinsert_infeasible(prob: Problem, routes: list[list[int]], deadline: float) -> list[list[int]] | None:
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
