"""The label DP's route cost: achievable (the exact MILP does at least as well) and near optimal."""
import dataclasses

from etruck_opt.solvers import solve_instance
from etruck_opt.solvers.heuristics import RouteCost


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
