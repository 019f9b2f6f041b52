"""Delivery orders: nearest neighbour by travel time, first-improvement 2-opt and or-opt.

Tours are lists of node indices of the deliveries only; `start` and `end` (None = open tour)
frame them. Costs use the (asymmetric) travel-time matrix, so 2-opt re-evaluates reversed
segments in full rather than by the symmetric delta formula.
"""
from __future__ import annotations

from typing import Sequence

Matrix = Sequence[Sequence[float]]


def tour_cost(m: Matrix, start: int, tour: Sequence[int], end: int | None) -> float:
    cost, u = 0.0, start
    for v in tour:
        cost += m[u][v]
        u = v
    if end is not None and tour:
        cost += m[u][end]
    elif end is not None:
        cost += m[start][end] if start != end else 0.0
    return cost


def nearest_neighbour(m: Matrix, start: int, stops: Sequence[int]) -> list[int]:
    left = list(stops)
    tour, u = [], start
    while left:
        v = min(left, key=lambda x: (m[u][x], x))
        left.remove(v)
        tour.append(v)
        u = v
    return tour


def two_opt(m: Matrix, start: int, tour: list[int], end: int | None, max_passes: int = 50) -> list[int]:
    """First-improvement 2-opt (segment reversal), at most `max_passes` sweeps."""
    best = list(tour)
    best_cost = tour_cost(m, start, best, end)
    for _ in range(max_passes):
        improved = False
        n = len(best)
        for i in range(n - 1):
            for j in range(i + 1, n):
                cand = best[:i] + best[i:j + 1][::-1] + best[j + 1:]
                c = tour_cost(m, start, cand, end)
                if c < best_cost - 1e-12:
                    best, best_cost, improved = cand, c, True
                    break
            if improved:
                break
        if not improved:
            break
    return best


def or_opt(m: Matrix, start: int, tour: list[int], end: int | None, max_passes: int = 50) -> list[int]:
    """Move segments of 1–3 stops to another position while that shortens the tour."""
    best = list(tour)
    best_cost = tour_cost(m, start, best, end)
    for _ in range(max_passes):
        improved = False
        n = len(best)
        for length in (1, 2, 3):
            for i in range(n - length + 1):
                seg = best[i:i + length]
                rest = best[:i] + best[i + length:]
                for k in range(len(rest) + 1):
                    if k == i:
                        continue
                    cand = rest[:k] + seg + rest[k:]
                    c = tour_cost(m, start, cand, end)
                    if c < best_cost - 1e-12:
                        best, best_cost, improved = cand, c, True
                        break
                if improved:
                    break
            if improved:
                break
        if not improved:
            break
    return best


def nn_2opt(m: Matrix, start: int, stops: Sequence[int], end: int | None) -> list[int]:
    """The paper's 1T20S order: nearest neighbour, then first-improvement 2-opt (≤ 50 passes)."""
    return two_opt(m, start, nearest_neighbour(m, start, stops), end)
