"""Sweep construction of the pooled deliveries: several sweep starts (by angle around the depot,
else nearest neighbour), each filling one vehicle after another with DP-checked insertions."""
from __future__ import annotations

import math
import time

from . import tsp
from .problem import Problem
from .route_cost import INF


def _sweep_orders(prob: Problem, n_starts: int) -> list[list[int]]:
    """The pooled deliveries by angle around the depot (or NN order), rotated to `n_starts`
    starts, each also reversed."""
    inst = prob.inst
    pool = prob.pool
    if not pool:
        return []
    k0 = prob.pool_units[0]
    depot = prob.units[k0].veh.start
    coords = inst.network.coordinates
    if coords is not None:
        x0, y0 = coords[depot]
        ang = {c: math.atan2(coords[c][1] - y0, coords[c][0] - x0) for c in pool}
        base = sorted(pool, key=lambda c: (ang[c], c))
    else:
        base = tsp.nearest_neighbour(prob.tau, depot, pool)
    n = len(base)
    offs = sorted({int(round(i * n / max(1, n_starts))) % n for i in range(max(1, n_starts))})
    out = []
    for o in offs:
        r = base[o:] + base[:o]
        out.append(r)
        out.append(r[::-1])
    return out


def construct_routes(prob: Problem, n_starts: int = 8,
                     deadline: float = INF) -> tuple[list[list[int]] | None, float, list[int]]:
    """Sweep construction of the pool (trucks keep their initial orders): (routes, cost, unservable)."""
    base = prob.initial_truck_routes()
    pool_units = prob.pool_units
    if not prob.pool:
        return base, prob.total(base), []
    unservable = [c for c in prob.pool if prob.units[pool_units[0]].cost([c]) == INF]
    if unservable:
        return None, INF, unservable
    best, best_cost = None, INF
    for order in _sweep_orders(prob, n_starts):
        if best is not None and time.perf_counter() > deadline:
            break
        routes = [list(r) for r in base]
        free = list(pool_units)
        k = free.pop(0)
        u = prob.units[k]
        cur: list[int] = []
        ok = True
        for c in order:
            # insertion positions by driving-time increase, DP-checked in that order (first 4)
            pos = sorted(range(len(cur) + 1), key=lambda p: u.lb(cur[:p] + [c] + cur[p:]))
            placed = False
            for p in pos[:4]:
                nr = cur[:p] + [c] + cur[p:]
                v = u.cost(nr)
                if v < INF:
                    cur, placed = nr, True
                    break
            if not placed:
                routes[k] = cur
                if not free:
                    ok = False
                    break
                k = free.pop(0)
                u = prob.units[k]
                cur = [c]
        if not ok:
            continue
        routes[k] = cur
        total = prob.total(routes)
        if total < best_cost:
            best, best_cost = routes, total
    return best, best_cost, []
