"""The `hgs` planner: valid plans of pool instances (every pooled delivery once, every route
feasible by the exact cost), replayed exactly by the simulator with the noise off; trucks with
their own deliveries; seeded; registered."""
import pytest

from etruck_opt.errors import SolverError
from etruck_opt.plan import PlanFollower, step_decision
from etruck_opt.policies.base import Decision
from etruck_opt.sim.engine import Simulator
from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.heuristics import Problem, assign_routes
from etruck_opt.solvers.heuristics.route_cost import INF
from etruck_opt.solvers.hgs import plan_hgs
from etruck_opt.solvers.registry import pool_methods
from tests.helpers import pool_of, random_instance


def _replay(inst, plan) -> float:
    """The plan run in the simulator with the noise off: its total hours (every truck must succeed)."""
    sim = Simulator(assign_routes(inst, plan).deterministic(), deterministic=True)
    pol = PlanFollower(plan)
    sim.reset(0)
    pol.reset(sim, 0)
    while not sim.done:
        step_decision(sim, pol.act(Decision(sim)))
    assert all(sim.truck_metrics(i).success for i in range(sim.n_trucks)) and pol.deviations == 0
    return sim.metrics().total_time_h


@pytest.fixture(scope="module")
def pool():
    return pool_of(random_instance(4, 1, 14, "flexible", noise=False), max_duration_h=14.0)


@pytest.fixture(scope="module")
def pool_plan(pool):
    return solve_instance(pool, "hgs", time_limit=8.0, seed=0, max_iterations=30)


def test_a_pool_plan_serves_every_delivery_once_on_feasible_routes(pool, pool_plan):
    assert pool_plan.status == "feasible" and pool_plan.objective is not None
    served = [s.node for r in pool_plan.routes for s in r.steps if s.kind == "unload"]
    assert sorted(served) == sorted(pool.deliveries_pool)
    prob = Problem(pool)
    idx = pool.network.index
    unit = prob.exact_units[prob.pool_units[0]]
    assert len(pool_plan.routes) >= 2
    for r in pool_plan.routes:
        seq = [idx[s.node] for s in r.steps if s.kind == "unload"]
        assert unit.cost(seq) < INF


def test_a_pool_plan_is_replayed_exactly_by_the_simulator(pool, pool_plan):
    pred = pool_plan.predicted_totals()["total_time_h"]
    assert abs(_replay(pool, pool_plan) - pred) <= 1e-6
    assert pred == pytest.approx(pool_plan.objective)


def test_the_plan_is_never_worse_than_the_construction(pool, pool_plan):
    built = solve_instance(pool, "construct", time_limit=8.0, seed=0)
    assert pool_plan.objective <= built.objective + 1e-6


def test_the_same_seed_gives_the_same_plan(pool, pool_plan):
    again = solve_instance(pool, "hgs", time_limit=8.0, seed=0, max_iterations=30)
    assert again.routes == pool_plan.routes and again.objective == pool_plan.objective


@pytest.mark.parametrize("mode", ["flexible", "sequential"])
def test_trucks_with_their_own_deliveries(mode):
    inst = random_instance(3, 2, 5, mode, noise=False)
    plan = plan_hgs(inst, time_limit=10.0)
    assert plan.status == "feasible"
    assert abs(_replay(inst, plan) - plan.predicted_totals()["total_time_h"]) <= 1e-6
    for t, r in zip(inst.trucks, plan.routes):
        order = [s.node for s in r.steps if s.kind == "unload"]
        assert sorted(order) == sorted(t.deliveries)
        if mode == "sequential":
            assert order == list(t.deliveries)


def test_registered_as_a_pool_method_and_options_are_checked(pool):
    assert "hgs" in pool_methods()
    with pytest.raises(SolverError):
        plan_hgs(pool, time_limit=1.0, max_iterations=-1)
    with pytest.raises(SolverError):
        plan_hgs(pool, time_limit=1.0, colour="red")
