"""`hgs_orders`: delivery orders per unit by the sweep construction then the hybrid genetic search,
without the exact charging — the hgs counterpart of `heuristics.orders.ortools_orders`, with the same
`OrderSearch` outcome, so that a planner (``hgs``, the pool MILP's start) may take either."""
from __future__ import annotations

import time
from typing import Any

from ....instance import Instance
from ...core.deadline import Deadline
from ..construct import construct_routes
from ..orders import OrderSearch, charging_reserve_s
from ..problem import Problem
from .params import HGSParams
from .solver import HGS

CONSTRUCT_SHARE = 0.25  # of the time limit, at most, for the sweep construction (room for all its starts at scale)


def hgs_orders(inst: Instance, *, time_limit: float, seed: int = 0, mode: str | None = None,
               max_chargers_per_leg: int = 2, n_starts: int = 8, params: HGSParams | None = None,
               verbose: bool = False) -> OrderSearch:
    """Orders for every unit: the construction (a quarter of the time at most: cut shorter, it would
    start short runs elsewhere than long ones), then the search until
    `time_limit` less `charging_reserve_s`, kept for the exact charging. "infeasible" only when the
    construction proves a delivery unservable; no routes in the time is "time_limit"."""
    del verbose  # the search prints nothing; kept for the signature `ortools_orders` has
    t0 = time.perf_counter()
    tl = float(time_limit)
    prob = Problem(inst, mode, K=max_chargers_per_leg)
    routes, c0, bad = construct_routes(prob, n_starts, deadline=t0 + CONSTRUCT_SHARE * tl)
    if bad:
        return OrderSearch(prob, None, "infeasible", prob.unservable_reason(bad), {}, t0)
    reserve = charging_reserve_s(prob, routes or [[0]] * 3, tl)
    search = HGS(prob, params or HGSParams(), int(seed))
    res = search.solve(Deadline(0.0, end=t0 + tl - reserve), routes)
    info: dict[str, Any] = {"construct_h": c0, "search_h": res.cost, "hgs_iterations": res.iterations,
                            "hgs_restarts": res.restarts, "dp_evaluations": res.dp_runs}
    if res.routes is None:  # nothing found in the time: that proves nothing about the instance
        return OrderSearch(prob, None, "time_limit", "the construction and the search found no routes "
                           "serving every delivery in the time limit", info, t0, search)
    why = prob.truck_failure(res.routes)
    if why:  # the exact charging (MILP) plans that truck or says why not, one truck at a time
        info["dp_infeasible"] = why
    return OrderSearch(prob, res.routes, "feasible", "", info, t0, search)
