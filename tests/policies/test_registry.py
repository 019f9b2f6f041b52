"""Policies by name and by path: the built-in names, user files, the random policy's seeding; bad specs
are clear errors."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.policies import Policy, load_policy
from etruck_opt.policies.heuristic import FleetHeuristic
from etruck_opt.policies.random_feasible import RandomFeasible
from etruck_opt.policies.registry import policy_names
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import ROOT, shipped

EXAMPLE = ROOT / "policies" / "nearest_charger.py"


def test_builtin_names():
    names = policy_names()
    assert {"heuristic", "random"} <= set(names)
    inst = shipped("1T3S")
    assert isinstance(load_policy("heuristic", inst), FleetHeuristic)
    assert isinstance(load_policy("random", inst, 3), RandomFeasible)
    for p in (FleetHeuristic(), RandomFeasible(0)):
        assert isinstance(p, Policy)


BUILTINS = {"heuristic", "heuristic+", "random", "nn2opt-tour", "milp", "milp-replan", "dp-replan", "plan", "nn2opt",
            "nn2opt+", "ortools", "construct", "hgs", "graphppo", "maskppo", "ppo"}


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
    assert type(p.inner).__name__ == "NearestCharger" and isinstance(p, Policy) and p.name == "nearest-charger"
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
