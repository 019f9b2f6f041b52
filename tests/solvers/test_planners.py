"""Heuristic planners (nn2opt, nn2opt+, ortools, construct): feasible plans that the simulator
executes exactly as predicted with noise off; clear infeasibility; the pool."""
from __future__ import annotations

import pytest

from etruck_opt.solvers import METHODS, solve_instance
from etruck_opt.solvers.heuristics import assign_routes
from tests.helpers import build, charger, follow_plan, instance_dict, line_network, pool_of, random_instance, truck

METHOD_NAMES = ("nn2opt", "nn2opt+", "ortools", "construct")


def run_plan(inst, plan):
    """Execute the plan with PlanFollower, noise off."""
    return follow_plan(inst, plan)


def assert_executes_as_predicted(inst, plan):
    sim, follower = run_plan(inst, plan)
    m = sim.metrics()
    trucks = [sim.truck_metrics(i) for i in range(sim.n_trucks)]
    assert all(t.success for t in trucks), trucks
    assert follower.deviations == 0
    pred = plan.predicted_totals()
    for key in ("routing_time_h", "charging_time_h", "waiting_time_h", "unloading_time_h", "total_time_h"):
        assert getattr(m, key) == pytest.approx(pred[key], abs=1e-6), key
    assert plan.objective == pytest.approx(pred["total_time_h"], abs=1e-9)
    return m


@pytest.fixture(scope="module")
def charging_line():
    """A 6-node line, 1-port chargers at n2 and n3; the battery does not cover the tour without charging."""
    d = instance_dict(network=line_network(6, hop_kwh=50.0), chargers=[charger("n2", 1), charger("n3", 1)],
                      trucks=[truck("T0", "n0", ["n4", "n1", "n5"], battery=270.0, min_energy=10.0,
                                    order="flexible", end="n0")],
                      uncertainty={"enabled": False})
    return build(d)


def test_registered():
    assert set(METHOD_NAMES) <= set(METHODS)


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_flexible_plans_execute_as_predicted(method, flexible_1t6s, charging_line):
    for inst in (charging_line, flexible_1t6s):
        plan = solve_instance(inst, method, time_limit=3.0)
        assert plan.status == "feasible", plan.reason
        assert plan.method == method
        assert {r.truck for r in plan.routes} == {t.id for t in inst.trucks}
        dels = [s.node for s in plan.routes[0].steps if s.kind == "unload"]
        assert sorted(dels) == sorted(inst.trucks[0].deliveries)
        assert_executes_as_predicted(inst, plan)


def test_charging_line_needs_charging(charging_line):
    plan = solve_instance(charging_line, "nn2opt+", time_limit=3.0)
    assert plan.predicted_totals()["charging_sessions"] >= 1


def test_improved_variants_no_worse_than_paper(flexible_1t6s):
    base = solve_instance(flexible_1t6s, "nn2opt", time_limit=3.0)
    plus = solve_instance(flexible_1t6s, "nn2opt+", time_limit=3.0)
    ort = solve_instance(flexible_1t6s, "ortools", time_limit=3.0)
    assert plus.objective <= base.objective + 1e-6
    assert ort.objective <= plus.objective + 1e-6


def test_pool_construction_serves_every_delivery(flexible_1t6s):
    inst = pool_of(random_instance(5, 1, 10, "flexible", noise=False), max_duration_h=30.0)
    plan = solve_instance(inst, "construct", time_limit=5.0)
    assert plan.status == "feasible", plan.reason
    served = [s.node for r in plan.routes for s in r.steps if s.kind == "unload"]
    assert sorted(served) == sorted(inst.deliveries_pool)
    run = assign_routes(inst, plan)
    assert not run.deliveries_pool
    assert [t.id for t in run.trucks] == [r.truck for r in plan.routes]
    assert sorted(d for t in run.trucks for d in t.deliveries) == sorted(inst.deliveries_pool)
    assert all(t.order == "sequential" and t.max_duration_h == 30.0 for t in run.trucks)
    assert_executes_as_predicted(run, plan)
    for r in plan.routes:
        assert r.finish_h <= 30.0 + 1e-9


@pytest.mark.parametrize("method", ("ortools", "nn2opt+", "nn2opt"))
def test_pool_methods_execute(method):
    inst = pool_of(random_instance(5, 1, 10, "flexible", noise=False), max_duration_h=30.0)
    plan = solve_instance(inst, method, time_limit=4.0)
    assert plan.status == "feasible", plan.reason
    served = sorted(s.node for r in plan.routes for s in r.steps if s.kind == "unload")
    assert served == sorted(inst.deliveries_pool)
    assert_executes_as_predicted(assign_routes(inst, plan), plan)


def _unreachable():
    """n4 cannot be reached: the direct trip and the trip to the only charger exceed the battery."""
    return build(instance_dict(network=line_network(5, hop_kwh=50.0), chargers=[charger("n2", 1)],
                               trucks=[truck("T0", "n0", ["n4"], battery=100.0, min_energy=5.0, order="flexible",
                                             end="n0")],
                               uncertainty={"enabled": False}))


@pytest.mark.parametrize("method", METHOD_NAMES)
def test_no_feasible_route_gives_clear_status(method):
    plan = solve_instance(_unreachable(), method, time_limit=2.0)
    assert plan.status == "infeasible"
    assert plan.reason
    assert plan.objective is None  # an infeasible plan claims no objective


@pytest.mark.parametrize("method", ("ortools", "construct", "nn2opt+"))
def test_pool_with_unservable_delivery(method):
    inst = pool_of(_unreachable())
    plan = solve_instance(inst, method, time_limit=2.0)
    assert plan.status == "infeasible"
    assert "n4" in plan.reason and not plan.routes


def test_max_duration_infeasible():
    d = instance_dict(network=line_network(6, hop_kwh=50.0), chargers=[charger("n2", 1), charger("n3", 1)],
                      trucks=[truck("T0", "n0", ["n4", "n1", "n5"], battery=270.0, min_energy=10.0,
                                    order="flexible", end="n0", max_duration_h=3.0)],
                      uncertainty={"enabled": False})
    for method in ("ortools", "nn2opt+"):
        plan = solve_instance(build(d), method, time_limit=2.0)
        assert plan.status == "infeasible" and "max_duration_h" in plan.reason


# ---------------------------------------------------------------------------- statuses that are earned

def test_out_of_time_without_orders_is_time_limit_not_infeasible(monkeypatch):
    """OR-Tools found nothing in its time and the construction nothing either: nothing was proven."""
    import etruck_opt.solvers.heuristics.orders as orders
    from etruck_opt.solvers.heuristics import RoutingResult
    from etruck_opt.solvers.heuristics.route_cost import INF

    inst = pool_of(random_instance(5, 1, 6, "flexible", noise=False))
    monkeypatch.setattr(orders, "construct_routes", lambda prob, n, deadline=INF: (None, INF, []))
    monkeypatch.setattr(orders, "solve_routing", lambda *a, **k: RoutingResult(
        "infeasible", (), (), None, 0.1, (), "OR-Tools found no solution within the time limit"))
    plan = solve_instance(inst, "ortools", time_limit=1.0)
    assert plan.status == "time_limit" and not plan.routes and plan.objective is None
    assert "within the time limit" in plan.reason


def test_charging_out_of_time_is_time_limit(monkeypatch):
    """The sequential MILP ran out of time and the label DP has no plan: time_limit, not infeasible."""
    import etruck_opt.solvers.milp as milp
    import etruck_opt.solvers.planners as planners
    from etruck_opt.plan import Plan

    monkeypatch.setattr(milp, "plan_milp", lambda inst, **kw: Plan("milp", "time_limit", reason="no plan for T0"))
    monkeypatch.setattr(planners, "dp_truck_routes", lambda prob, routes: (None, "route of T0"))
    plan = solve_instance(random_instance(2, 2, 3), "construct", time_limit=2.0)
    assert (plan.status, plan.routes, plan.objective) == ("time_limit", (), None)
    assert plan.reason == "route of T0; sequential MILP: no plan for T0"


def test_nn2opt_late_truck_is_infeasible_without_objective():
    inst = build(instance_dict(trucks=[truck("T0", "n0", ["n3", "n4"], max_duration_h=1.0)]))
    plan = solve_instance(inst, "nn2opt")
    assert plan.status == "infeasible" and "exceeded max_duration_h" in plan.reason
    assert plan.objective is None and plan.routes  # the routes say what was tried


def test_milp_plans_a_pool_and_a_method_without_pools_is_refused(monkeypatch):
    from etruck_opt.errors import InstanceError
    from etruck_opt.solvers import registry
    from etruck_opt.solvers.registry import pool_methods, register_method

    inst = pool_of(build(instance_dict()))
    assert {"construct", "milp", "nn2opt", "nn2opt+", "ortools"} <= set(pool_methods())
    plan = solve_instance(inst, "milp", time_limit=4.0)
    assert plan.status in ("optimal", "feasible"), plan.reason
    assert sorted(s.node for r in plan.routes for s in r.steps if s.kind == "unload") == sorted(inst.deliveries_pool)
    # a plug-in registered with pools=False is refused before it runs, naming the methods that can
    monkeypatch.setattr(registry, "METHODS", dict(registry.METHODS))
    monkeypatch.setattr(registry, "NO_POOL", set(registry.NO_POOL))
    register_method("assigned-only", lambda inst, **kw: pytest.fail("a refused method ran"), pools=False)
    with pytest.raises(InstanceError, match="deliveries_pool: 2 deliveries are in the pool.*construct, .*milp, nn2opt"):
        solve_instance(inst, "assigned-only")


def test_plans_carry_the_fingerprint_of_their_instance():
    from etruck_opt.plan import instance_fingerprint

    inst = build(instance_dict())
    for method in ("milp", "nn2opt"):
        plan = solve_instance(inst, method, time_limit=5.0)
        assert plan.instance_fingerprint == instance_fingerprint(inst)
