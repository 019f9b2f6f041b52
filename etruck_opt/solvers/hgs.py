"""The ``hgs`` planner: the sweep construction, the hybrid genetic search on the exact route cost
(`heuristics.hgs`), then the exact charging of the best routes by the sequential MILP
(`planners.exact_charging`), as `plan_ortools` does after its order layer.

Pool instances: the search assigns and orders the pooled deliveries. Trucks with their own
deliveries keep them, reordered by the exact cost when flexible, in their given order when
sequential. Extra options: ``max_iterations`` (stop after that many offspring; with a time limit
that is not reached, a seed then fixes the plan) and ``granular`` (neighbours per delivery).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any

from ..errors import SolverError
from ..instance import Instance
from ..plan import Plan
from .core.deadline import Deadline
from .heuristics.construct import construct_routes
from .heuristics.hgs import HGS, HGSParams
from .heuristics.orders import charging_reserve_s
from .heuristics.problem import Problem
from .planners import check_options, exact_charging, make_plan

HGS_OPTIONS = ("max_iterations", "granular")


def _params(extra: dict) -> HGSParams:
    """The search parameters from the planner's extra options (checked)."""
    p = HGSParams()
    it = extra.get("max_iterations")
    if it is not None and (not isinstance(it, int) or it < 0):
        raise SolverError(f"must be an integer ≥ 0 (got {it!r})", "max_iterations", "planner")
    g = extra.get("granular", p.granular)
    if not isinstance(g, int) or g < 1:
        raise SolverError(f"must be an integer ≥ 1 (got {g!r})", "granular", "planner")
    return dataclasses.replace(p, max_iterations=it, granular=g)


def plan_hgs(inst: Instance, **kw: Any) -> Plan:
    """Hybrid genetic search on the label DP's route cost from the sweep construction, then the
    exact charging of the best routes (sequential MILP, or the DP's plan where that is better)."""
    extra = {k: kw.pop(k) for k in HGS_OPTIONS if k in kw}
    kw = check_options(kw)
    params = _params(extra)
    t0 = time.perf_counter()
    tl = float(kw.get("time_limit", 60.0))
    seed = int(kw.get("seed", 0))
    prob = Problem(inst, kw.get("mode"), K=kw.get("max_chargers_per_leg", 2))
    routes, c0, bad = construct_routes(prob, kw.get("n_starts", 8), deadline=t0 + 0.1 * tl)
    if bad:
        return make_plan("hgs", inst, "infeasible", [], t0, prob.unservable_reason(bad))
    reserve = charging_reserve_s(prob, routes or [[0]] * 3, tl)
    res = HGS(prob, params, seed).solve(Deadline(0.0, end=t0 + tl - reserve), routes)
    info: dict[str, Any] = {"construct_h": c0, "search_h": res.cost, "hgs_iterations": res.iterations,
                            "hgs_restarts": res.restarts, "dp_evaluations": res.dp_runs}
    if res.routes is None:
        # no feasible solution found in the time: that proves nothing about the instance
        return make_plan("hgs", inst, "time_limit", [], t0,
                         "the construction and the search found no routes serving every delivery in the time limit",
                         info)
    # a truck the label DP cannot charge is left to the MILP, which plans it or says why not (partial)
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, prob, res.routes, left, kw, "hgs", t0, info)
