"""The order layer alone gives the delivery orders that the "ortools" planner then charges."""
import pytest

from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.heuristics import ortools_orders
from tests.helpers import pool_of, random_instance


def _orders(plan):
    return {r.truck: [s.node for s in r.steps if s.kind == "unload"] for r in plan.routes}


@pytest.mark.parametrize("pooled", (False, True))
def test_ortools_orders_are_the_planners_orders(pooled, flexible_1t6s):
    """The order layer alone gives the delivery orders that the "ortools" planner then charges."""
    inst = pool_of(random_instance(5, 1, 10, "flexible", noise=False), max_duration_h=30.0) if pooled else flexible_1t6s
    plan = solve_instance(inst, "ortools", time_limit=3.0)
    found = ortools_orders(inst, time_limit=3.0)
    assert plan.status == "feasible" and found.ok, (plan.reason, found.reason)
    names = inst.network.nodes
    orders = {u.veh.label: [names[c] for c in r] for u, r in zip(found.prob.units, found.routes) if r}
    assert orders == _orders(plan)
    assert dict(plan.info)["search_h"] == pytest.approx(found.info["search_h"])
