"""`dp-replan`: the truck's remaining route re-planned at each decision by a tour and the label DP.

With noise off, the plan in force never gets worse than the rest of the one before (its
continuation is always a candidate), so the route driven is at most as long as the first plan;
a sequential truck keeps its order; a state the DP cannot plan from is said (None), not guessed."""
from __future__ import annotations

import pytest

from etruck_opt.generate import generate_instance
from etruck_opt.network import synthetic
from etruck_opt.policies import load_policy
from etruck_opt.policies.base import Decision
from etruck_opt.policies.dp_replan import DPReplan
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode

NET = synthetic(0)


def _sim(seed: int, mode: str = "flexible", trucks: int = 1, stops: int = 12) -> Simulator:
    return Simulator(generate_instance(NET, trucks, stops, mode, seed, network_path="synthetic:0"), deterministic=True)


def _episode(sim: Simulator, seed: int) -> tuple[list[float], list[float]]:
    """Run dp-replan on a one-truck simulator; per decision, the plan's hours and the hours driven
    and charged so far."""
    pol = DPReplan()
    sim.reset(seed)
    pol.reset(sim, seed)
    planned, spent = [], []
    while not sim.done:
        d = Decision(sim)
        a = pol.act(d)
        m = sim.metrics(0.0)
        planned.append(pol.planned[0])
        spent.append(m.routing_time_h + m.charging_time_h)
        if isinstance(a, tuple):
            (sim.step_charge if a[0] == "charge" else sim.step_drive)(a[1])
        else:
            sim.step(a)
    assert pol.deviations == 0
    return planned, spent


@pytest.mark.parametrize("stops", [12, 16])
def test_without_noise_no_plan_is_worse_than_the_rest_of_the_one_before(stops):
    charged = 0
    for seed in range(6):
        sim = _sim(seed, stops=stops)
        planned, spent = _episode(sim, seed)
        m = sim.metrics(0.0)
        assert m.success
        for k in range(1, len(planned)):  # the hours still planned plus the hours spent never grow
            assert planned[k] + spent[k] <= planned[k - 1] + spent[k - 1] + 1e-6
        assert m.routing_time_h + m.charging_time_h <= planned[0] + 1e-6
        charged += m.charging_time_h > 0
    assert charged >= 3, "most of these episodes charge"


def test_a_sequential_truck_keeps_its_order_and_a_fleet_finishes():
    sim = _sim(3, mode="sequential", trucks=3, stops=3)
    pol = DPReplan()
    sim.reset(3)
    pol.reset(sim, 3)
    assert all(pol.orders(sim, i) == [list(sim.remaining[i])] for i in range(3))
    m = run_episode(_sim(3, mode="sequential", trucks=3, stops=3), load_policy("dp-replan"), 3)
    assert m.success and m.plan_deviations == 0


def test_a_state_without_a_plan_is_said_and_the_heuristic_steps_in():
    sim = _sim(1, stops=4)
    sim.reset(1)
    pol = DPReplan()
    pol.reset(sim, 1)
    i = sim.active
    sim.energy[i] = sim.bmin[i] + 1e-3  # nothing is in reach: no DP plan
    assert pol.plan_step(sim, i, Decision(sim).actions) is None
    pol.act(Decision(sim))
    assert pol.deviations == 1
