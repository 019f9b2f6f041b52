"""The best visiting order of a subset of pooled deliveries, by the label DP's route cost.

Up to MAX_EXACT deliveries every order is tried, least `Unit.lb` first, until that bound reaches
the best cost found (exact for the DP's cost as far as `lb` is a lower bound); larger subsets get
nearest neighbour + 2-opt / or-opt on travel time, then 2-opt / or-opt on the DP's cost.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

from ...heuristics import tsp
from ...heuristics.problem import Problem
from ...heuristics.route_cost import INF
from ...heuristics.search import Search

MAX_EXACT = 8  # subsets up to this size are ordered by enumeration


@dataclass(frozen=True)
class Order:
    """A subset's best order found: its DP cost (driving + charging hours, inf if none is feasible),
    the order (node indices) and whether every order was tried."""

    cost: float
    seq: tuple[int, ...]
    exhaustive: bool


def best_order(prob: Problem, k: int, subset: list[int], deadline: float = INF) -> Order:
    """The least-cost order of `subset` for unit k of `prob` (its exact unit: the K asked for)."""
    unit = prob.exact_units[k]
    if len(subset) <= MAX_EXACT:
        scored = sorted((unit.lb(p), p) for p in itertools.permutations(subset))
        best, best_seq = INF, tuple(subset)
        for lb, p in scored:
            if lb >= best - 1e-12:
                break
            c = unit.cost(p)
            if c < best:
                best, best_seq = c, p
            if time.perf_counter() > deadline:
                return Order(best, tuple(best_seq), False)
        return Order(best, tuple(best_seq), True)
    v = unit.veh
    seq = tsp.or_opt(prob.tau, v.start, tsp.nn_2opt(prob.tau, v.start, subset, v.end), v.end)
    seq, _ = Search(prob, deadline).improve_route(k, seq, prob.units[k].cost(seq))
    return Order(unit.cost(seq), tuple(seq), False)
