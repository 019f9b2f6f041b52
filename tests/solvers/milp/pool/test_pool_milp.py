"""The pool MILP (`solvers.milp.pool`): against brute force on tiny pools (every partition × every
order, priced by the label DP), its bound never above a known plan, its status honest, its plan
replayed exactly by the simulator, infeasibility only with a proof."""
from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.heuristics import Problem, assign_routes
from tests.helpers import build, charger, follow_plan, instance_dict, line_network, pool_of, truck


def _tiny(seed: int, stops: int = 6, alpha: float = 1.0, max_trucks: int | None = 3):
    """A pool of `stops` deliveries on random points around a central depot, two CCCV chargers; trips
    take 0.5 h and 30 kWh per unit of distance, the battery (200 kWh) does not cover every route."""
    rng = np.random.default_rng(seed)
    pts = [(2.0, 2.0), (0.5, 0.5), (3.5, 3.5)] + [tuple(p) for p in rng.uniform(0.0, 4.0, size=(stops, 2))]
    names = ["d", "c0", "c1"] + [f"p{i}" for i in range(stops)]
    dist = [[math.dist(a, b) for b in pts] for a in pts]
    net = {"nodes": names, "travel_time_h": [[0.5 * x for x in row] for row in dist],
           "energy_kwh": [[30.0 * x for x in row] for row in dist], "coordinates": [list(p) for p in pts]}
    d = instance_dict(network=net, chargers=[charger("c0", 3), charger("c1", 3)],
                      trucks=[truck("T0", "d", names[3:], battery=200.0, min_energy=10.0, end="d")],
                      uncertainty={"enabled": False})
    d["decision"]["alpha"] = alpha
    return pool_of(build(d), max_duration_h=12.0, max_trucks=max_trucks)


def _partitions(items: list[int]):
    """Every set partition of `items`."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for part in _partitions(rest):
        for k in range(len(part)):
            yield part[:k] + [[first] + part[k]] + part[k + 1:]
        yield [[first]] + part


def _brute_force(inst) -> float:
    """The least driving + charging + unloading hours over every partition into at most max_trucks routes
    and every order of each route, by the label DP (`Unit.cost`)."""
    prob = Problem(inst)
    unit = prob.exact_units[prob.pool_units[0]]
    limit = dict(inst.fleet).get("max_trucks") or len(prob.pool)
    best_route: dict[frozenset, float] = {}

    def route(block: list[int]) -> float:
        key = frozenset(block)
        if key not in best_route:
            best_route[key] = min(unit.cost(list(p)) for p in itertools.permutations(block))
        return best_route[key]

    best = min((sum(route(b) for b in part) for part in _partitions(list(prob.pool)) if len(part) <= limit),
               default=math.inf)
    return best + sum(prob.fleet.unload[d] for d in prob.pool)


@pytest.fixture(scope="module")
def tiny_runs():
    """Two tiny pools (α = 1: the bound applies), planned by the MILP, with their brute-force optima."""
    out = []
    for seed in (0, 1):
        inst = _tiny(seed)
        out.append((inst, solve_instance(inst, "milp", time_limit=6.0, mip_gap=0.02), _brute_force(inst)))
    return out


def test_matches_brute_force_and_bounds_it(tiny_runs):
    for inst, plan, brute in tiny_runs:
        assert plan.status in ("optimal", "feasible"), plan.reason
        served = sorted(s.node for r in plan.routes for s in r.steps if s.kind == "unload")
        assert served == sorted(inst.deliveries_pool)
        assert len(plan.routes) <= 3 and all(r.truck.startswith("V") for r in plan.routes)
        # the exact charging may only improve on the label DP's optimum
        assert plan.objective <= brute + 1e-6
        assert plan.objective >= brute * (1 - 0.02) - 1e-6  # the DP's optimum is within its grid of the truth
        assert plan.bound is not None, plan.reason
        assert plan.bound <= plan.objective + 1e-9 and plan.bound <= brute + 1e-9
        if plan.status == "optimal":
            assert plan.gap <= 0.02 + 1e-12


def test_plan_replays_exactly_in_the_simulator(tiny_runs):
    for inst, plan, _ in tiny_runs:
        sim, follower = follow_plan(assign_routes(inst, plan), plan)
        m = sim.metrics()
        assert follower.deviations == 0
        assert all(sim.truck_metrics(i).success for i in range(sim.n_trucks))
        pred = plan.predicted_totals()
        for key in ("routing_time_h", "charging_time_h", "unloading_time_h", "total_time_h"):
            assert getattr(m, key) == pytest.approx(pred[key], abs=1e-6), key


def test_the_bound_is_never_above_the_heuristic_plan(tiny_runs):
    inst, plan, _ = tiny_runs[0]
    ortools = solve_instance(inst, "ortools", time_limit=2.0)
    assert ortools.status == "feasible"
    assert plan.bound <= ortools.objective + 1e-9
    assert plan.objective <= ortools.objective + 1e-6


def test_no_bound_and_never_optimal_when_the_relaxation_does_not_apply():
    inst = _tiny(2, stops=5, alpha=1.2)  # α-scaled energies: the relaxation's costs are no bounds
    plan = solve_instance(inst, "milp", time_limit=3.0, mip_gap=0.5)
    assert plan.status == "feasible" and plan.bound is None and plan.gap is None
    assert "no bound" in plan.reason


def test_never_optimal_when_pricing_stops_early(monkeypatch):
    from etruck_opt.solvers.milp.pool import pricing

    monkeypatch.setattr(pricing, "MAX_FOUND", 0)  # every pricing round stops after one layer: no proof
    inst = _tiny(3, stops=5)
    # 10 s: at 3 s the charging reserve of three routes takes all of the time after the start plan
    plan = solve_instance(inst, "milp", time_limit=10.0, mip_gap=1e-4)
    assert plan.status == "feasible", (plan.status, plan.bound)
    # the bound then needs no finished column generation, and says so; it stays below the optimum
    info = dict(plan.info)
    assert info["bound_from"] in ("each delivery's shortest way in", "Lagrangian, walk relaxation")
    assert plan.bound is not None and plan.bound <= _brute_force(inst) + 1e-9 and plan.gap > 1e-4


def test_infeasible_only_with_a_proof():
    # n4 is out of reach: the direct trip and the trip through the only charger exceed the battery
    d = instance_dict(network=line_network(5, hop_kwh=50.0), chargers=[charger("n2", 1)],
                      trucks=[truck("T0", "n0", ["n1", "n4"], battery=100.0, min_energy=5.0, end="n0")],
                      uncertainty={"enabled": False})
    inst = pool_of(build(d))
    inst = dataclasses.replace(inst, decision=dataclasses.replace(inst.decision, alpha=1.0))
    plan = solve_instance(inst, "milp", time_limit=3.0)
    assert plan.status == "infeasible" and "n4" in plan.reason and plan.objective is None


def test_returns_within_its_time_limit():
    inst = _tiny(4, stops=7)
    plan = solve_instance(inst, "milp", time_limit=2.0)
    assert plan.status in ("optimal", "feasible")
    assert plan.runtime_s <= 2.0 + 0.5


def test_every_column_cost_is_a_lower_bound_on_its_routes():
    """The master's costs (relaxed, re-bounded) never exceed the label DP's best route of their subset, even
    for a starting column handed in at a higher (real) cost."""
    import time

    from etruck_opt.solvers.milp.pool.pricing import generate
    from etruck_opt.solvers.milp.pool.relaxed import Relaxation

    inst = _tiny(5, stops=5)
    prob = Problem(inst)
    unit = prob.exact_units[prob.pool_units[0]]
    v = unit.veh
    rel = Relaxation(prob.fleet, v.battery_kwh, v.min_energy_kwh, v.start, v.end, v.max_duration_h, 2, grid=200)
    full = (1 << len(prob.pool)) - 1
    gen = generate(rel, prob.pool, prob.fleet.unload, v.initial_kwh, 3, 1e3,
                   (np.array([full, 0b11], dtype=np.int64), np.array([1e3, 1e3])), time.perf_counter() + 20)
    assert gen.bound is not None and gen.fixed
    for mk, c in zip(gen.masks, gen.cost):
        sub = [d for i, d in enumerate(prob.pool) if (int(mk) >> i) & 1]
        best = min(unit.cost(list(p)) for p in itertools.permutations(sub))
        assert c <= best + 1e-9, (sub, c, best)


def test_the_bound_is_never_above_the_best_known_plan_of_a_public_instance():
    """E-VRP-NL tc1c10s2cf2 (10 customers, read from ../shared at run time; skipped without it): the bound
    on driving + charging hours stays below the published best-known solution's."""
    from etruck_opt.importers.evrpnl import evrpnl_instance, read_bks, read_evrpnl
    from etruck_opt.instance import instance_from_json
    from tests.helpers import SHARED

    data = SHARED / "benchmarks" / "evrpnl"
    if not (data / "instances").is_dir():
        pytest.skip(f"E-VRP-NL benchmark not found at {data}")
    xml = data / "instances" / "tc1c10s2cf2.xml"
    inst = instance_from_json(evrpnl_instance(read_evrpnl(xml), None, "sequential"), xml)
    inst = dataclasses.replace(inst, chargers=tuple(dataclasses.replace(c, ports=10) for c in inst.chargers))
    plan = solve_instance(inst, "milp", time_limit=20.0)
    assert plan.status in ("optimal", "feasible"), plan.reason
    service = plan.predicted_totals()["unloading_time_h"]
    assert plan.bound is None or plan.bound - service <= read_bks(data)["tc1c10s2cf2"] + 1e-9


@pytest.mark.parametrize("heuristic", ["hgs", "ortools"])
def test_either_start_heuristic_matches_brute_force(heuristic):
    inst = _tiny(5, stops=5)
    plan = solve_instance(inst, "milp", time_limit=8.0, mip_gap=0.02, heuristic=heuristic)
    assert plan.status == "optimal", (plan.status, plan.reason)
    assert plan.objective <= _brute_force(inst) * 1.02 + 1e-6
    assert ("heuristic_hgs_iterations" in dict(plan.info)) == (heuristic == "hgs")


def test_an_unknown_start_heuristic_is_refused():
    from etruck_opt.errors import SolverError

    with pytest.raises(SolverError, match="heuristic"):
        solve_instance(_tiny(5, stops=5), "milp", time_limit=2.0, heuristic="tabu")
