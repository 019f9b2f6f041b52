"""OR-Tools routing with charging stops: the flexible-order / unassigned-delivery search.

Model (integer units: energy in Wh, time in 1e-4 h):
- nodes: each vehicle's start and end (a free dummy end for open routes), every delivery once,
  and `copies` optional duplicates of every charger (a station may be visited several times);
- energy dimension = battery level: transit −⌈α·e(i, j)⌉, slack = energy charged, allowed only
  at charger copies (the recharge pattern); level kept within [b_min, capacity];
- time dimension: transit τ(i, j) + unloading(i); slack = charging time, only at chargers, with
  slack·rate ≥ charged energy, where rate is the curve's first (fastest) segment and the level
  after charging is capped at that segment's end — so inside the model charging is *exact*
  (linear range), never optimistic; capacity = the route's maximum duration;
- cost = driving time (arc cost) + charged energy / mean charging rate (cost on the energy slack);
- guided local search within the time limit (OR-Tools exposes no random seed: the search is
  deterministic up to the time limit).
The found customer orders are then re-charged optimally on the exact curve by the caller
(`etruck_opt.solvers.heuristics.polish_routes`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from ..errors import SolverError
from ..instance import Instance

E_UNIT = 1000.0  # Wh per kWh
T_UNIT = 1e4  # model time units per hour
BIG = 10**13
COST_SCALE = 100  # arc costs are driving time × this, so the charging coefficient is an integer


@dataclass(frozen=True)
class Vehicle:
    label: str
    start: int
    end: int | None
    customers: tuple[int, ...] | None  # None: may serve any pooled delivery
    battery_kwh: float
    min_energy_kwh: float
    initial_kwh: float
    max_duration_h: float | None


@dataclass(frozen=True)
class RoutingResult:
    status: str  # feasible | infeasible | time_limit
    routes: tuple[tuple[str, tuple[int, ...]], ...]  # (vehicle label, network nodes visited in order, excl. start)
    dropped: tuple[int, ...]
    objective_h: float | None
    runtime_s: float
    vehicles: tuple[Vehicle, ...]
    reason: str = ""


def vehicles_of(inst: Instance) -> list[Vehicle]:
    idx = inst.network.index
    out = [Vehicle(t.id, idx[t.start], idx[t.end] if t.end is not None else None,
                   tuple(idx[d] for d in t.deliveries), t.battery_kwh, t.min_energy_kwh,
                   t.initial_energy_kwh, t.max_duration_h) for t in inst.trucks]
    if inst.deliveries_pool:
        fleet = dict(inst.fleet)
        n = fleet.get("max_trucks") or len(inst.deliveries_pool)
        cap = float(fleet.get("battery_kwh", 400.0))
        start = idx[fleet.get("start", inst.trucks[0].start if inst.trucks else inst.network.nodes[0])]
        end = fleet.get("end")
        for k in range(int(n)):
            out.append(Vehicle(f"V{k}", start, idx[end] if end is not None else None, None, cap,
                               float(fleet.get("min_energy_kwh", 0.0)), cap, fleet.get("max_duration_h")))
    return out


def solve_routing(inst: Instance, time_limit_s: float = 10.0, copies: int | None = None,
                  verbose: bool = False) -> RoutingResult:
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError as exc:  # pragma: no cover - dependency is required
        raise SolverError(f"OR-Tools is not installed: {exc}") from None
    t_start = time.perf_counter()
    net = inst.network
    alpha = inst.decision.alpha
    vehicles = vehicles_of(inst)
    if not vehicles:
        return RoutingResult("infeasible", (), (), None, 0.0, (), "no trucks and no fleet to serve the deliveries")
    pool = [net.index[d] for d in inst.deliveries_pool]
    customers = sorted({c for v in vehicles if v.customers for c in v.customers} | set(pool))
    n_cust = len(customers)
    copies = copies or max(2, math.ceil(n_cust / 4))
    chargers = [(net.index[c.node], c) for c in inst.chargers]

    # model nodes: (network node or -1 for a dummy end, kind, payload)
    model: list[tuple[int, str, object]] = []
    starts, ends = [], []
    for v in vehicles:
        starts.append(len(model))
        model.append((v.start, "start", None))
        ends.append(len(model))
        model.append((v.end if v.end is not None else -1, "end", None))
    cust_index = {}
    for c in customers:
        cust_index[c] = len(model)
        model.append((c, "customer", None))
    station_nodes = []
    for node, ch in chargers:
        for _ in range(copies):
            station_nodes.append(len(model))
            model.append((node, "charger", ch))

    tau, en = net.time_rows, net.energy_rows
    unload = {net.index[n]: h for n, h in inst.unloading_h_by_node}

    def service(m: int) -> float:
        node, kind, _ = model[m]
        if kind != "customer":
            return 0.0
        return unload.get(node, inst.unloading_h)

    N = len(model)
    e_mat = [[0] * N for _ in range(N)]
    t_mat = [[0] * N for _ in range(N)]
    d_mat = [[0] * N for _ in range(N)]
    for a in range(N):
        na = model[a][0]
        sa = service(a)
        for b in range(N):
            nb = model[b][0]
            if a == b or na < 0 or nb < 0 or model[b][1] == "start":
                dt, de = 0.0, 0.0
                if na < 0 and a != b:
                    dt = de = 0.0  # leaving a dummy end never happens on a route
            elif na == nb:
                dt, de = 0.0, 0.0
            else:
                dt, de = tau[na][nb], en[na][nb]
                if math.isnan(dt):
                    dt, de = 1e6, 1e9
            d_mat[a][b] = int(round(dt * T_UNIT))
            t_mat[a][b] = int(round((dt + sa) * T_UNIT))
            e_mat[a][b] = -int(math.ceil(alpha * de * E_UNIT - 1e-9)) if de > 0 else -int(math.floor(alpha * de * E_UNIT))

    manager = pywrapcp.RoutingIndexManager(N, len(vehicles), starts, ends)
    routing = pywrapcp.RoutingModel(manager)

    def cb(mat):
        return lambda i, j: mat[manager.IndexToNode(i)][manager.IndexToNode(j)]

    cost_mat = [[COST_SCALE * x for x in row] for row in d_mat]
    drive_cb = routing.RegisterTransitCallback(cb(cost_mat))
    time_cb = routing.RegisterTransitCallback(cb(t_mat))
    energy_cb = routing.RegisterTransitCallback(cb(e_mat))
    routing.SetArcCostEvaluatorOfAllVehicles(drive_cb)

    max_cap = max(int(v.battery_kwh * E_UNIT) for v in vehicles)
    horizon = int(max((v.max_duration_h or inst.decision.max_time_h) for v in vehicles) * T_UNIT)
    routing.AddDimensionWithVehicleCapacity(energy_cb, max_cap, [int(v.battery_kwh * E_UNIT) for v in vehicles],
                                            False, "energy")
    routing.AddDimensionWithVehicleCapacity(time_cb, horizon,
                                            [int((v.max_duration_h or inst.decision.max_time_h) * T_UNIT) for v in vehicles],
                                            True, "time")
    energy, tdim = routing.GetDimensionOrDie("energy"), routing.GetDimensionOrDie("time")
    # charging cost on the charged energy (a cost on the time slack would make OR-Tools' cumul
    # finalizer ignore the energy→time coupling): Wh × coefficient ≈ charging time units.
    rates = [_linear_range(c, max_cap / E_UNIT)[1] for _, c in chargers] or [1.0]
    mean_inv_rate = sum(1.0 / r for r in rates) / len(rates)  # h per kWh
    energy.SetSlackCostCoefficientForAllVehicles(max(1, int(round(COST_SCALE * T_UNIT * mean_inv_rate / E_UNIT))))
    solver = routing.solver()
    bmin = max(int(math.ceil(v.min_energy_kwh * E_UNIT)) for v in vehicles)

    for k, v in enumerate(vehicles):
        s = routing.Start(k)
        energy.CumulVar(s).SetValue(int(v.initial_kwh * E_UNIT))
        energy.CumulVar(routing.End(k)).SetMin(bmin)
    for m in range(N):
        if model[m][1] in ("start", "end"):
            continue
        idx = manager.NodeToIndex(m)
        energy.CumulVar(idx).SetMin(bmin)
        kind = model[m][1]
        if kind == "charger":
            b1, rate = _linear_range(model[m][2], max_cap / E_UNIT)
            e_slack, t_slack = energy.SlackVar(idx), tdim.SlackVar(idx)
            solver.Add(energy.CumulVar(idx) + e_slack <= int(b1 * E_UNIT))
            solver.Add(t_slack * int(round(rate * E_UNIT)) >= e_slack * int(T_UNIT))
            routing.AddDisjunction([idx], 0)
        else:
            energy.SlackVar(idx).SetValue(0)
            tdim.SlackVar(idx).SetValue(0)
            routing.AddDisjunction([idx], BIG)
    # customers pre-assigned to a truck may only be served by that truck
    for c, m in cust_index.items():
        allowed = [k for k, v in enumerate(vehicles) if v.customers is None and c in pool or (v.customers and c in v.customers)]
        if len(allowed) < len(vehicles):  # (SetAllowedVehiclesForIndex's binding is broken in 9.15)
            routing.VehicleVar(manager.NodeToIndex(m)).SetValues([-1, *allowed])

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    params.log_search = verbose
    # The LP/MIP cumul finalizers ignore our slack coupling (they would zero the charging time and
    # reject every route): schedule cumuls by constraint propagation instead.
    params.disable_scheduling_beware_this_may_degrade_performance = True
    sol = routing.SolveWithParameters(params)
    runtime = time.perf_counter() - t_start
    if sol is None:
        return RoutingResult("infeasible", (), tuple(customers), None, runtime, tuple(vehicles),
                             "OR-Tools found no solution within the time limit")
    routes, served = [], set()
    for k, v in enumerate(vehicles):
        idx = routing.Start(k)
        seq = []
        idx = sol.Value(routing.NextVar(idx))
        while not routing.IsEnd(idx):
            m = manager.IndexToNode(idx)
            seq.append(model[m][0])
            if model[m][1] == "customer":
                served.add(model[m][0])
            idx = sol.Value(routing.NextVar(idx))
        if v.end is not None and (not seq or seq[-1] != v.end) and (seq or v.customers):
            seq.append(v.end)
        if v.customers is not None or any(n in cust_index for n in seq):
            routes.append((v.label, tuple(seq)))
    dropped = tuple(c for c in customers if c not in served)
    status = "infeasible" if dropped else "feasible"
    return RoutingResult(status, tuple(routes), dropped, (sol.ObjectiveValue() - BIG * len(dropped)) / (COST_SCALE * T_UNIT), runtime, tuple(vehicles),
                         f"{len(dropped)} deliveries could not be served" if dropped else "")


def _linear_range(ch, cap: float) -> tuple[float, float]:
    """(level up to which, rate kWh/h at which) charging is modelled: exact or conservative."""
    c = ch.curve
    if c.kind == "cccv":
        return 0.8 * cap, 0.6 * c.peak_kw * c.efficiency  # P ≥ 0.6·peak on SoC [0, 0.8]
    if c.kind == "linear":
        return cap, c.power_kw * c.efficiency
    (t0, b0), (t1, b1) = c.breakpoints[0], c.breakpoints[1]
    return b1, (b1 - b0) / (t1 - t0)  # first segment of a concave curve: exact
