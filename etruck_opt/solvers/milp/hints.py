"""MIP-start visiting orders for flexible trucks, from the heuristics' OR-Tools order search."""
from __future__ import annotations

from ..heuristics import ortools_orders
from .budget import HINT_MIN_S
from .context import Ctx
from .types import TruckSpec


def order_hints(ctx: Ctx, specs: list[TruckSpec], seconds: float) -> dict[int, list[tuple[int, int]]]:
    """Visiting orders from the OR-Tools order search as MIP-start arcs per truck (truck index →
    [(p, q), …]); empty when the search fails or its orders do not fit the specs."""
    if seconds < HINT_MIN_S:
        return {}
    try:
        found = ortools_orders(ctx.inst, time_limit=seconds)
    except Exception:  # noqa: BLE001 - a failing heuristic only loses the hint
        return {}
    if not found.ok:
        return {}
    by_index = {s.index: s for s in specs}
    out: dict[int, list[tuple[int, int]]] = {}
    for unit, route in zip(found.prob.units, found.routes):
        spec = by_index.get(unit.veh.truck) if unit.veh.truck >= 0 else None
        if spec is None or not spec.flexible or spec.empty:
            continue
        pos = {st.node: p for p, st in enumerate(spec.stops) if st.kind == "delivery"}
        order = [pos.get(node) for node in route]
        if None in order or sorted(order) != sorted(pos.values()):
            continue
        arcs = list(zip([0] + order, order + [spec.terminal]))
        if all(any(q == b for q, _ in spec.arcs.get(a, ())) for a, b in arcs):
            out[spec.index] = arcs
    return out
