"""Policies: the fleet heuristic beats random; loading by name and by path; bad specs are clear errors."""
from __future__ import annotations

import json
import statistics
import subprocess
import sys

import pytest
from helpers import ROOT, build, charger, instance_dict, shipped, truck

from etruck_opt.errors import InstanceError
from etruck_opt.policies import Decision, Policy, load_policy
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.policies.random_feasible import RandomFeasible
from etruck_opt.policies.registry import policy_names
from etruck_opt.sim.actions import CHARGE, NAV_CHARGER, NAV_DELIVERY
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode

EXAMPLE = ROOT / "policies" / "nearest_charger.py"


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


def test_builtin_names():
    names = policy_names()
    assert {"heuristic", "random"} <= set(names)
    inst = shipped("1T3S")
    assert isinstance(load_policy("heuristic", inst), FleetHeuristic)
    assert isinstance(load_policy("random", inst, 3), RandomFeasible)
    for p in (FleetHeuristic(), RandomFeasible(0)):
        assert isinstance(p, Policy)


BUILTINS = {"heuristic", "heuristic+", "random", "nn2opt-tour", "milp", "milp-replan", "plan", "nn2opt", "nn2opt+",
            "ortools", "construct", "graphppo", "maskppo", "ppo"}


def test_policy_names_list_every_builtin_without_importing_them():
    code = ("import json, sys; from etruck_opt.policies.registry import policy_names; "
            "print(json.dumps([policy_names(), sorted(m for m in ('torch', 'pyomo', 'ortools', 'cvxpy') "
            "if m in sys.modules), sorted(m for m in sys.modules if m.startswith('etruck_opt.'))]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    names, heavy, loaded = json.loads(out.stdout)
    assert set(names) == BUILTINS
    assert heavy == []
    assert not [m for m in loaded if m.startswith(("etruck_opt.learn", "etruck_opt.solvers", "etruck_opt.sim"))]


def test_every_builtin_factory_resolves():
    from etruck_opt.policies.registry import POLICIES, policy_factory

    for name in sorted(POLICIES):
        assert callable(policy_factory(name)), name


def test_register_policy_as_a_string(monkeypatch):
    from etruck_opt.policies import registry

    monkeypatch.setitem(registry.POLICIES, "my-random", "etruck_opt.policies.random_feasible:random_policy")
    assert "my-random" in policy_names()
    assert isinstance(load_policy("my-random", None, 2), RandomFeasible)


def test_random_policy_seeded_per_episode():
    inst = shipped("5T3S")
    sim = Simulator(inst)
    a = run_episode(sim, RandomFeasible(1), 3).row()
    b = run_episode(sim, RandomFeasible(1), 3).row()
    a.pop("exec_time_s"), b.pop("exec_time_s")
    assert a == b


def test_load_policy_by_path():
    inst = shipped("10T3S")
    p = load_policy(f"{EXAMPLE}:NearestCharger", inst)
    assert type(p).__name__ == "NearestCharger" and isinstance(p, Policy)
    m = run_episode(Simulator(inst), p, 0)
    assert m.steps > 0 and m.deliveries > 0


def test_load_policy_by_relative_path(monkeypatch):
    monkeypatch.chdir(ROOT)
    p = load_policy("policies/nearest_charger.py:NearestCharger")
    assert p.name == "nearest-charger"


@pytest.mark.parametrize("spec, where", [
    ("policies/no_such_file.py:NearestCharger", "no_such_file.py"),
    (f"{EXAMPLE}:NoSuchClass", "nearest_charger.py"),
    (f"{EXAMPLE}", "nearest_charger.py"),          # class missing
    ("no_such_policy", "--policy"),
    ("definitely-unknown:arg", "--policy"),
])
def test_bad_policy_specs(spec, where, monkeypatch):
    monkeypatch.chdir(ROOT)
    with pytest.raises(InstanceError) as exc:
        load_policy(spec)
    assert where in str(exc.value)
    assert exc.value.field == "policy"


def test_bad_user_policy_files(tmp_path):
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(InstanceError, match="could not import"):
        load_policy(f"{broken}:X")
    lacking = tmp_path / "lacking.py"
    lacking.write_text("class X:\n    pass\n")
    with pytest.raises(InstanceError, match="lacks"):
        load_policy(f"{lacking}:X")
    syntax = tmp_path / "syntax.py"
    syntax.write_text("def (:\n")
    with pytest.raises(InstanceError):
        load_policy(f"{syntax}:X")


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
