"""cvxpy fixed-route charging agrees with the MILP on the MILP's own route (within 1e-4)."""
import pytest

from etruck_opt.instance import instance_from_json
from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.fixed_route import optimize_route_charging, polish_plan, route_of

FAST = {"type": "piecewise_linear", "breakpoints": [[0, 0], [0.5, 30.0], [1.0, 45.0], [1.5, 50.0]]}
SLOW = {"type": "piecewise_linear", "breakpoints": [[0, 0], [1.0, 30.0], [2.0, 45.0], [3.0, 50.0]]}


def chain(curve1, curve2, alpha=1.0, bmin=0.0):
    """s(0) — c1(4) — c2(8) — d(12) on a line, 10 kWh and 0.1 h per unit; battery 50 kWh: the only
    way is s → c1 → c2 → d with a charge at both stations."""
    xs = {"s": 0.0, "c1": 4.0, "c2": 8.0, "d": 12.0}
    names = list(xs)
    t = [[0.1 * abs(xs[u] - xs[v]) for v in names] for u in names]
    e = [[10.0 * abs(xs[u] - xs[v]) for v in names] for u in names]
    return instance_from_json({
        "format": "etruck-opt/instance", "version": 1, "name": "chain",
        "network": {"nodes": names, "travel_time_h": t, "energy_kwh": e},
        "chargers": [{"node": "c1", "ports": 1, "curve": curve1}, {"node": "c2", "ports": 1, "curve": curve2}],
        "trucks": [{"id": "T0", "battery_kwh": 50.0, "min_energy_kwh": bmin, "initial_energy_kwh": 50.0,
                    "start": "s", "deliveries": ["d"], "order": "sequential"}],
        "unloading_h": 0.25, "uncertainty": {"enabled": False},
        "decision": {"alpha": alpha, "require_reachable_charger": False}})


def milp_charge_h(inst, plan):
    """The MILP's own charging hours: objective − driving − unloading."""
    tot = plan.predicted_totals()
    return plan.objective - tot["routing_time_h"] - tot["unloading_time_h"]


@pytest.mark.parametrize("c1, c2", [(FAST, FAST), (FAST, SLOW), (SLOW, FAST)])
def test_agrees_with_milp_on_the_same_route(c1, c2):
    inst = chain(c1, c2)
    plan = solve_instance(inst, time_limit=30)
    assert plan.status == "optimal"
    route = route_of(plan.routes[0], inst, 0)
    assert route == ["s", "c1", "c2", "d"]
    res = optimize_route_charging(inst, 0, route)
    assert res.status == "optimal" and res.exact
    ref = milp_charge_h(inst, plan)
    assert res.charge_h == pytest.approx(ref, rel=1e-4)
    assert res.total_h == pytest.approx(plan.objective, rel=1e-4)


def test_trade_off_between_a_fast_and_a_slow_station():
    # filling c1 to 50 would cost its slow top segment (10 kWh/h); the slow station's empty
    # battery charges at 30 kWh/h: charge c1 to 40 (+ε), arrive at c2 empty, charge it to 40 (+ε)
    res = optimize_route_charging(chain(FAST, SLOW), 0, ["s", "c1", "c2", "d"])
    fast = (0.5 + 10 / 30.0) - 10 / 60.0  # T_fast(40) − T_fast(10)
    slow = 1.0 + 10 / 15.0  # T_slow(40) − T_slow(0)
    assert res.charge_h == pytest.approx(fast + slow, abs=1e-5)
    # and better than filling up at the fast station first
    assert res.charge_h < (1.5 - 10 / 60.0) + (1.0 + 10 / 15.0 - 10 / 30.0)


def test_conservative_alpha_agrees_too():
    inst = chain(FAST, SLOW, alpha=1.1, bmin=1.0)
    plan = solve_instance(inst, time_limit=30)
    if plan.status == "infeasible":
        pytest.skip("no conservative plan on this chain")
    res = optimize_route_charging(inst, 0, route_of(plan.routes[0], inst, 0))
    assert res.charge_h == pytest.approx(milp_charge_h(inst, plan), rel=1e-4)


def test_infeasible_route_and_polish():
    inst = chain(FAST, FAST)
    assert optimize_route_charging(inst, 0, ["s", "c1", "d"]).status == "infeasible"
    plan = solve_instance(inst, time_limit=30)
    pol = polish_plan(inst, plan)
    assert pol.predicted_totals()["total_time_h"] == pytest.approx(plan.predicted_totals()["total_time_h"], rel=1e-6)


def test_solve_with_polish_is_never_worse_and_replays_exactly():
    """`solve_instance(..., polish=True)`: the cvxpy charge amounts on the planner's routes; the
    plan's predicted total never grows, and the simulator (noise off) reproduces the plan."""
    from etruck_opt.instance import load_instance
    from etruck_opt.plan import PlanFollower
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode

    inst = load_instance("instances/1T3S.json")
    for method in ("nn2opt", "milp"):
        plain = solve_instance(inst, method, time_limit=30)
        pol = solve_instance(inst, method, time_limit=30, polish=True)
        assert pol.status == plain.status and "polish" in dict(pol.info)
        total = pol.predicted_totals()["total_time_h"]
        assert total <= plain.predicted_totals()["total_time_h"] + 1e-9
        assert pol.objective == pytest.approx(total, rel=1e-12)
        row = run_episode(Simulator(inst.deterministic()), PlanFollower(pol), seed=0).row()
        assert row["success"] == 1.0
        assert row["total_time_h"] == pytest.approx(total, abs=1e-6)


def test_polish_refuses_discrete_plans():
    from etruck_opt.errors import SolverError
    from etruck_opt.instance import load_instance

    inst = load_instance("instances/1T3S.json")
    with pytest.raises(SolverError, match="polish"):
        solve_instance(inst, "milp", time_limit=30, discrete=True, polish=True)
