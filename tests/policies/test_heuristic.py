"""The fleet heuristic: beats random and the reference rule on 10T3S; its rules on a tiny instance."""
import statistics

from etruck_opt.policies import Decision
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.policies.random_feasible import RandomFeasible
from etruck_opt.sim.actions import CHARGE, NAV_CHARGER, NAV_DELIVERY
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import build, charger, instance_dict, shipped, truck


def _rewards(inst, policy, n: int) -> list[float]:
    sim = Simulator(inst)
    return [run_episode(sim, policy, s).reward for s in range(n)]


def test_heuristic_plus_beats_reference_heuristic_on_10T3S():
    inst = shipped("10T3S")
    plus = _rewards(inst, FleetHeuristic(conservative=True), 20)
    ref = _rewards(inst, FleetHeuristic(), 20)
    assert statistics.fmean(plus) > statistics.fmean(ref) + 1000


def test_heuristic_beats_random_on_10T3S():
    inst = shipped("10T3S")
    h = _rewards(inst, FleetHeuristic(conservative=True), 20)
    r = _rewards(inst, RandomFeasible(0), 20)
    assert statistics.fmean(h) > statistics.fmean(r) + 1000
    sim = Simulator(inst)
    success = statistics.fmean(run_episode(sim, FleetHeuristic(conservative=True), s).success for s in range(20))
    assert success >= 0.5


def test_heuristic_rules_on_a_tiny_instance():
    # Truck at n0 with 200 kWh (min 20) must reach n4 (4 hops × 55 kWh uphill): not enough, so it drives to
    # the charger at n2, charges the smallest duration covering 1.05 × the shortfall at 42.5 kW, and goes on.
    d = instance_dict(chargers=[charger("n2", 1)], uncertainty={"enabled": False},
                      trucks=[truck("T0", "n0", ["n4"], initial=200.0)])
    inst = build(d)
    sim = Simulator(inst, trace=True)
    h = FleetHeuristic(conservative=True)  # the α-conservative variant: the rule below is its own
    sp = sim.space
    first = h.act(Decision(sim))
    assert sp.kind(first) == NAV_CHARGER and sim.charger_node[first] == inst.network.index["n2"]
    sim.step(first)
    assert sim.node[0] == inst.network.index["n2"]
    a = h.act(Decision(sim))
    assert sp.kind(a) == CHARGE
    need = 1.2 * 110.0  # α·e(n2, n4), last stop: no charger needed after it
    avail = sim.energy[0] - 20.0
    hours = 1.05 * (need - avail) / 42.5
    chosen = sp.durations[a - sp.charge0]
    assert chosen >= hours and (chosen == sp.durations[0] or sp.durations[sp.durations.index(chosen) - 1] < hours)
    sim.step(a)
    a = h.act(Decision(sim))
    assert sp.kind(a) == NAV_DELIVERY
    sim.step(a)
    assert sim.done and sim.metrics().success
