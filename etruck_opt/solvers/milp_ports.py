"""Fleet port capacity helpers for `milp_common.solve_milp` (the loop itself is described at the
end of the milp_common docstring): which stations are over capacity, the intervals in which the
other trucks' visits hold every port, and the repair strategies — prioritised re-planning of the
whole fleet, one-truck repairs around the others, widening a truck's options, and the
improvement pass that spends the time left.
"""
from __future__ import annotations

import time

from .milp_common import PORT_SEP, Ctx, Model, Settings, TruckSpec


def station_conflicts(ctx: Ctx, sols: dict[int, dict], tol: float = 1e-6) -> list[tuple[int, set[int]]]:
    """(charger, trucks involved) for every station where, at the start of some visit, more
    trucks hold a port than it has. A visit [S, E) holds a port from S to E; one of length ≤ tol
    (no charge) still needs a free port at S (the simulator would queue it)."""
    by_c: dict[int, list] = {}
    for s in sols.values():
        for c, S, E, slot in s["visits"]:
            by_c.setdefault(c, []).append((S, E, slot[0]))
    out = []
    for c, ivs in by_c.items():
        P = ctx.ports[c]
        if len({t for *_, t in ivs}) <= P:
            continue
        bad: set[int] = set()
        for Sv, Ev, tv in ivs:
            holders = {tv} | {tu for Su, Eu, tu in ivs if tu != tv and Su - tol <= Sv < Eu - tol}
            if len(holders) > P:
                bad |= holders
        if bad:
            out.append((c, bad))
    return out


def slot_chargers(ctx: Ctx, spec: TruckSpec, K: int) -> dict[tuple[int, int, int], set[int]]:
    """For every charging slot of a truck, the chargers its options may use there."""
    out: dict[tuple[int, int, int], set[int]] = {}
    for p, arcs in spec.arcs.items():
        for _, opts in arcs:
            for o in opts:
                for j, c in enumerate(o.chargers):
                    s = K - o.m + j + 1
                    out.setdefault((spec.index, p, s), set()).add(c)
    return out


def blocked_intervals(ctx: Ctx, sols: dict[int, dict], truck: int, tol: float = 1e-9) -> dict[int, list]:
    """Per charger, the time intervals in which the other trucks' planned visits hold every port
    (a visit without charge counts as PORT_SEP long)."""
    by_c: dict[int, list] = {}
    for t, s in sols.items():
        if t == truck:
            continue
        for c, S, E, _ in s["visits"]:  # passing without charging holds a port for an instant
            by_c.setdefault(c, []).append((S, max(E, S + PORT_SEP)))
    out: dict[int, list] = {}
    for c, ivs in by_c.items():
        P = ctx.ports[c]
        if len(ivs) < P:
            continue
        ev = sorted([(S, 1) for S, _ in ivs] + [(E, -1) for _, E in ivs], key=lambda r: (r[0], r[1]))
        cnt, start, blocks = 0, None, []
        for tm, d in ev:
            cnt += d
            if cnt >= P and start is None:
                start = tm
            elif cnt < P and start is not None:
                if tm > start + tol:
                    blocks.append((start, tm))
                start = None
        if blocks:
            out[c] = blocks
    return out


def _prioritised(ctx: Ctx, by_index: dict, sols: dict, settings: Settings, deadline: float,
                 repaired: set) -> int:
    """Re-plan every charging truck in the order of its first planned charge, around the visits of
    the trucks already re-planned (no queue; else wait behind trucks already there). Returns the
    number of trucks re-planned."""
    order = sorted((min(S for _, S, _, _ in s["visits"]), t) for t, s in sols.items() if s["visits"])
    fixed: dict[int, dict] = {t: s for t, s in sols.items() if not s["visits"]}
    n = 0
    for _, t in order:
        if time.perf_counter() >= deadline:
            fixed[t] = sols[t]
            continue
        spec = _widen(ctx, by_index[t], None) or by_index[t]
        by_index[t] = spec
        blocked = blocked_intervals(ctx, fixed, t)
        if blocked:
            for wait_ok in (False, True):
                model = Model(ctx, [_with_blocked(spec, blocked, wait_ok)], [], settings)
                r = model.solve(max(0.5, min(deadline - time.perf_counter(), 0.05 * settings.time_limit + 1.0)))
                if r["status"] in ("optimal", "feasible"):
                    sols[t] = model.extract()[0]
                    repaired.add(t)
                    n += 1
                    break
        fixed[t] = sols[t]
    return n


IMPROVE_RESERVE = 0.03  # share of the time limit kept free at the end of the improvement pass


def _improve(ctx: Ctx, by_index: dict, sols: dict, comp_res: dict, repaired: set, settings: Settings,
             deadline: float) -> int:
    """With time left after a queue-free repair: re-plan each repaired truck (largest excess over
    its own independent bound first) around every other truck's visits (FCFS waits allowed) and
    keep the new plan when it finishes earlier; the fleet stays queue-free (each plan respects
    all the others). Returns the number of trucks improved."""
    def excess(t: int) -> float:
        b = comp_res.get(t, {}).get("bound")
        return sols[t]["finish"] - (b if b is not None else sols[t]["finish"])

    n = 0
    for t in sorted(repaired, key=lambda t_: -excess(t_)):
        left = deadline - time.perf_counter()
        if left <= 0.5:
            break
        if excess(t) <= 1e-6:
            continue
        spec = _with_blocked(by_index[t], blocked_intervals(ctx, sols, t), True)
        model = Model(ctx, [spec], [], settings)
        r = model.solve(min(left, 0.05 * settings.time_limit + 1.0))
        if r["status"] in ("optimal", "feasible"):
            new = model.extract()[0]
            if new["finish"] < sols[t]["finish"] - 1e-6:
                old, sols[t] = sols[t], new
                if station_conflicts(ctx, sols):  # not expected: keep the old plan
                    sols[t] = old
                else:
                    n += 1
    return n


REPAIR_CAP = 8  # one-truck repairs of one station before the fleet is re-planned in order (then given up)
ALTERNATIVES = 3  # dominated single-charger detours offered to trucks that meet a full station


def _widen(ctx: Ctx, spec: TruckSpec, mode: str | None) -> TruckSpec | None:
    from .milp_flexible import flexible_spec
    from .milp_sequential import sequential_spec

    if spec.start_charger >= 0 or spec.t0 > 0:
        return None
    order = "flexible" if spec.flexible else "sequential"
    build = flexible_spec if order == "flexible" else sequential_spec
    sp2, _ = build(ctx, spec.index, alternatives=ALTERNATIVES)
    return sp2


def _with_blocked(spec: TruckSpec, blocked: dict, wait_ok: bool) -> TruckSpec:
    from dataclasses import replace

    return replace(spec, blocked=blocked, wait_ok=wait_ok)
