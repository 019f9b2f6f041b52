"""Flexible MILP: each truck serves its deliveries in any order, then returns to its end node
(the paper's 1T20S returns to the depot); without an end node the route stops after the last
delivery (a virtual sink with free arcs).

Arc-based: a binary per (arc, option), in/out degree 1 at every delivery, subtours eliminated
by MTZ-style time propagation (A_q ≥ departure_p + travel + charging − M(1 − y_pq), travel
times > 0) plus DFJ subtour cuts (static small sets, and those violated by the LP relaxation,
separated before the MIP: `milp_cuts`). The charging slots are indexed by the arc's
origin (every stop has exactly one outgoing arc), so the curve model costs the same as in the
sequential model per stop. See `milp_common`.
"""
from __future__ import annotations

from .milp_common import Ctx, Option, Stop, TruckSpec
from .milp_sequential import mask_requirement

NULL = Option((), (0.0,), (0.0,), null=True)


def flexible_spec(ctx: Ctx, i: int, *, node: int | None = None, b0: float | None = None, t0: float = 0.0,
                  remaining: list[int] | None = None, start_charger: int = -1,
                  alternatives: int = 0) -> tuple[TruckSpec | None, str]:
    inst = ctx.inst
    truck = inst.trucks[i]
    idx = inst.network.index
    names = inst.network.nodes
    st = ctx.settings
    s = idx[truck.start] if node is None else node
    dels = [idx[d] for d in truck.deliveries] if remaining is None else list(remaining)
    end = idx[truck.end] if truck.end is not None else None
    cap, bmin = truck.battery_kwh, truck.min_energy_kwh
    b0 = truck.initial_energy_kwh if b0 is None else b0
    require = st.respect_mask and inst.decision.require_reachable_charger
    stops = [Stop(s, "start")]
    for d in dels:
        lb_any, lb_last = 0.0, None
        if require:
            lb_last = mask_requirement(ctx, d, end) if end is not None else 0.0
            lb_any = max(0.0, ctx.alpha * float(ctx.mce[d])) if len(dels) > 1 else lb_last
            lb_any = lb_any if lb_any < float("inf") else 0.0
            lb_last = lb_last if lb_last < float("inf") else 0.0
        stops.append(Stop(d, "delivery", ctx.unload[d], lb_any, lb_last if len(dels) > 1 else None))
    if end is not None and not (not dels and end == s):
        stops.append(Stop(end, "end"))
    elif dels:
        stops.append(Stop(-1, "sink"))
    spec = TruckSpec(index=i, stops=stops, arcs={}, terminal=len(stops) - 1, flexible=True, cap=cap, bmin=bmin,
                     b0=b0, t0=t0, max_finish=truck.max_duration_h, horizon=inst.decision.max_time_h,
                     start_charger=start_charger)
    if len(stops) == 1:
        spec.empty = True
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
            return None, f"truck {truck.id}: no stop can be reached from {names[stops[p].node]} with at most {st.K} charger stop(s)"
        spec.arcs[p] = a
    for q in dpos:
        if not any(qq == q for arcs in spec.arcs.values() for qq, _ in arcs):
            return None, f"truck {truck.id}: delivery {names[stops[q].node]} cannot be reached with at most {st.K} charger stop(s)"
    return spec, ""
