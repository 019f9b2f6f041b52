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
from .heuristics.hgs import HGSParams, hgs_orders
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
    tl = float(kw.get("time_limit", 60.0))
    found = hgs_orders(inst, time_limit=tl, seed=int(kw.get("seed", 0)), mode=kw.get("mode"),
                       max_chargers_per_leg=kw.get("max_chargers_per_leg", 2), n_starts=kw.get("n_starts", 8),
                       params=params)
    t0 = found.t0
    if not found.ok:
        return make_plan("hgs", inst, found.status, [], t0, found.reason, found.info)
    # a truck the label DP cannot charge is left to the MILP, which plans it or says why not (partial)
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, found.prob, found.routes, left, kw, "hgs", t0, dict(found.info))
