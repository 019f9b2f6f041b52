"""One truck's model data (`TruckSpec`): its stops, and the charger options of every arc it may drive.

Sequential trucks serve their deliveries in the listed order (the paper's eTFRP): one arc per leg.
Flexible trucks serve them in any order, then return to their end node (without one, the route
stops after the last delivery: a virtual sink with free arcs). Both can start from a realised
state (node, energy, clock, deliveries left) when re-planning.
"""
from __future__ import annotations

import math

from .context import Ctx
from .cuts import min_charges_tour
from .types import INF, Option, Stop, TruckSpec

NULL = Option((), (0.0,), (0.0,), null=True)  # the arc into the virtual sink: no trip


def mask_requirement(ctx: Ctx, v: int, end: int | None) -> float:
    """Extra energy on arrival at delivery v so that the simulator still offers it: a charger must
    stay reachable (α·e to the nearest charger), or, when it is the last one, the end."""
    a = ctx.alpha
    lb = a * float(ctx.to_charger_kwh[v])
    if end is not None:
        lb = min(lb, 0.0 if end == v else a * float(ctx.energy[v, end]))
    return max(0.0, lb) if lb < float("inf") else float("inf")


def truck_state(ctx: Ctx, i: int, node: int | None, b0: float | None, remaining: list[int] | None) -> tuple:
    """Truck i's planning state: (truck, start node, deliveries left, end node or None, capacity,
    b_min, initial energy, whether the simulator's reachable-charger rule applies) — from the
    instance, or from a realised state (node, b0, remaining) when re-planning."""
    truck = ctx.inst.trucks[i]
    idx = ctx.inst.network.index
    s = idx[truck.start] if node is None else node
    dels = [idx[d] for d in truck.deliveries] if remaining is None else list(remaining)
    end = idx[truck.end] if truck.end is not None else None
    b0 = truck.initial_energy_kwh if b0 is None else b0
    require = ctx.settings.respect_mask and ctx.inst.decision.require_reachable_charger
    return truck, s, dels, end, truck.battery_kwh, truck.min_energy_kwh, b0, require


def _new_spec(ctx: Ctx, i: int, stops: list[Stop], flexible: bool, b0: float, t0: float,
              start_charger: int) -> TruckSpec:
    """Truck i's model data with its stops and no arcs yet (empty when it has nothing to do)."""
    truck = ctx.inst.trucks[i]
    return TruckSpec(index=i, stops=stops, arcs={}, terminal=len(stops) - 1, flexible=flexible,
                     cap=truck.battery_kwh, bmin=truck.min_energy_kwh, b0=b0, t0=t0,
                     max_finish=truck.max_duration_h, horizon=ctx.inst.decision.max_time_h,
                     start_charger=start_charger, empty=len(stops) == 1)


def sequential_spec(ctx: Ctx, i: int, *, node: int | None = None, b0: float | None = None, t0: float = 0.0,
                    remaining: list[int] | None = None, start_charger: int = -1,
                    alternatives: int = 0) -> tuple[TruckSpec | None, str]:
    """The model data of truck i in sequential order (optionally from a realised state)."""
    inst, st = ctx.inst, ctx.settings
    truck, s, dels, end, cap, bmin, b0, require = truck_state(ctx, i, node, b0, remaining)
    stops = [Stop(s, "start")]
    for j, d in enumerate(dels):
        last = j == len(dels) - 1
        lb = 0.0
        if require and (not last or end is not None):
            if last:
                lb = mask_requirement(ctx, d, end)
            else:
                lb = max(0.0, ctx.alpha * float(ctx.to_charger_kwh[d]))
        stops.append(Stop(d, "delivery", ctx.unload[d], lb if lb < float("inf") else 0.0))
    if end is not None and end != stops[-1].node:
        stops.append(Stop(end, "end"))
    spec = _new_spec(ctx, i, stops, False, b0, t0, start_charger)
    if spec.empty:
        return spec, ""
    names = inst.network.nodes
    for p in range(len(stops) - 1):
        u, v = stops[p].node, stops[p + 1].node
        opts = ctx.options(u, v, cap, bmin, st.K, alternatives)
        if not opts:
            return None, (f"truck {truck.id}: leg {names[u]} → {names[v]} cannot be driven with at most "
                          f"{st.K} charger stop(s) (α = {ctx.alpha:g}, battery {cap:g} kWh, min {bmin:g} kWh)")
        spec.arcs[p] = [(p + 1, opts)]
    return spec, ""


def flexible_spec(ctx: Ctx, i: int, *, node: int | None = None, b0: float | None = None, t0: float = 0.0,
                  remaining: list[int] | None = None, start_charger: int = -1,
                  alternatives: int = 0) -> tuple[TruckSpec | None, str]:
    """The model data of truck i in free order (optionally from a realised state), or a reason."""
    inst, st = ctx.inst, ctx.settings
    names = inst.network.nodes
    truck, s, dels, end, cap, bmin, b0, require = truck_state(ctx, i, node, b0, remaining)
    stops = [Stop(s, "start")]
    for d in dels:
        lb_any, lb_last = 0.0, None
        if require:
            lb_last = mask_requirement(ctx, d, end) if end is not None else 0.0
            lb_any = max(0.0, ctx.alpha * float(ctx.to_charger_kwh[d])) if len(dels) > 1 else lb_last
            lb_any = lb_any if lb_any < float("inf") else 0.0
            lb_last = lb_last if lb_last < float("inf") else 0.0
        stops.append(Stop(d, "delivery", ctx.unload[d], lb_any, lb_last if len(dels) > 1 else None))
    if end is not None and not (not dels and end == s):
        stops.append(Stop(end, "end"))
    elif dels:
        stops.append(Stop(-1, "sink"))
    spec = _new_spec(ctx, i, stops, True, b0, t0, start_charger)
    if spec.empty:
        return spec, ""
    term = len(stops) - 1
    dpos = list(range(1, 1 + len(dels)))
    cache: dict[tuple[int, int], list[Option]] = {}

    def opts(u: int, v: int) -> list[Option]:
        if (u, v) not in cache:
            cache[(u, v)] = ctx.options(u, v, cap, bmin, st.K, alternatives)
        return cache[(u, v)]

    def arcs_from(p: int) -> list[tuple[int, list[Option]]]:
        u = stops[p].node
        out = []
        targets = [q for q in dpos if q != p] if dels else []
        for q in targets:
            o = opts(u, stops[q].node)
            if o:
                out.append((q, o))
        if p != 0 or not dels:
            if stops[term].kind == "sink":
                out.append((term, [NULL]))
            else:
                o = opts(u, stops[term].node)
                if o:
                    out.append((term, o))
        return out

    for p in [0] + dpos:
        a = arcs_from(p)
        if not a:
            return None, (f"truck {truck.id}: no stop can be reached from {names[stops[p].node]} "
                          f"with at most {st.K} charger stop(s)")
        spec.arcs[p] = a
    for q in dpos:
        if not any(qq == q for arcs in spec.arcs.values() for qq, _ in arcs):
            return None, (f"truck {truck.id}: delivery {names[stops[q].node]} cannot be reached "
                          f"with at most {st.K} charger stop(s)")
    return spec, ""


def min_charges(spec: TruckSpec) -> int:
    """A lower bound on the number of charger stops of any route of the truck."""
    into: dict[int, float] = {}
    for arcs in spec.arcs.values():
        for q, opts in arcs:
            for o in opts:
                into[q] = min(into.get(q, INF), sum(o.e_nom))
    if spec.flexible:
        need = sum(into.values())
    else:
        need = sum(into.values())
    usable = spec.b0 - spec.bmin
    if spec.start_charger >= 0:
        usable = spec.cap - spec.bmin
    per = spec.cap - spec.bmin
    if need <= usable or per <= 0:
        return 0
    return int(math.ceil((need - usable) / per - 1e-9))


def n_deliveries(spec: TruckSpec) -> int:
    """The number of deliveries of the truck."""
    return sum(1 for s in spec.stops if s.kind == "delivery")


def tour_k_min(spec: TruckSpec, time_cap: float = 2.0) -> int:
    """The minimum-energy-tour bound on the truck's charger stops (`cuts.min_charges_tour`, at most
    `time_cap` seconds the first time), cached."""
    if spec.k_min_tour is None:
        spec.k_min_tour = min_charges_tour(spec, time_cap)
    return spec.k_min_tour


def n_options(spec: TruckSpec) -> int:
    """The number of (arc, option) pairs of the truck's model."""
    return sum(len(o) for arcs in spec.arcs.values() for _, o in arcs)
