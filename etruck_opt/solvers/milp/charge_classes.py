"""One flexible truck solved by its number of charges, with the segment model (`segments`).

First an incumbent from a visiting order in the arc model; then one segment model per class of
routes — exactly m charges for m = k_min … m_inc (the incumbent's), and at least m_inc + 1 (the
tail, split into exactly m and at least m + 1 while its relaxed extra charges undercut the
incumbent) — each with the incumbent as cutoff. A better route is re-solved in the arc model with
its order fixed, so the plan is always the arc model's. The bound is the least of the classes'
bounds. With at least SETPART_MIN_S seconds, trucks with more than SETPART_MIN_DELIVERIES
deliveries first get the set-partitioning bound (`setpart`), which floors the classes' bounds.
"""
from __future__ import annotations

import math
from typing import Any

from ..core.deadline import Deadline
from ..core.result import SolveResult
from .budget import CHAIN_S, DFJ_SEG_SHARE, INC_SHARE, SEG_ORDER_S, SETPART_MIN_S, SETPART_SHARE
from .context import Ctx
from .segments import SegmentModel, seg_cuts
from .setpart import setpart_bound
from .types import Leg, Settings, TruckSpec

MAX_SEG_J = 6  # tail classes are split (one more explicit charge) up to this many charges
SETPART_MIN_DELIVERIES = 8  # trucks with more deliveries get it (the smaller are proven fast without)


def warm_start(seg: SegmentModel, legs: tuple[Leg, ...], seconds: float) -> bool:
    """Load into `seg` a complete solution for the arc model's route `legs`: its arcs, boundaries
    and chargers fixed, the rest (levels, curve pieces) solved, then unfixed — a MIP start HiGHS
    accepts. False when the route does not fit (more than J charges) or no solution is found."""
    J = seg.J
    pick: set[tuple[int, str, Any, Any]] = set()
    at: list[int] = []  # the charger of each boundary
    r = 0
    for leg in legs:
        p, q, chs = leg.p, leg.q, list(leg.option.chargers)
        src = "s" if p == 0 else "d"
        dst = "e" if q == seg.spec.terminal else "d"
        if not chs:
            pick.add((r, src + dst, p, q))
            continue
        if r + len(chs) > J:
            return False
        pick.add((r, src + "c", p, chs[0]))
        r += 1
        for k, k2 in zip(chs, chs[1:]):
            pick.add((r, "cc", k, k2))
            r += 1
        pick.add((r, "c" + dst, chs[-1], q))
        at += chs
    route = [(x, (rr, kd, a, b) in pick and not d[3]) for rr in range(J + 1) for kd, a, b, x, d in seg.arcs[rr]]
    if sum(on for _, on in route) != len(pick) or r != J:
        return False
    route += [(seg.u[j], True) for j in range(1, J + 1)]
    route += [(x, at[j - 1] == k) for (j, k), x in seg.w.items()]
    fixed = [x for x, _ in route if not x.fixed]
    for x, on in route:
        if not x.fixed:
            x.fix(1 if on else 0)
    try:
        res = seg.run(max(0.1, seconds), warm=False)
    finally:
        for x in fixed:
            x.unfix()
    return res.objective is not None


def saved_values(model) -> list[tuple[Any, Any]]:
    """The current values of all variables of `model` (to restore a route without re-solving)."""
    return [(v, v.value) for v in list(model.m.v.values()) + list(model.m.y.values())]


def restore_values(saved: list[tuple[Any, Any]]) -> None:
    """Put back the values `saved_values` recorded."""
    for v, val in saved:
        v.set_value(val, skip_validation=True)


def solve_segments(ctx: Ctx, spec: TruckSpec, settings: Settings, time_left: float, hints: dict | None,
                   k_min: int, arc) -> SolveResult:
    """One flexible truck, by its number of charges m: an incumbent in the arc model `arc` from the
    hint order (m_inc charges), then one segment model per class — exactly m charges for
    m = k_min … m_inc, and at least m_inc + 1 (the tail) — each with the incumbent as cutoff,
    warm-started when the incumbent is in it; a better route is re-solved in the arc model with
    its order fixed. A tail class whose bound stays below the incumbent is split into exactly m
    and at least m + 1 (its relaxed extra charges are what undercut). The bound is the least of
    the classes' bounds (a class with no route below the cutoff is bounded by it). `arc` holds
    the best route on return (for `extract`)."""
    budget = Deadline(time_left)
    r_inc = arc.solve_order(hints, max(0.1, min(INC_SHARE * time_left, budget.left())))
    if r_inc.has_solution:
        best_obj = r_inc.objective
        legs = arc.extract()[0].legs
        best_arcs = [(leg.p, leg.q) for leg in legs]
        m_inc = sum(leg.option.m for leg in legs)
        saved = saved_values(arc)
    else:  # the order is not feasible: the classes search without a cutoff
        best_obj, legs, best_arcs, m_inc, saved = math.inf, (), None, k_min, None
    dels = sorted(p for p, s in enumerate(spec.stops) if s.kind == "delivery")
    info: list = []
    # the set-partitioning bound first (given SETPART_MIN_S), returning if it proves the gap
    sp_bound = None
    if best_obj < math.inf and len(dels) > SETPART_MIN_DELIVERIES and time_left >= SETPART_MIN_S:
        def structure(allowed: dict[int, set]) -> tuple[float | None, float | None]:
            """The arc model held to a chain's arcs: its bound, and its route's objective if better."""
            nonlocal best_obj, best_arcs, saved
            cutoff = best_obj
            r2 = arc.solve_restricted(lambda i, p, q, o: (q, o.chargers) in allowed.get(p, ()),
                                      max(0.05, min(CHAIN_S, budget.left())), cutoff=cutoff + 1e-6)
            if r2.objective is not None and r2.objective < best_obj - 1e-9:
                best_obj, saved = r2.objective, saved_values(arc)
                best_arcs = arc.extract()[0].arcs()
                return r2.bound, best_obj
            if saved is not None:
                restore_values(saved)
            if r2.status == "infeasible":
                return cutoff, None
            return r2.bound, None

        spr = setpart_bound(ctx, spec, best_obj, SETPART_SHARE * time_left, settings.mip_gap, structure)
        sp_bound = spr.bound
        info.append(("setpart", spr.info))
        if sp_bound is not None and best_obj - sp_bound <= settings.mip_gap * max(1e-9, abs(best_obj)) + 1e-9:
            return SolveResult("optimal", best_obj, min(best_obj, sp_bound),
                               time_left - max(0.0, budget.left()), "setpart", tuple(info))
    queue = [(m, False) for m in range(k_min, m_inc + 1)] + [(max(1, k_min, m_inc + 1), True)]
    got: dict[tuple[int, bool], float | None] = {}
    split: dict[int, float] = {}  # tail m split into exact m + tail m + 1: its own bound, as a floor
    while queue:
        m, tail = queue.pop(0)
        share = max(0.0, budget.left() - SEG_ORDER_S) / (len(queue) + 1)
        if share < 0.2:
            got[(m, tail)] = None
            info.append((m, tail, "skipped", None, None))
            continue
        cls_budget = Deadline(share)
        seg = SegmentModel(ctx, spec, m, settings, k_min=m, tail=tail)
        lp = seg_cuts(seg, DFJ_SEG_SHARE * share).lp
        warm = bool(legs) and not tail and m == m_inc and warm_start(seg, legs, min(2.0, 0.2 * share))
        cutoff = best_obj + 1e-6 if best_obj < math.inf else None
        r = seg.run(max(0.1, cls_budget.left()), warm=warm, cutoff=cutoff)
        if r.status == "infeasible":
            b = best_obj
        else:
            bs = [v for v in (r.bound, lp) if v is not None]
            b = max(bs) if bs else None
            if b is not None and cutoff is not None:  # HiGHS prunes at the cutoff: no more is proven
                b = min(b, best_obj)
        got[(m, tail)] = b
        info.append((m, tail, r.status, r.objective, b))
        order = seg.order() if r.objective is not None else []
        arcs = list(zip([0] + order, order + [spec.terminal]))
        if r.objective is not None and r.objective < best_obj - 1e-7 and arcs != best_arcs and \
                sorted(order) == dels:
            r2 = arc.solve_order({spec.index: arcs}, max(0.05, min(SEG_ORDER_S, budget.left())))
            if r2.has_solution and r2.objective < best_obj - 1e-9:
                best_obj, best_arcs = r2.objective, arcs
                saved = saved_values(arc)
            elif saved is not None:  # the arc model must hold the best route's values for `extract`
                restore_values(saved)
        # a tail whose relaxed detours undercut the incumbent: one more explicit charge
        if tail and b is not None and b < best_obj * (1 - settings.mip_gap) and m < MAX_SEG_J and \
                budget.left() > 2 * SEG_ORDER_S:
            split[m] = b
            queue += [(m, False), (m + 1, True)]

    def tail_bound(m: int) -> float | None:
        if m not in split:
            return got.get((m, True))
        parts = [got.get((m, False)), tail_bound(m + 1)]
        return split[m] if None in parts else max(split[m], min(parts))

    m_tail = max(1, k_min, m_inc + 1)
    bounds = [got.get((m, False)) for m in range(k_min, m_inc + 1)] + [tail_bound(m_tail)]
    bound = min(b for b in bounds) if bounds and all(b is not None for b in bounds) else None
    if best_arcs is None:  # no route: infeasible when every class is, else the arc model's own search
        if bound == math.inf:
            return SolveResult("infeasible", None, None, time_left - max(0.0, budget.left()),
                               "segments", tuple(info))
        return arc.solve(max(0.05, budget.left()), hints=None)
    if sp_bound is not None:
        bound = sp_bound if bound is None else max(bound, sp_bound)
    bound = None if bound is None else min(best_obj, bound)
    gap_ok = bound is not None and best_obj - bound <= settings.mip_gap * max(1e-9, abs(best_obj)) + 1e-9
    return SolveResult("optimal" if gap_ok else "feasible", best_obj, bound,
                       time_left - max(0.0, budget.left()), "segments", tuple(info))
