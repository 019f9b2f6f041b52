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
from .milp_sequential import mask_requirement, truck_state

NULL = Option((), (0.0,), (0.0,), null=True)


def flexible_spec(ctx: Ctx, i: int, *, node: int | None = None, b0: float | None = None, t0: float = 0.0,
                  remaining: list[int] | None = None, start_charger: int = -1,
                  alternatives: int = 0) -> tuple[TruckSpec | None, str]:
    inst, st = ctx.inst, ctx.settings
    names = inst.network.nodes
    truck, s, dels, end, cap, bmin, b0, require = truck_state(ctx, i, node, b0, remaining)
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


HINT_SHARE = 0.15  # share of the time limit (at most HINT_MAX_S) the OR-Tools order search gets
HINT_MAX_S = 4.0


def order_hints(ctx: Ctx, specs: list[TruckSpec], seconds: float) -> dict[int, list[tuple[int, int]]]:
    """Visiting orders from the OR-Tools planner (method "ortools") as MIP-start arcs per truck
    (truck index → [(p, q), …]); empty when it fails or its routes do not fit the specs. Measured
    on California 1T20S seed 0: 4 s of OR-Tools give 54.97 h, the nearest-neighbour + 2-opt order
    71.49 h (the MILP's incumbent after 30 s: 57.93 h without these hints)."""
    from . import solve_instance

    inst = ctx.inst
    try:
        plan = solve_instance(inst, "ortools", time_limit=max(0.5, seconds))
    except Exception:  # noqa: BLE001 - a missing or failing heuristic only loses the hint
        return {}
    if not plan.routes:
        return {}
    idx = inst.network.index
    tid = {t.id: i for i, t in enumerate(inst.trucks)}
    by_index = {s.index: s for s in specs}
    out: dict[int, list[tuple[int, int]]] = {}
    for r in plan.routes:
        spec = by_index.get(tid.get(r.truck, -1))
        if spec is None or not spec.flexible or spec.empty:
            continue
        pos = {st.node: p for p, st in enumerate(spec.stops) if st.kind == "delivery"}
        order = [pos.get(idx[s.node]) for s in r.steps if s.kind == "unload"]
        if None in order or sorted(order) != sorted(pos.values()):
            continue
        arcs = list(zip([0] + order, order + [spec.terminal]))
        if all(any(q == b for q, _ in spec.arcs.get(a, ())) for a, b in arcs):
            out[spec.index] = arcs
    return out
