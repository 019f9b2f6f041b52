"""The MILP planner end to end on tiny hand-made instances (optimum known by hand), infeasibility,
port capacity, discrete durations, and planner/simulator agreement (noise off)."""
import math

import numpy as np
import pytest

from etruck_opt.errors import SolverError
from etruck_opt.solvers import solve_instance
from tests.helpers import follow_plan
from tests.solvers.milp.builders import assert_agrees, instance, linear, network, truck

# s --1 h, 60 kWh-- c --1.5 h, 90 kWh-- d ; direct s → d: 2 h, 150 kWh (more than the battery)
LINE = network(["s", "c", "d"],
               [[0, 1.0, 2.0], [1.0, 0, 1.5], [2.0, 1.5, 0]],
               [[0, 60.0, 150.0], [60.0, 0, 90.0], [150.0, 90.0, 0]])


def run(inst, plan):
    """Follow the plan in the deterministic simulator; (simulator with trace, follower)."""
    return follow_plan(inst, plan, trace=True)


# ---------------------------------------------------------------- optimum known by hand

def test_sequential_line_optimum():
    inst = instance(LINE, [linear("c")], [truck("T0", "s", ["d"])])
    plan = solve_instance(inst, mode="sequential", time_limit=30)
    assert plan.status == "optimal"
    # 1 h to c (arrive 40 kWh), charge 50 kWh at 50 kW = 1 h, 1.5 h to d, 0.5 h unloading
    assert plan.objective == pytest.approx(4.0, abs=1e-5)
    assert plan.bound <= plan.objective + 1e-9
    kinds = [(s.kind, s.node) for s in plan.routes[0].steps]
    assert kinds == [("drive", "c"), ("charge", "c"), ("drive", "d"), ("unload", "d")]
    assert_agrees(inst, plan)


def test_flexible_tour_optimum():
    # depot o at x = 0, deliveries a (x = −1), b (x = 2), c (x = 3); time = |Δx| h, energy = 10·|Δx|
    xs = {"o": 0.0, "a": -1.0, "b": 2.0, "c": 3.0, "k": 10.0}
    names = list(xs)
    t = [[abs(xs[u] - xs[v]) for v in names] for u in names]
    e = [[10 * abs(xs[u] - xs[v]) for v in names] for u in names]
    inst = instance(network(names, t, e), [linear("k")],
                    [truck("T0", "o", ["c", "a", "b"], order="flexible", end="o")], unloading=0.1)
    plan = solve_instance(inst, time_limit=30)
    assert plan.status == "optimal"
    assert plan.objective == pytest.approx(8.0 + 0.3, abs=1e-6)  # o→a→o side trip (2 h) + o→b→c→o (6 h)
    order = ["o"] + [s.node for s in plan.routes[0].steps if s.kind == "unload"] + ["o"]
    assert sorted(order[1:-1]) == ["a", "b", "c"]
    assert sum(abs(xs[u] - xs[v]) for u, v in zip(order, order[1:])) == pytest.approx(8.0)
    assert_agrees(inst, plan)


def test_flexible_uses_charger_when_needed():
    # the far delivery needs a charge on the way back; the charger sits next to it
    names = ["o", "a", "k"]
    t = [[0, 2.0, 2.2], [2.0, 0, 0.2], [2.2, 0.2, 0]]
    e = [[0, 70.0, 75.0], [70.0, 0, 5.0], [75.0, 5.0, 0]]
    inst = instance(network(names, t, e), [linear("k")],
                    [truck("T0", "o", ["a"], order="flexible", end="o")], unloading=0.0)
    plan = solve_instance(inst, time_limit=30)
    assert plan.status == "optimal"
    # o→a (30 left), a→k (25), charge to 75 (+ε) = 1 h, k→o: 2 + 0.2 + 1 + 2.2
    assert plan.objective == pytest.approx(5.4, abs=1e-5)
    assert_agrees(inst, plan)


# ---------------------------------------------------------------- infeasible: status + reason

def test_infeasible_leg_gives_reason():
    inst = instance(LINE, [linear("c")], [truck("T0", "s", ["d"], battery=50.0)])
    plan = solve_instance(inst, time_limit=10)
    assert plan.status == "infeasible"
    assert "T0" in plan.reason and "s → d" in plan.reason
    assert plan.routes == ()
    assert plan.to_json()["status"] == "infeasible"


def test_infeasible_max_duration_gives_reason():
    inst = instance(LINE, [linear("c")], [truck("T0", "s", ["d"], max_h=3.5)])
    plan = solve_instance(inst, time_limit=10)
    assert plan.status == "infeasible"
    assert "max_duration_h" in plan.reason


def test_unknown_method_raises_solver_error():
    inst = instance(LINE, [linear("c")], [truck("T0", "s", ["d"])])
    with pytest.raises(SolverError):
        solve_instance(inst, method="no-such-method")


# ---------------------------------------------------------------- fleet port capacity

def test_port_capacity_makes_the_plan_queue_free():
    trucks = [truck("T0", "s", ["d"]), truck("T1", "s", ["d"])]
    inst = instance(LINE, [linear("c", ports=1)], trucks)
    free = solve_instance(inst, port_capacity=False, time_limit=30)
    # decoupled: each truck alone is optimal (4 h), but executed together one queues 1 h
    assert free.objective == pytest.approx(8.0, abs=1e-5)
    assert free.predicted_totals()["waiting_time_h"] == pytest.approx(1.0, abs=1e-6)
    coupled = solve_instance(inst, port_capacity=True, time_limit=30)
    assert coupled.status == "optimal"
    assert coupled.objective == pytest.approx(9.0, abs=1e-5)  # the second truck waits for the port
    assert coupled.predicted_totals()["total_time_h"] == pytest.approx(9.0, abs=1e-5)
    m = assert_agrees(inst, coupled)
    assert m.waiting_time_h == pytest.approx(1.0, abs=1e-5)


def test_port_capacity_prefers_a_second_station():
    # a second charger c2 costs a 0.3 h detour: cheaper than waiting 1 h for the only port at c
    names = ["s", "c", "c2", "d"]
    t = [[0, 1.0, 1.1, 2.0], [1.0, 0, 0.1, 1.5], [1.1, 0.1, 0, 1.7], [2.0, 1.5, 1.7, 0]]
    e = [[0, 60.0, 60.0, 150.0], [60.0, 0, 1.0, 90.0], [60.0, 1.0, 0, 90.0], [150.0, 90.0, 90.0, 0]]
    inst = instance(network(names, t, e), [linear("c"), linear("c2")],
                    [truck("T0", "s", ["d"]), truck("T1", "s", ["d"])])
    plan = solve_instance(inst, port_capacity=True, time_limit=30)
    assert plan.status == "optimal"
    assert plan.objective == pytest.approx(8.3, abs=1e-5)
    used = sorted(s.node for r in plan.routes for s in r.steps if s.kind == "charge")
    assert used == ["c", "c2"]
    m = assert_agrees(inst, plan)
    assert m.waiting_time_h == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------- discrete durations

def test_discrete_durations_and_full_battery_stop():
    inst = instance(LINE, [linear("c")], [truck("T0", "s", ["d"])], durations=[0.5, 1.0, 1.5])
    plan = solve_instance(inst, discrete=True, time_limit=30)
    assert plan.status == "optimal"
    # 1 h would reach exactly 90 kWh (not strictly above the need); 1.5 h is commanded and the
    # charge stops at 100 % after 1.2 h: 1 + 1.2 + 1.5 + 0.5
    assert plan.objective == pytest.approx(4.2, abs=1e-6)
    ch = [s for s in plan.routes[0].steps if s.kind == "charge"][0]
    assert ch.command_h == 1.5 and ch.hours == pytest.approx(1.2)
    assert_agrees(inst, plan)


# ---------------------------------------------------------------- agreement, both orders, fleets

def _random_instance(order, alpha=1.0, cccv=False, seed=3, n_trucks=2, ports=1):
    rng = np.random.default_rng(seed)
    n_c, n_s = 6, 2
    pts = rng.uniform(0, 30, size=(1 + n_c + n_s, 2))
    names = ["o"] + [f"n{k}" for k in range(n_c)] + [f"c{k}" for k in range(n_s)]
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    t = (d / 40.0).tolist()
    e = (d * 0.6).tolist()
    if cccv:
        curve = {"type": "cccv", "peak_kw": 20.0, "floor_kw": 10.0, "efficiency": 0.9}
    else:
        curve = {"type": "piecewise_linear", "breakpoints": [[0, 0], [0.6, 24.0], [0.9, 28.0], [1.4, 30.0]]}
    chargers = [{"node": f"c{k}", "ports": ports, "curve": curve} for k in range(n_s)]
    dels = [[f"n{k}" for k in range(0, 3)], [f"n{k}" for k in range(3, 6)]][:n_trucks]
    trucks = [truck(f"T{k}", "o", dl, battery=30.0, bmin=1.5, order=order, end="o") for k, dl in enumerate(dels)]
    return instance(network(names, t, e), chargers, trucks, alpha=alpha, unloading=0.25, name=f"rand-{order}")


@pytest.mark.parametrize("order", ["sequential", "flexible"])
def test_planner_and_simulator_agree(order):
    inst = _random_instance(order)
    plan = solve_instance(inst, time_limit=60)
    assert plan.status == "optimal"
    assert sum(s.kind == "charge" and s.hours > 0 for r in plan.routes for s in r.steps) >= 1
    m = assert_agrees(inst, plan)
    # the PWL is exact for piecewise-linear curves: the model's objective is the simulated total
    assert plan.objective == pytest.approx(m.total_time_h, rel=1e-6)


@pytest.mark.parametrize("order", ["sequential", "flexible"])
def test_agreement_cccv_and_alpha(order):
    """CCCV curve and α = 1.2: the predictions (nominal execution) still match the simulator."""
    inst = _random_instance(order, alpha=1.2, cccv=True, seed=5)
    plan = solve_instance(inst, time_limit=60)
    assert plan.status in ("optimal", "feasible")
    m = assert_agrees(inst, plan)
    # objective uses the CCCV PWL (≤ 0.25 % of capacity off): close to, not equal to, the truth
    assert plan.objective == pytest.approx(m.total_time_h, rel=5e-3)


def test_reachable_charger_rule_is_respected():
    """With require_reachable_charger the plan keeps enough energy after a delivery to reach a
    charger, so the simulator offers every planned delivery as a plain action."""
    inst = _random_instance("sequential", alpha=1.2, seed=11, n_trucks=1)
    inst2 = instance(
        {"nodes": list(inst.network.nodes), "travel_time_h": inst.network.time_h.tolist(),
         "energy_kwh": inst.network.energy_kwh.tolist()},
        [{"node": c.node, "ports": 1, "curve": c.curve.to_json()} for c in inst.chargers],
        [truck("T0", "o", list(inst.trucks[0].deliveries), battery=30.0, bmin=1.5, end="o")],
        alpha=1.2, unloading=0.25, require=True)
    plan = solve_instance(inst2, time_limit=60)
    assert plan.status == "optimal"
    sim, fol = run(inst2, plan)
    assert sim.metrics().success and fol.deviations == 0
    assert not math.isnan(plan.objective)
