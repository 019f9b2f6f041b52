"""MILP planners on tiny hand-made instances (optimum known by hand), infeasibility, port
capacity, discrete durations, and planner/simulator agreement (noise off)."""
import math

import numpy as np
import pytest

from etruck_opt.charging import ChargingCurve
from etruck_opt.errors import SolverError
from etruck_opt.instance import instance_from_json
from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.core.pwl import curve_pwl, max_energy_error_kwh
from helpers import follow_plan


def network(names, time, energy):
    return {"nodes": names, "travel_time_h": time, "energy_kwh": energy}


def instance(net, chargers, trucks, *, alpha=1.0, unloading=0.5, durations=None, require=False, name="tiny"):
    dec = {"alpha": alpha, "k_chg": 5, "require_reachable_charger": require}
    if durations is not None:
        dec["charge_durations_h"] = durations
    return instance_from_json({
        "format": "etruck-opt/instance", "version": 1, "name": name, "network": net, "chargers": chargers,
        "trucks": trucks, "unloading_h": unloading, "uncertainty": {"enabled": False}, "decision": dec})


def truck(tid, start, deliveries, *, battery=100.0, bmin=0.0, order="sequential", end=None, max_h=None, b0=None):
    return {"id": tid, "battery_kwh": battery, "min_energy_kwh": bmin,
            "initial_energy_kwh": battery if b0 is None else b0, "start": start, "deliveries": deliveries,
            "order": order, "end": end, "max_duration_h": max_h}


def linear(node, ports=1, kw=50.0):
    return {"node": node, "ports": ports, "curve": {"type": "linear", "power_kw": kw, "efficiency": 1.0}}


# s --1 h, 60 kWh-- c --1.5 h, 90 kWh-- d ; direct s → d: 2 h, 150 kWh (more than the battery)
LINE = network(["s", "c", "d"],
               [[0, 1.0, 2.0], [1.0, 0, 1.5], [2.0, 1.5, 0]],
               [[0, 60.0, 150.0], [60.0, 0, 90.0], [150.0, 90.0, 0]])


def run(inst, plan):
    """Follow the plan in the deterministic simulator; (simulator with trace, follower)."""
    return follow_plan(inst, plan, trace=True)


def assert_agrees(inst, plan, tol=1e-6):
    """Every predicted arrival / end of charge / end of unloading (time and energy) and every
    truck total equals what the simulator does."""
    sim, fol = run(inst, plan)
    assert fol.deviations == 0
    m = sim.metrics()
    assert m.success
    tot = plan.predicted_totals()
    for k in ("routing_time_h", "charging_time_h", "waiting_time_h", "unloading_time_h", "total_time_h"):
        assert getattr(m, k) == pytest.approx(tot[k], abs=tol), k
    assert m.charging_sessions == tot["charging_sessions"]
    for r in plan.routes:
        ev = [row for row in sim.trace_rows if row[1] == r.truck and row[2] in ("arrive", "charged", "unloaded")]
        steps = [s for s in r.steps if s.kind != "charge" or s.hours > 1e-9]
        assert len(ev) == len(steps), r.truck
        for row, s in zip(ev, steps):
            assert row[2] == {"drive": "arrive", "charge": "charged", "unload": "unloaded"}[s.kind]
            assert row[3] == s.node
            assert row[0] == pytest.approx(s.time_h, abs=tol)
            assert row[4] == pytest.approx(s.energy_after_kwh, abs=tol)
    return m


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


def test_cccv_breakpoints_within_half_a_percent():
    curve = ChargingCurve("cccv", peak_kw=50.0, floor_kw=25.0, efficiency=0.85)
    pw = curve_pwl(curve, 400.0, 20.0)
    assert len(pw.b) - 1 <= 10
    err = max_energy_error_kwh(curve, 400.0, pw)
    assert err < 0.005 * 400.0
    assert err == pytest.approx(pw.error_kwh, rel=1e-3)
    lin = curve_pwl(ChargingCurve("linear", power_kw=50.0, efficiency=1.0), 100.0)
    assert lin.b == (0.0, 100.0) and lin.t == (0.0, 2.0)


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


# ---------------------------------------------------------------- larger flexible trucks: separated cuts

def _line_instance():
    # depot o at x = 0, deliveries at x = −1 and 1 … 9 (10 > FULL_DFJ), charger k at x = 5; time =
    # |Δx| h, energy = 10·|Δx| kWh; any shortest tour is 20 h and 200 kWh, the battery holds 150
    xs = {"o": 0.0, "m": -1.0, **{f"d{i}": float(i) for i in range(1, 10)}, "k": 5.0}
    names = list(xs)
    t = [[abs(xs[u] - xs[v]) + (0.0 if u == v else 1e-3) for v in names] for u in names]
    e = [[10 * abs(xs[u] - xs[v]) for v in names] for u in names]
    dels = ["d7", "m", "d3", "d9", "d1", "d5", "d2", "d8", "d4", "d6"]
    return instance(network(names, t, e), [linear("k")],
                    [truck("T0", "o", dels, battery=150.0, order="flexible", end="o")], unloading=0.1)


def test_min_charges_from_the_minimum_energy_tour():
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.specs import min_charges
    from etruck_opt.solvers.milp.cuts import min_charges_tour, min_tour_energy
    from etruck_opt.solvers.milp.specs import flexible_spec

    inst = _line_instance()
    ctx = Ctx(inst, Settings())
    spec, _ = flexible_spec(ctx, 0)
    assert min_tour_energy(spec) == pytest.approx(200.0, abs=1e-6)
    assert min_charges(spec) == 0  # the stop-by-stop bound does not see it
    assert min_charges_tour(spec) == 1


def test_separate_dfj_finds_subtours_of_an_lp_point():
    from types import SimpleNamespace

    from etruck_opt.solvers.milp.types import Stop
    from etruck_opt.solvers.milp.cuts import separate_dfj

    stops = [Stop(0, "start")] + [Stop(i, "delivery") for i in range(1, 5)] + [Stop(0, "end")]
    spec = SimpleNamespace(terminal=5, stops=stops)
    # start → 1 → 2 → end and a separate cycle 3 ⇄ 4, half-weighted towards the tour: violated
    y = {(0, 1): 1.0, (1, 2): 1.0, (2, 5): 1.0, (3, 4): 1.0, (4, 3): 1.0}
    assert separate_dfj(spec, y) == [frozenset({3, 4})]
    tour = {(0, 1): 1.0, (1, 2): 1.0, (2, 3): 1.0, (3, 4): 1.0, (4, 5): 1.0}
    assert separate_dfj(spec, tour) == []


def test_large_flexible_truck_optimum_with_a_charge():
    inst = _line_instance()
    plan = solve_instance(inst, time_limit=60)
    assert plan.status == "optimal"
    # 20 h of driving (+ 1e-3 h on each of the 11 arcs and the extra hop into the charger),
    # 10 × 0.1 h unloading, 50 kWh at 50 kW = 1 h
    assert plan.objective == pytest.approx(20.0 + 12e-3 + 1.0 + 1.0, abs=1e-5)
    assert plan.predicted_totals()["charging_sessions"] == 1
    assert_agrees(inst, plan)


def test_blocked_intervals_count_visits_without_charge():
    from types import SimpleNamespace

    from etruck_opt.solvers.milp.ports import blocked_intervals
    from etruck_opt.solvers.milp.types import PORT_SEP, PortVisit, TruckSolution

    ctx = SimpleNamespace(ports=[1, 2])

    def sol(t, *visits):
        return TruckSolution(t, (), tuple(PortVisit(*v, (t, 0, 1)) for v in visits), 0.0)

    sols = {0: sol(0, (0, 5.0, 5.0), (1, 1.0, 3.0)), 1: sol(1, (1, 2.0, 4.0)), 2: sol(2)}
    out = blocked_intervals(ctx, sols, 2)
    assert out[0] == [(5.0, 5.0 + PORT_SEP)]  # passing a 1-port charger holds it for an instant
    assert out[1] == [(2.0, 3.0)]  # both ports of charger 1 busy
