"""From unit routes (delivery orders) to plans and instances: the DP's charging replayed as plan
steps, the instance with one sequential truck per route, and a plan's routes back as trucks."""
from __future__ import annotations

import dataclasses
from typing import Sequence

from ...errors import SolverError
from ...instance import Instance, Truck
from ...plan import Plan, Step, TruckRoute
from .problem import Problem
from .route_cost import INF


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
            raise SolverError(f"route {r.truck!r} names no truck of the instance and the instance has no pool",
                              "routes", "plan")
        cap = float(fleet.get("battery_kwh", 400.0))
        start = fleet.get("start", inst.trucks[0].start if inst.trucks else inst.network.nodes[0])
        if start not in idx:
            raise SolverError(f"{start!r} is not a network node", "fleet.start", "instance")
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
                          f"{', '.join(missing[:5])}" + (f" ({plan.reason})" if plan.reason else ""), "routes", "plan")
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


def dp_truck_routes(prob: Problem, routes: list[list[int]]) -> tuple[list[TruckRoute] | None, str]:
    """The routes charged by the label DP as plan routes (empty pool routes left out); None and the
    first infeasible route's name if the DP has no plan for one."""
    out = []
    for k, (u, r) in enumerate(zip(prob.units, routes)):
        if u.pool and not r:
            continue
        steps = dp_steps(prob, k, r)
        if steps is None:
            return None, f"route of {u.veh.label}"
        out.append(TruckRoute(u.veh.label, tuple(steps)))
    return out, ""
