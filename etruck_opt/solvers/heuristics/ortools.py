"""OR-Tools routing with charging stops: the flexible-order / unassigned-delivery search.

Model (integer units: energy in Wh, time in 1e-4 h). Every quantity is a *fixed transit* of a
dimension — there are no slack variables — so OR-Tools' local-search filters check energy and
route duration exactly for the model, and no cumul finalizer has to guess charging amounts:

- nodes: each vehicle's start and end (a free dummy end for open routes), every delivery once
  (a disjunction with a prohibitive drop penalty), and optional *charge copies* of the chargers;
- a charge copy (charger k, amount X, ceiling C) means "charge X kWh at k, finishing at or below
  level C": its energy transit out is +X − α·e(k, j), the battery on arrival there is bounded by
  C − X, and its charging time is the largest time the curve needs for X kWh anywhere below C,
  max_{a ≤ C−X} T(a + X) − T(a) (exact on the fast linear range, conservative elsewhere);
  ceilings are the curve's breakpoint levels (CCCV: 80 % and full; linear: full), amounts a grid
  per ceiling; several copies of the same (charger, amount) let stations be revisited, and two
  copies of one station back to back add up (0 travel);
- energy dimension = battery level on arrival, within [b_min + margin, capacity], gains (negative
  energies) conservatively counted as 0, the start at the initial level;
- time dimension = driving + unloading + the copies' charging times, capacity = the route's maximum
  duration (+ `duration_tol_h`; tol 0 makes every route the model accepts feasible for the exact
  charging of its order, as the proxy over-estimates charging time);
- cost = driving + the copies' charging times; guided local search within the time limit.
OR-Tools has no random seed for the routing search; `seed` varies the first-solution strategy.

Alone, the search often fails to insert the charge copies a route needs (insertion heuristics see
only their cost) and drops deliveries; started from a solution (`initial`: e.g. the construction
with the label DP's charging, each charge getting a dedicated copy of exactly its amount) it keeps
every delivery and improves the orders under the proxy.
The found customer orders are re-charged optimally on the exact curve by the order layer
(`etruck_opt.solvers.heuristics.orders`). The `ortools` package is imported only when solving.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ...errors import SolverError
from ...instance import Instance
from .vehicles import Vehicle, vehicles_of

E_UNIT = 1000.0  # model energy units per kWh
T_UNIT = 1e4  # model time units per hour
DROP_PENALTY = 10**12
MARGIN_KWH = 1e-3  # model arrival energies stay this much above b_min


@dataclass(frozen=True)
class RoutingResult:
    """What `solve_routing` found: per vehicle the network nodes visited, the dropped deliveries,
    the model's objective (driving + proxy charging hours) and the run's facts."""

    status: str  # feasible | infeasible
    routes: tuple[tuple[str, tuple[int, ...]], ...]  # (vehicle label, network nodes visited in order, excl. start)
    dropped: tuple[int, ...]
    objective_h: float | None  # the model's cost: driving + proxy charging hours
    runtime_s: float
    vehicles: tuple[Vehicle, ...]
    reason: str = ""
    n_model_nodes: int = 0
    started_from_initial: bool = False


# ---------------------------------------------------------------------------- charge copies

def curve_ceilings(curve, cap: float) -> list[float]:
    """Levels at which the charging rate drops (the ceilings of the copies), ascending, last = cap."""
    if curve.kind == "piecewise_linear":
        lv = sorted({min(cap, b) for _, b in curve.breakpoints if b > 0})
    elif curve.kind == "cccv":
        lv = [0.8 * cap, cap]
    else:
        lv = [cap]
    if not lv or lv[-1] < cap - 1e-9:
        lv.append(cap)
    return lv


def charge_copies(curve, cap: float, n_low: int = 8, n_high: int = 4) -> list[tuple[float, float, float]]:
    """(amount kWh, ceiling kWh, conservative hours) of the copies of one charger: on the lowest
    ceiling C amounts C·k/n_low; on each higher ceiling C' (previous ceiling P) top-ups to C' from
    the levels P·j/n_high and (P + C')/2."""
    ceil = curve_ceilings(curve, cap)
    out = []
    low = ceil[0]
    cands = [(low * k / n_low, low) for k in range(1, n_low + 1)]
    for p, c in zip(ceil, ceil[1:]):
        froms = {p * j / n_high for j in range(n_high + 1)} | {0.5 * (p + c)}
        cands += [(c - f, c) for f in sorted(froms)]
    for x, c in cands:
        if x <= 1e-9:
            continue
        out.append((x, c, _conservative_hours(curve, cap, x, c)))
    return out


# ---------------------------------------------------------------------------- the model

def solve_routing(inst: Instance, time_limit_s: float = 10.0, *, mode: str | None = None, repeats: int | None = None,
                  n_low: int | None = None, n_high: int | None = None, duration_tol_h: float = 0.0,
                  first_solution: str | None = None, seed: int = 0, verbose: bool = False,
                  initial: list[tuple[str, list[tuple[int, float | None]]]] | None = None) -> RoutingResult:
    """Route the instance's trucks (each over its own deliveries; a sequential one's order kept) and the pool
    vehicles (over the pooled deliveries) with charge copies, optionally from a start solution `initial`."""
    # `initial`: per vehicle label its visits in order, (network node, None) for a delivery and (charger node,
    # level to charge to in kWh) for a charge; charge copies are picked to reach those levels. If the model
    # rejects it, the search starts from its own first solution. A sequential truck's order comes from `mode`
    # or the truck; its charging is chosen by the model.
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError as exc:  # pragma: no cover - dependency is required
        raise SolverError(f"OR-Tools is not installed: {exc}", "dependencies", "ortools") from None
    t_start = time.perf_counter()
    net = inst.network
    alpha = inst.decision.alpha
    vehicles = vehicles_of(inst, mode)
    if not vehicles:
        return RoutingResult("infeasible", (), (), None, 0.0, (), "no trucks and no fleet to serve the deliveries")
    pool = [net.index[d] for d in inst.deliveries_pool]
    customers = sorted({c for v in vehicles if v.customers for c in v.customers} | set(pool))
    chargers = [(net.index[c.node], c) for c in inst.chargers]
    S = len(chargers)
    if repeats is None:
        repeats = 2 if S <= 6 else 1
    if n_low is None:
        n_low = 8 if S <= 6 else 5
    if n_high is None:
        n_high = 4 if S <= 6 else 2
    cap_all = max(v.battery_kwh for v in vehicles)
    seeded = _initial_copies(inst, vehicles, initial, chargers) if initial else None

    # model nodes: (network node or -1 for a dummy end, kind, charge kWh, charge h, ceiling kWh)
    model: list[tuple[int, str, float, float, float]] = []
    starts, ends = [], []
    for v in vehicles:
        starts.append(len(model))
        model.append((v.start, "start", 0.0, 0.0, 0.0))
        ends.append(len(model))
        model.append((v.end if v.end is not None else -1, "end", 0.0, 0.0, 0.0))
    cust_index = {}
    for c in customers:
        cust_index[c] = len(model)
        model.append((c, "customer", 0.0, 0.0, 0.0))
    for node, ch in chargers:
        copies = charge_copies(ch.curve, cap_all, n_low, n_high)
        for _ in range(repeats):
            for x, c, h in copies:
                model.append((node, "charger", x, h, c))
    seed_index = len(model)
    if seeded is not None:
        for node, x, c, h in seeded[0]:
            model.append((node, "charger", x, h, c))
    N = len(model)
    nodes = np.array([m[0] for m in model])
    kinds = [m[1] for m in model]
    is_dummy = nodes < 0
    safe = np.where(is_dummy, 0, nodes)
    tau = net.time_h[np.ix_(safe, safe)].astype(float)
    en = net.energy_kwh[np.ix_(safe, safe)].astype(float)
    missing = np.isnan(tau) | np.isnan(en)
    tau = np.where(missing, 0.0, tau)
    en = np.where(missing, 0.0, en)
    same = nodes[:, None] == nodes[None, :]
    tau[same] = 0.0
    en[same] = 0.0
    tau[is_dummy, :] = 0.0
    tau[:, is_dummy] = 0.0
    en[is_dummy, :] = 0.0
    en[:, is_dummy] = 0.0
    missing &= ~is_dummy[:, None] & ~is_dummy[None, :] & ~same
    u_by = dict(inst.unloading_h_by_node)
    service = np.array([u_by.get(net.nodes[m[0]], inst.unloading_h) if m[1] == "customer" else 0.0 for m in model])
    charge_h = np.array([m[3] for m in model])
    charge_kwh = np.array([m[2] for m in model])
    d_int = np.round((tau + charge_h[:, None]) * T_UNIT).astype(np.int64)
    t_int = np.round((tau + service[:, None] + charge_h[:, None]) * T_UNIT).astype(np.int64)
    use = np.maximum(0.0, alpha * en)
    e_int = (np.floor(charge_kwh[:, None] * E_UNIT) - np.ceil(use * E_UNIT - 1e-9)).astype(np.int64)
    big_e = int(10 * cap_all * E_UNIT)
    e_int[missing] = -big_e
    d_int[missing] = int(1e6 * T_UNIT)
    # no arcs into a start, none out of an end
    d_list, t_list, e_list = d_int.tolist(), t_int.tolist(), e_int.tolist()

    manager = pywrapcp.RoutingIndexManager(N, len(vehicles), starts, ends)
    routing = pywrapcp.RoutingModel(manager)
    i2n = [manager.IndexToNode(i) for i in range(routing.Size() + len(vehicles))]

    def cb(mat):
        return lambda i, j: mat[i2n[i]][i2n[j]]

    cost_cb = routing.RegisterTransitCallback(cb(d_list))
    time_cb = routing.RegisterTransitCallback(cb(t_list))
    energy_cb = routing.RegisterTransitCallback(cb(e_list))
    routing.SetArcCostEvaluatorOfAllVehicles(cost_cb)
    caps = [int(math.floor(v.battery_kwh * E_UNIT)) for v in vehicles]
    routing.AddDimensionWithVehicleCapacity(energy_cb, 0, caps, False, "energy")
    dur = [int(round(((v.max_duration_h if v.max_duration_h is not None else inst.decision.max_time_h)
                      + max(0.0, duration_tol_h)) * T_UNIT)) for v in vehicles]
    routing.AddDimensionWithVehicleCapacity(time_cb, 0, dur, True, "time")
    energy = routing.GetDimensionOrDie("energy")
    bmin = [int(math.ceil((v.min_energy_kwh + MARGIN_KWH) * E_UNIT)) for v in vehicles]
    for k, v in enumerate(vehicles):
        energy.CumulVar(routing.Start(k)).SetValue(min(caps[k], int(math.floor(v.initial_kwh * E_UNIT))))
        energy.CumulVar(routing.End(k)).SetMin(bmin[k])
    lo = min(bmin)
    require = inst.decision.require_reachable_charger
    cn = np.array([c for c, _ in chargers], dtype=int)
    for m in range(N):
        if kinds[m] in ("start", "end"):
            continue
        idx = manager.NodeToIndex(m)
        if kinds[m] == "charger":
            energy.CumulVar(idx).SetRange(lo, max(lo, int(math.floor((model[m][4] - model[m][2]) * E_UNIT))))
            routing.AddDisjunction([idx], 0)
        else:
            need = lo
            if require and len(cn):
                row = net.energy_kwh[model[m][0], cn]
                row = row[(cn != model[m][0]) & ~np.isnan(row)]
                if len(row):
                    need += int(math.ceil(alpha * max(0.0, float(row.min())) * E_UNIT))
            energy.CumulVar(idx).SetMin(min(need, max(caps)))
            routing.AddDisjunction([idx], DROP_PENALTY)
    # deliveries of a truck may only be served by that truck; sequential trucks keep their order
    for c, m in cust_index.items():
        allowed = [k for k, v in enumerate(vehicles)
                   if (v.customers is None and c in pool) or (v.customers and c in v.customers)]
        if len(allowed) < len(vehicles):  # (SetAllowedVehiclesForIndex's binding is broken in 9.15)
            routing.VehicleVar(manager.NodeToIndex(m)).SetValues([-1, *allowed])
    solver = routing.solver()
    tdim = routing.GetDimensionOrDie("time")
    for k, v in enumerate(vehicles):
        order = mode or (inst.trucks[v.truck].order if v.truck >= 0 else "flexible")
        if v.customers and order == "sequential":
            seq = [manager.NodeToIndex(cust_index[c]) for c in v.customers]
            for a, b in zip(seq, seq[1:]):
                solver.Add(tdim.CumulVar(a) < tdim.CumulVar(b))

    params = pywrapcp.DefaultRoutingSearchParameters()
    fs = routing_enums_pb2.FirstSolutionStrategy
    strategies = [fs.PATH_CHEAPEST_ARC, fs.PARALLEL_CHEAPEST_INSERTION, fs.SAVINGS, fs.LOCAL_CHEAPEST_ARC]
    if first_solution is not None:
        params.first_solution_strategy = getattr(fs, first_solution.upper())
    else:
        params.first_solution_strategy = strategies[int(seed) % len(strategies)]
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    from ortools.util import optional_boolean_pb2

    params.local_search_operators.use_extended_swap_active = optional_boolean_pb2.BOOL_TRUE
    params.local_search_operators.use_relocate_and_make_active = optional_boolean_pb2.BOOL_TRUE
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    params.log_search = verbose
    sol = None
    started = False
    if seeded is not None:
        if all(t != "c" or n in cust_index for visits in seeded[1].values() for t, n in visits):
            start_routes = [[cust_index[n] if t == "c" else seed_index + n for t, n in seeded[1].get(k, [])]
                            for k in range(len(vehicles))]
            routing.CloseModelWithParameters(params)
            assignment = routing.ReadAssignmentFromRoutes(
                [[manager.NodeToIndex(m) for m in r] for r in start_routes], True)
            if assignment is not None:
                started = True
                sol = routing.SolveFromAssignmentWithParameters(assignment, params)
    if not started:
        sol = routing.SolveWithParameters(params)
    runtime = time.perf_counter() - t_start
    if sol is None:
        return RoutingResult("infeasible", (), tuple(customers), None, runtime, tuple(vehicles),
                             "OR-Tools found no solution within the time limit", N)
    routes, served = [], set()
    for k, v in enumerate(vehicles):
        seq = []
        idx = sol.Value(routing.NextVar(routing.Start(k)))
        while not routing.IsEnd(idx):
            m = manager.IndexToNode(idx)
            if not seq or seq[-1] != model[m][0]:
                seq.append(model[m][0])
            if kinds[m] == "customer":
                served.add(model[m][0])
            idx = sol.Value(routing.NextVar(idx))
        if v.end is not None and (seq or v.customers) and (not seq or seq[-1] != v.end):
            seq.append(v.end)
        if v.customers is not None or any(n in cust_index for n in seq):
            routes.append((v.label, tuple(seq)))
    dropped = tuple(c for c in customers if c not in served)
    obj = (sol.ObjectiveValue() - DROP_PENALTY * len(dropped)) / T_UNIT
    status = "infeasible" if dropped else "feasible"
    names = net.nodes
    reason = (f"{len(dropped)} deliveries could not be served: {', '.join(names[c] for c in dropped[:5])}"
              + ("…" if len(dropped) > 5 else "")) if dropped else ""
    return RoutingResult(status, tuple(routes), dropped, obj, runtime, tuple(vehicles), reason, N,
                         started_from_initial=started)


def _conservative_hours(curve, cap: float, x: float, c: float) -> float:
    """max_{a ≤ c − x} T(a + x) − T(a): the longest the curve needs for x kWh below level c."""
    table = curve.table(cap)
    a = np.linspace(0.0, max(0.0, c - x), 41)
    t0 = np.array([table.time_from_empty(v) for v in a])
    t1 = np.array([table.time_from_empty(v + x) for v in a])
    return float((t1 - t0).max()) * (1.0 + 1e-6)


def _initial_copies(inst: Instance, vehicles: list[Vehicle], initial, chargers) -> tuple[list, dict] | None:
    """Replay a start solution in model units; one dedicated charge copy per charge (exactly the
    amount it needs to reach its level from the model's arrival level). Returns the copies
    [(node, kWh, ceiling, hours)] and per vehicle index its visits [("c", node) | ("x", copy #)]."""
    net = inst.network
    alpha = inst.decision.alpha
    label_k = {v.label: k for k, v in enumerate(vehicles)}
    curve_of = {node: ch.curve for node, ch in chargers}
    copies, plan = [], {}
    for label, visits in initial:
        k = label_k.get(label)
        if k is None:
            return None
        v = vehicles[k]
        cap = int(math.floor(v.battery_kwh * E_UNIT))
        level = min(cap, int(math.floor(v.initial_kwh * E_UNIT)))
        prev = v.start
        out = []
        for node, target in visits:
            e = net.energy_kwh[prev, node] if node != prev else 0.0
            if math.isnan(e):
                return None
            level -= int(math.ceil(max(0.0, alpha * e) * E_UNIT - 1e-9))
            prev = node
            if target is None:
                out.append(("c", node))
                continue
            if node not in curve_of:
                return None
            need = min(cap, int(math.ceil(target * E_UNIT)) + 10)
            if need <= level:
                continue  # the model's energies need no charge here
            # (half-unit offsets so that the model's floors give exactly need − level and level)
            x, c = (need - level + 0.5) / E_UNIT, (need + 0.9) / E_UNIT
            copies.append((node, x, c, _conservative_hours(curve_of[node], v.battery_kwh, x, c)))
            out.append(("x", len(copies) - 1))
            level = need
        plan[k] = out
    return copies, plan
