"""From a solved model to a plan: the route as actions, made strictly safe, replayed nominally.

The replay follows the simulator's rules (trip = matrix time and energy, charge by the station's
table, FCFS ports held from arrival at a charger until the charge ends or the truck leaves), so a
plan executed with the noise off reproduces its predicted steps.
"""
from __future__ import annotations

import heapq

import numpy as np

from ...plan import Step
from .context import Ctx
from .types import INF, Option, TruckSolution, TruckSpec


def plan_actions(ctx: Ctx, spec: TruckSpec, sol: TruckSolution) -> list[list]:
    """The chosen route as actions: ('drive', node, τ, e, ê, stop_kind_or_None, mask_lb),
    ('charge', charger, target, command_h), ('unload', node, hours)."""
    acts: list[list] = []
    here = spec.stops[0].node
    if sol.start_target is not None and spec.start_charger >= 0 and sol.start_target > spec.b0 + 1e-7:
        acts.append(["charge", spec.start_charger, sol.start_target, None])
    for leg in sol.legs:
        o: Option = leg.option
        if o.null:
            continue
        for j, c in enumerate(o.chargers):
            v = int(ctx.charger_nodes[c])
            acts.append(["drive", v, o.t[j], float(ctx.energy[here, v]), o.e[j], None, 0.0])
            ch = leg.charges[j]
            acts.append(["charge", c, ch.target, ch.command_h])
            here = v
        q = spec.stops[leg.q]
        acts.append(["drive", q.node, o.t[o.m], float(ctx.energy[here, q.node]), o.e[o.m], q.kind, 0.0])
        here = q.node
        if q.kind == "delivery":
            acts.append(["unload", q.node, q.unload])
    # the reachable-charger requirement of each delivery, now that the order is known
    dels = [k for k, a in enumerate(acts) if a[0] == "drive" and a[5] == "delivery"]
    by_node = {s.node: s for s in spec.stops if s.kind == "delivery"}
    for n_k, k in enumerate(dels):
        s = by_node[acts[k][1]]
        last = n_k == len(dels) - 1
        acts[k][6] = s.mask_lb_last if (last and s.mask_lb_last is not None) else s.mask_lb
    return acts


def make_safe(ctx: Ctx, spec: TruckSpec, acts: list, discrete: bool, margin: float = 1e-6) -> str:
    """Make the conservative (α) trajectory strictly safe despite solver tolerances: continuous
    targets are raised to what the following trips need; discrete durations are bumped."""
    cap, bmin = spec.cap, spec.bmin
    if not discrete:
        req = -INF  # requirement at the current point, walking backwards
        for a in reversed(acts):
            if a[0] == "drive":
                r_arr = max(req, bmin + margin + a[6])
                req = r_arr + a[4]
                if r_arr > cap + 1e-9:
                    return f"a trip to {ctx.inst.network.nodes[a[1]]} needs {r_arr:.6g} kWh > capacity"
            elif a[0] == "charge":
                a[2] = min(cap, max(a[2], req))
                req = bmin + margin
        if req > spec.b0 + 1e-9 and not (acts and acts[0][0] == "charge"):
            return f"the first trip needs {req:.6g} kWh, the truck has {spec.b0:.6g}"
        return ""
    durs = ctx.inst.decision.charge_durations_h
    for _ in range(64):
        b = spec.b0
        violated = False
        last_charge = None
        for k, a in enumerate(acts):
            if a[0] == "drive":
                if b - a[4] < bmin + margin + a[6]:
                    violated = True
                    break
                b = min(cap, b - a[4])
            elif a[0] == "charge":
                if a[3]:
                    b = max(b, ctx.curves[a[1]].table(cap).energy_after(b, a[3]))
                last_charge = k
        if not violated:
            return ""
        if last_charge is None:
            return "the plan runs out of energy before its first charge"
        a = acts[last_charge]
        bigger = [d for d in durs if d > (a[3] or 0.0) + 1e-12]
        if not bigger:
            return "the listed charge durations cannot cover a trip"
        a[3] = bigger[0]
    return "could not repair the discrete durations"


def fleet_replay(ctx: Ctx, specs: list[TruckSpec], acts_by_truck: dict[int, list]) -> dict[int, list]:
    """Nominal execution of the plans with the simulator's rules (trip = matrix time and energy,
    charge by the station's table, FCFS ports held from arrival at a charger until the charge
    ends or the truck leaves): per truck the predicted Steps, waits included."""
    names = ctx.inst.network.nodes
    ports = list(ctx.ports)
    in_use = [0] * len(ports)
    queue: list[list[int]] = [[] for _ in ports]
    st: dict[int, dict] = {}
    heap: list = []
    seq = 0
    READY, ARRIVE, CHARGED = 0, 1, 2

    def push(t: float, kind: int, i: int) -> None:
        nonlocal seq
        heapq.heappush(heap, (t, seq, kind, i))
        seq += 1

    for spec in specs:
        i = spec.index
        st[i] = {"b": spec.b0, "k": 0, "port": -1, "wait_since": 0.0, "wait": 0.0, "steps": [], "node": -1}
        if spec.start_charger >= 0:
            st[i]["port"] = spec.start_charger
            in_use[spec.start_charger] += 1
        push(spec.t0, READY, i)
    spec_of = {s.index: s for s in specs}

    def release(k: int, t: float) -> None:
        if queue[k]:
            j = queue[k].pop(0)
            st[j]["port"] = k
            st[j]["wait"] = t - st[j]["wait_since"]
            push(t, READY, j)
        else:
            in_use[k] -= 1

    while heap:
        t, _, kind, i = heapq.heappop(heap)
        s = st[i]
        if kind == CHARGED:
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            push(t, READY, i)
            continue
        if kind == ARRIVE:
            k = ctx.charger_at.get(s["node"], -1)
            if k >= 0:
                if in_use[k] < ports[k] and not queue[k]:
                    in_use[k] += 1
                    s["port"] = k
                else:
                    queue[k].append(i)
                    s["wait_since"] = t
                    continue  # resumes when a port frees
            push(t, READY, i)
            continue
        acts = acts_by_truck.get(i, [])
        if s["k"] >= len(acts):
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            continue
        a = acts[s["k"]]
        s["k"] += 1
        cap = spec_of[i].cap
        if a[0] == "drive":
            if s["port"] >= 0:
                release(s["port"], t)
                s["port"] = -1
            v, tau, e = a[1], a[2], a[3]
            b = min(cap, s["b"] - e)
            s["b"], s["node"] = b, v
            s["steps"].append(Step("drive", names[v], tau, b, t + tau))
            push(t + tau, ARRIVE, i)
        elif a[0] == "unload":
            u = a[2]
            s["steps"].append(Step("unload", names[a[1]], u, s["b"], t + u))
            push(t + u, READY, i)
        else:  # charge
            k = a[1]
            table = ctx.curves[k].table(cap)
            b = s["b"]
            wait, s["wait"] = s["wait"], 0.0
            if a[3] is not None:
                hours = a[3]
            else:
                hours = table.time_to(b, a[2]) if a[2] > b else 0.0
            tgt = a[2] if a[3] is None else None
            if hours <= 1e-9 or b >= cap:
                # kept (0 h) when it has a target: under noise the truck may arrive lower and top up
                if wait > 0 or tgt is not None:
                    s["steps"].append(Step("charge", names[int(ctx.charger_nodes[k])], 0.0, b, t, wait_h=wait,
                                           target_kwh=tgt, command_h=a[3]))
                push(t, READY, i)
                continue
            t0c = table.time_from_empty(b)
            if t0c + hours >= table.full_h:
                dur, b1 = table.full_h - t0c, cap
            else:
                dur, b1 = hours, table.energy_from_time(t0c + hours)
            b1 = max(b, b1)
            s["b"] = b1
            s["steps"].append(Step("charge", names[int(ctx.charger_nodes[k])], dur, b1, t + dur, wait_h=wait,
                                   target_kwh=tgt, command_h=a[3]))
            push(t + dur, CHARGED, i)
    return {i: s["steps"] for i, s in st.items()}


def drop_idle_visit(ctx: Ctx, spec: TruckSpec, acts: list) -> bool:
    """Remove a charger visit whose conservative charge is zero when driving past it directly is
    no slower and no costlier (so the truck never queues for nothing). Returns True if changed."""
    cap = spec.cap
    b = spec.b0
    prev = spec.stops[0].node
    for k, a in enumerate(acts):
        if a[0] == "drive":
            nxt = acts[k + 1] if k + 1 < len(acts) else None
            if nxt is not None and nxt[0] == "charge" and k + 2 < len(acts) and acts[k + 2][0] == "drive":
                b_arr = min(cap, b - a[4])
                if nxt[3] is None and nxt[2] <= b_arr + 1e-9:
                    d2 = acts[k + 2]
                    v = d2[1]
                    ed = float(ctx.energy_alpha[prev, v])
                    td = float(ctx.time[prev, v])
                    if np.isfinite(td) and td <= a[2] + d2[2] + 1e-12 and ed <= a[4] + d2[4] + 1e-12:
                        acts[k:k + 3] = [["drive", v, td, float(ctx.energy[prev, v]), ed, d2[5], d2[6]]]
                        return True
            b = min(cap, b - a[4])
            prev = a[1]
        elif a[0] == "charge":
            b = max(b, a[2]) if a[3] is None else ctx.curves[a[1]].table(cap).energy_after(b, a[3])
    return False


def late_in(ctx: Ctx, steps: dict, kept: list[TruckSpec]) -> dict[int, tuple[float, str]]:
    """The trucks of `kept` whose replayed finish passes their limit: truck → (hours late, reason)."""
    out = {}
    for s in kept:
        finish = steps[s.index][-1].time_h if steps[s.index] else s.t0
        limit, name = min((s.horizon, "max_time_h"), (s.max_finish if s.max_finish is not None else INF,
                                                     "max_duration_h"))
        if finish > limit + 1e-6:
            why = (f"truck {ctx.inst.trucks[s.index].id}: queues at its stations push its finish to "
                   f"{finish:.4g} h, past {name} = {limit:g} (stations still over capacity when the port "
                   "loop ended)")
            out[s.index] = (finish - limit, why)
    return out


def route_actions(ctx: Ctx, spec: TruckSpec, sol: TruckSolution, discrete: bool) -> tuple[list, str]:
    """The plan's actions of one truck's route: `plan_actions`, made strictly safe (`make_safe`),
    without idle charger visits (`drop_idle_visit`); ([], why) when it cannot be made safe."""
    if spec.empty:
        return [], ""
    acts = plan_actions(ctx, spec, sol)
    why = make_safe(ctx, spec, acts, discrete)
    if why:
        return [], why
    while drop_idle_visit(ctx, spec, acts):
        pass
    return acts, ""
