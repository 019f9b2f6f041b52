"""Cuts of a large flexible truck: the least number of charges from the minimum-energy tour, DFJ
subtour separation, and the optimum the separated cuts reach."""
import pytest

from etruck_opt.solvers import solve_instance
from tests.solvers.milp.builders import assert_agrees, instance, linear, network, truck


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
    from etruck_opt.solvers.milp.cuts import min_charges_tour, min_tour_energy
    from etruck_opt.solvers.milp.specs import flexible_spec, min_charges
    from etruck_opt.solvers.milp.types import Settings

    inst = _line_instance()
    ctx = Ctx(inst, Settings())
    spec, _ = flexible_spec(ctx, 0)
    assert min_tour_energy(spec) == pytest.approx(200.0, abs=1e-6)
    assert min_charges(spec) == 0  # the stop-by-stop bound does not see it
    assert min_charges_tour(spec) == 1


def test_separate_dfj_finds_subtours_of_an_lp_point():
    from types import SimpleNamespace

    from etruck_opt.solvers.milp.cuts import separate_dfj
    from etruck_opt.solvers.milp.types import Stop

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
