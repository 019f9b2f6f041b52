"""Heuristic planners (nn2opt, nn2opt+, ortools, construct): feasible plans that the simulator
executes exactly as predicted with noise off; OR-Tools' time limit; clear infeasibility; the pool."""
from __future__ import annotations

import dataclasses
import time

import pytest
from helpers import build, charger, follow_plan, instance_dict, line_network, random_instance, truck

from etruck_opt.solvers import METHODS, solve_instance
from etruck_opt.solvers.heuristics import Problem, RouteCost, assign_routes, ortools_orders, solve_routing, tsp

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
def flexible_1t6s():
    """One truck, six deliveries in free order, back to the depot; the generator's CCCV chargers."""
    return random_instance(3, 1, 6, "flexible", noise=False)


@pytest.fixture(scope="module")
def charging_line():
    """A 6-node line, 1-port chargers at n2 and n3; the battery does not cover the tour without charging."""
    d = instance_dict(network=line_network(6, hop_kwh=50.0), chargers=[charger("n2", 1), charger("n3", 1)],
                      trucks=[truck("T0", "n0", ["n4", "n1", "n5"], battery=270.0, min_energy=10.0,
                                    order="flexible", end="n0")],
                      uncertainty={"enabled": False})
    return build(d)


def pool_of(inst, max_duration_h=None, max_trucks=None):
    """The instance's deliveries as an unassigned pool, served from the first truck's start."""
    t = inst.trucks[0]
    fleet = {"start": t.start, "end": t.start, "battery_kwh": t.battery_kwh, "min_energy_kwh": t.min_energy_kwh,
             "max_trucks": max_trucks, "max_duration_h": max_duration_h}
    return dataclasses.replace(inst, trucks=(), deliveries_pool=t.deliveries, fleet=tuple(sorted(fleet.items())))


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


def test_route_cost_is_a_feasible_plan(flexible_1t6s):
    """The label DP's cost of an order is achievable, so the exact MILP does at least as well
    (α = 1, where both count the same energies)."""
    inst = dataclasses.replace(flexible_1t6s, decision=dataclasses.replace(flexible_1t6s.decision, alpha=1.0))
    t = inst.trucks[0]
    idx = inst.network.index
    seq = [idx[d] for d in t.deliveries]
    ev = RouteCost(inst, t.battery_kwh, t.min_energy_kwh)
    dp = ev.cost(idx[t.start], seq, idx[t.end], t.initial_energy_kwh, t.max_duration_h)
    fixed = dataclasses.replace(inst, trucks=(dataclasses.replace(t, order="sequential"),))
    milp = solve_instance(fixed, "milp", mode="sequential", time_limit=20.0)
    assert milp.status == "optimal"
    # both charge the α-scaled energies: compare with the MILP's model objective (drive + charge)
    drive_charge = milp.objective - milp.predicted_totals()["unloading_time_h"]
    assert drive_charge <= dp + 1e-6
    assert dp <= drive_charge + 0.02 * drive_charge + 0.05  # a grid of 200 levels: close to optimal
    assert ev.lower_bound(idx[t.start], seq, idx[t.end]) <= dp + 1e-9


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
    assert plan.objective is None or method == "nn2opt"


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


def test_tsp_helpers():
    m = [[0, 2, 9, 10], [1, 0, 6, 4], [15, 7, 0, 8], [6, 3, 12, 0]]
    nn = tsp.nearest_neighbour(m, 0, [1, 2, 3])
    assert sorted(nn) == [1, 2, 3]
    best = tsp.nn_2opt(m, 0, [1, 2, 3], 0)
    assert tsp.tour_cost(m, 0, best, 0) <= tsp.tour_cost(m, 0, nn, 0)
    oo = tsp.or_opt(m, 0, best, 0)
    assert tsp.tour_cost(m, 0, oo, 0) <= tsp.tour_cost(m, 0, best, 0)
    assert sorted(oo) == [1, 2, 3]


def test_problem_units_of_pool():
    inst = pool_of(random_instance(5, 1, 10, "flexible", noise=False), max_trucks=3)
    prob = Problem(inst)
    assert len(prob.pool_units) == 3 and all(u.pool for u in prob.units)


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

