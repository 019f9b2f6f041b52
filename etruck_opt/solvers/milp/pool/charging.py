"""The exact charging of fixed routes of pool vehicles: the sequential MILP on the routed instance
(`heuristics.routes.routed_instance`), the label DP's plan (`dp_truck_routes`) where the MILP has
none or a worse one and the stations' ports suffice for it.

The sequential MILP (`milp.driver.solve_milp`) is passed in as `solve`: the driver dispatches pool
instances here, so importing it would make an import cycle."""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable

from ....plan import Plan, TruckRoute
from ...heuristics.problem import Problem
from ...heuristics.routes import dp_truck_routes, routed_instance
from ..types import Settings


@dataclass
class Charged:
    """Routes with their charging as plan routes (None when neither way found a plan), their
    predicted total hours, which way charged them and why nothing was found."""

    routes: tuple[TruckRoute, ...] | None
    total: float
    how: str = ""
    reason: str = ""


def _ports_ok(inst, routes: list[TruckRoute]) -> bool:
    """Every station has a port for each route that charges there (no queue possible)."""
    ports = {c.node: c.ports for c in inst.chargers}
    users: dict[str, int] = {}
    for r in routes:
        for node in {s.node for s in r.steps if s.kind == "charge"}:
            users[node] = users.get(node, 0) + 1
    return all(k <= ports.get(node, 0) for node, k in users.items())


Solve = Callable[..., Any]  # solve_milp(inst, settings, mode=...) -> Plan


def charge_routes(prob: Problem, routes: list[list[int]], settings: Settings, time_limit: float,
                  solve: Solve) -> Charged:
    """The routes (per unit of `prob`, node indices in order) charged exactly; see the module docstring."""
    inst = prob.inst
    derived = routed_instance(inst, prob, routes)
    best = Charged(None, float("inf"), reason="no route")
    if derived.trucks:
        sub = dataclasses.replace(settings, time_limit=max(0.5, float(time_limit)))
        t0 = time.perf_counter()
        plan = solve(derived, sub, mode="sequential")
        if plan.status in ("optimal", "feasible") and plan.routes:
            best = Charged(plan.routes, plan.predicted_totals()["total_time_h"], "milp")
        else:
            best.reason = f"sequential MILP: {plan.status} ({plan.reason}) after {time.perf_counter() - t0:.1f} s"
    if not settings.discrete:
        dp, why = dp_truck_routes(prob, routes)
        if dp is not None and (not settings.port_capacity or _ports_ok(inst, dp)):
            total = Plan("dp", "feasible", routes=tuple(dp)).predicted_totals()["total_time_h"]
            if total < best.total - 1e-9:
                best = Charged(tuple(dp), total, "dp")
        elif best.routes is None:
            best.reason = "; ".join(x for x in (best.reason, why and f"label DP: no plan for the {why}") if x)
    return best
