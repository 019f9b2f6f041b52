"""Split: the best cut of a giant tour into consecutive routes (Prins' shortest path on the tour),
priced by the exact route cost; a route that turns infeasible ends the extensions from its start
(adding deliveries only adds driving, energy and service)."""
from __future__ import annotations

from typing import Callable, Sequence

from .evaluator import RouteEval

INF = float("inf")


def _arcs(tour: Sequence[int], ev: RouteEval,
          out_of_time: Callable[[], bool] | None) -> list[list[tuple[int, float]]] | None:
    """Per start position i, the (end j, cost of tour[i:j]) of every feasible route (None when
    time ran out)."""
    n = len(tour)
    out: list[list[tuple[int, float]]] = []
    for i in range(n):
        if out_of_time is not None and out_of_time():
            return None
        row = []
        for j in range(i + 1, n + 1):
            c = ev.cost(tour[i:j])
            if c == INF:
                break
            row.append((j, c))
        out.append(row)
    return out


def split(tour: Sequence[int], ev: RouteEval, max_routes: int,
          out_of_time: Callable[[], bool] | None = None) -> list[list[int]] | None:
    """The cheapest cut of `tour` into at most `max_routes` routes; None if none is feasible (or
    `out_of_time()` became true)."""
    n = len(tour)
    if n == 0:
        return []
    arcs = _arcs(tour, ev, out_of_time)
    if arcs is None:
        return None
    # unlimited fleet first: one pass over the DAG
    pot = [INF] * (n + 1)
    pred = [-1] * (n + 1)
    cnt = [0] * (n + 1)
    pot[0] = 0.0
    for i in range(n):
        if pot[i] == INF:
            continue
        for j, c in arcs[i]:
            v = pot[i] + c
            if v < pot[j] - 1e-12:
                pot[j], pred[j], cnt[j] = v, i, cnt[i] + 1
    if pot[n] == INF:
        return None
    if cnt[n] <= max_routes:
        return _cut(tour, pred, n)
    # fleet limit binding: layered shortest path, layer k = exactly k routes
    prev_pot = [INF] * (n + 1)
    prev_pot[0] = 0.0
    preds: list[list[int]] = []
    best, best_k = INF, -1
    for k in range(max_routes):
        cur = [INF] * (n + 1)
        pr = [-1] * (n + 1)
        for i in range(n):
            if prev_pot[i] == INF:
                continue
            for j, c in arcs[i]:
                v = prev_pot[i] + c
                if v < cur[j] - 1e-12:
                    cur[j], pr[j] = v, i
        preds.append(pr)
        prev_pot = cur
        if cur[n] < best - 1e-12:
            best, best_k = cur[n], k
    if best_k < 0:
        return None
    routes, j = [], n
    for pr_k in reversed(preds[:best_k + 1]):
        i = pr_k[j]
        routes.append(list(tour[i:j]))
        j = i
    return routes[::-1]


def _cut(tour: Sequence[int], pred: list[int], n: int) -> list[list[int]]:
    routes, j = [], n
    while j > 0:
        i = pred[j]
        routes.append(list(tour[i:j]))
        j = i
    return routes[::-1]
