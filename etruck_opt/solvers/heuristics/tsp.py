"""Delivery orders: nearest neighbour by travel time, first-improvement 2-opt and or-opt.

Tours are lists of node indices of the deliveries only; `start` and `end` (None = open tour)
frame them. Costs use the (asymmetric) travel-time matrix, so 2-opt re-evaluates reversed
segments in full rather than by the symmetric delta formula.
"""
from __future__ import annotations

from typing import Callable, Iterator, Sequence

Matrix = Sequence[Sequence[float]]


def tour_cost(m: Matrix, start: int, tour: Sequence[int], end: int | None) -> float:
    """Travel cost of start → tour → end (end None: the tour stays open)."""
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
    """The stops in nearest-neighbour order from `start` (ties: the lower index)."""
    left = list(stops)
    tour, u = [], start
    while left:
        v = min(left, key=lambda x: (m[u][x], x))
        left.remove(v)
        tour.append(v)
        u = v
    return tour


def _first_improvement(m: Matrix, start: int, tour: list[int], end: int | None,
                       neighbours: Callable[[list[int]], Iterator[list[int]]], max_passes: int) -> list[int]:
    """Take the first neighbour that shortens the tour, restart; stop after a pass without one."""
    best = list(tour)
    best_cost = tour_cost(m, start, best, end)
    for _ in range(max_passes):
        for cand in neighbours(best):
            c = tour_cost(m, start, cand, end)
            if c < best_cost - 1e-12:
                best, best_cost = cand, c
                break
        else:
            break
    return best


def _reversals(t: list[int]) -> Iterator[list[int]]:
    for i in range(len(t) - 1):
        for j in range(i + 1, len(t)):
            yield t[:i] + t[i:j + 1][::-1] + t[j + 1:]


def _segment_moves(t: list[int]) -> Iterator[list[int]]:
    for length in (1, 2, 3):
        for i in range(len(t) - length + 1):
            seg, rest = t[i:i + length], t[:i] + t[i + length:]
            for k in range(len(rest) + 1):
                if k != i:
                    yield rest[:k] + seg + rest[k:]


def two_opt(m: Matrix, start: int, tour: list[int], end: int | None, max_passes: int = 50) -> list[int]:
    """First-improvement 2-opt (segment reversal), at most `max_passes` sweeps."""
    return _first_improvement(m, start, tour, end, _reversals, max_passes)


def or_opt(m: Matrix, start: int, tour: list[int], end: int | None, max_passes: int = 50) -> list[int]:
    """Move segments of 1–3 stops to another position while that shortens the tour."""
    return _first_improvement(m, start, tour, end, _segment_moves, max_passes)


def nn_2opt(m: Matrix, start: int, stops: Sequence[int], end: int | None) -> list[int]:
    """The paper's 1T20S order: nearest neighbour, then first-improvement 2-opt (≤ 50 passes)."""
    return two_opt(m, start, nearest_neighbour(m, start, stops), end)


def short_tour(m: Matrix, start: int, stops: Sequence[int], end: int | None) -> list[int]:
    """A short order of `stops` from `start` to `end`: nearest neighbour, 2-opt, or-opt, 2-opt (on 40
    1T20S instances as short as the flexible MILP's delivery order, in about 4 ms)."""
    tour = nn_2opt(m, start, stops, end)
    return two_opt(m, start, or_opt(m, start, tour, end), end)
