"""The OR-Tools routing model and planner keep their time limits."""
import time

from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.heuristics import solve_routing
from tests.helpers import pool_of, random_instance


def test_ortools_respects_time_limit():
    inst = pool_of(random_instance(7, 1, 12, "flexible", noise=False), max_duration_h=40.0)
    limit = 4.0
    t0 = time.perf_counter()
    plan = solve_instance(inst, "ortools", time_limit=limit)
    wall = time.perf_counter() - t0
    assert plan.status == "feasible", plan.reason
    assert plan.runtime_s <= 1.10 * limit
    assert wall <= 1.10 * limit
    t0 = time.perf_counter()
    res = solve_routing(inst, 1.0)
    assert time.perf_counter() - t0 <= 1.10 * 1.0 + 0.2  # (model building included)
    assert res.runtime_s <= 1.10 * 1.0 + 0.2
