"""User policies from files: constructor parameters from the spec, the example policy reading durations
from the action space, and user code that fails (constructor, reset, act, invalid action, sys.exit) giving
one line that names the policy, the decision and the reason."""
from __future__ import annotations

import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.policies import Decision, load_policy
from etruck_opt.policies.user import parse_kwargs, parse_value
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.cli.commands import etruck
from tests.helpers import INSTANCES, ROOT, build, instance_dict, shipped, truck

EXAMPLE = ROOT / "policies" / "nearest_charger.py"


def _at_a_charger(durations: list[float]):
    """One truck at the charger n2, too empty to reach its delivery: its first decision is a charge."""
    d = instance_dict(trucks=[truck("T0", "n2", ["n3", "n4"], initial=30.0)], uncertainty={"enabled": False})
    d["decision"]["charge_durations_h"] = durations
    sim = Simulator(build(d))
    sim.reset(0)
    return sim


@pytest.mark.parametrize("text, value", [("3", 3), ("-2", -2), ("0.5", 0.5), ("1e-3", 1e-3), ("true", True),
                                         ("False", False), ("fast", "fast"), ("1.2.3", "1.2.3")])
def test_values_look_like_what_they_are(text, value):
    got = parse_value(text)
    assert got == value and type(got) is type(value)


def test_parse_kwargs():
    assert parse_kwargs("a=1, b=x,flag,c=2.5", "f.py") == {"a": 1, "b": "x", "flag": True, "c": 2.5}
    assert parse_kwargs("", "f.py") == {}


@pytest.mark.parametrize("text, reason", [("=3", "bad parameter"), ("1x=2", "bad parameter"), ("class=2", "bad"),
                                          ("k=", "no value"), ("k=1,k=2", "twice")])
def test_bad_parameters(text, reason):
    with pytest.raises(InstanceError, match=reason) as exc:
        load_policy(f"{EXAMPLE}:NearestCharger:{text}")
    assert "nearest_charger.py" in str(exc.value)


def test_constructor_parameters_from_the_spec():
    p = load_policy(f"{EXAMPLE}:NearestCharger:charge_h=8")
    assert p.inner.charge_h == 8.0
    sim = _at_a_charger([1, 4, 8])
    a = p.act(Decision(sim))
    assert sim.space.describe(sim, 0, a) == "charge 8 h"
    with pytest.raises(InstanceError, match=r"NearestCharger\(charge_h=-1\) raised ValueError: charge_h must be > 0"):
        load_policy(f"{EXAMPLE}:NearestCharger:charge_h=-1")
    with pytest.raises(InstanceError, match="unexpected keyword argument 'speed'"):
        load_policy(f"{EXAMPLE}:NearestCharger:speed=3")


def test_the_example_reads_the_durations_instead_of_assuming_an_index():
    p = load_policy(f"{EXAMPLE}:NearestCharger")
    for durations, want in (([1, 4, 8], 4), ([1, 2, 3, 4, 5, 6], 4), ([0.5, 1, 2], 2), ([3, 5], 5)):
        sim = _at_a_charger(durations)
        a = p.act(Decision(sim))
        assert sim.space.durations[a - sim.space.charge0] == want, durations  # index 3 would give 8, 4, 2, 5


def test_decision_estimates_are_in_the_order_of_the_actions():
    sim = _at_a_charger([1, 4, 8])
    d = Decision(sim)
    for k, a in enumerate(d.actions):
        assert d.estimate(a) == (d.est_energy[k], d.est_time[k])
    assert d.est_time == sorted(d.est_time)  # 1 h, 4 h, 8 h: later completions in action order
    with pytest.raises(ValueError, match="not feasible"):
        d.estimate(0)


BAD = {
    "raises_in_act": "class P:\n    name = 'p'\n    def reset(self, sim, seed): pass\n"
                     "    def act(self, d):\n        return 1 / 0\n",
    "invalid_action": "class P:\n    def reset(self, sim, seed): pass\n    def act(self, d):\n        return 999\n",
    "not_an_int": "class P:\n    def reset(self, sim, seed): pass\n    def act(self, d):\n        return 'left'\n",
    "charge_off_a_port": "class P:\n    def reset(self, sim, seed): pass\n    def act(self, d):\n"
                         "        return ('charge', 1.5)\n",
    "charge_nan": "class P:\n    def reset(self, sim, seed): pass\n    def act(self, d):\n"
                  "        return ('charge', float('nan'))\n",
    "exits_in_act": "import sys\nclass P:\n    def reset(self, sim, seed): pass\n"
                    "    def act(self, d):\n        sys.exit(3)\n",
    "raises_in_reset": "class P:\n    def reset(self, sim, seed):\n        raise KeyError('x')\n"
                       "    def act(self, d):\n        return d.actions[0]\n",
}


@pytest.mark.parametrize("case, field, reason", [
    ("raises_in_act", "P.act", "raised ZeroDivisionError: division by zero at decision 1 of scenario 7: truck T0"),
    ("invalid_action", "P.act", "returned 999, not a feasible action (feasible: ["),
    ("not_an_int", "P.act", "returned 'left', not a feasible action"),
    ("charge_off_a_port", "P.act", "returned ('charge', 1.5): a charge must last a finite positive number of hours"),
    ("charge_nan", "P.act", "returned ('charge', nan): a charge must last"),
    ("exits_in_act", "P.act", "called sys.exit(3) at decision 1 of scenario 7"),
    ("raises_in_reset", "P.reset", "raised KeyError: 'x' (scenario 7)"),
])
def test_failing_user_code_is_one_error_naming_policy_decision_and_reason(tmp_path, case, field, reason):
    f = tmp_path / f"{case}.py"
    f.write_text(BAD[case])
    inst = shipped("1T3S")
    with pytest.raises(InstanceError) as exc:
        run_episode(Simulator(inst), load_policy(f"{f}:P", inst), 7)
    assert exc.value.field == field and exc.value.file == str(f)
    assert reason in exc.value.reason
    assert "\n" not in str(exc.value)


def test_sys_exit_on_import_or_in_the_constructor(tmp_path):
    f = tmp_path / "exits.py"
    f.write_text("import sys\nsys.exit('bye')\n")
    with pytest.raises(InstanceError, match=r"could not import: called sys.exit\(bye\)"):
        load_policy(f"{f}:P")
    g = tmp_path / "ctor.py"
    g.write_text("class P:\n    def __init__(self, k=1):\n        raise SystemExit\n")
    with pytest.raises(InstanceError, match=r"P\(k=2\) called sys.exit\(\)"):
        load_policy(f"{g}:P:k=2")


def test_the_cli_prints_one_line_and_exits_2(tmp_path):
    f = tmp_path / "bad.py"
    f.write_text(BAD["invalid_action"])
    inst = str(INSTANCES / "1T3S.json")
    for spec in (f"{f}:P", f"{EXAMPLE}:NearestCharger:k="):
        r = etruck("simulate", inst, "--policy", spec, "--json", timeout=120)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, (spec, r.stderr)
    assert lines[0].startswith(f"{EXAMPLE}: policy: parameter 'k' has no value")
    r = etruck("simulate", inst, "--policy", f"{EXAMPLE}:NearestCharger:charge_h=2", "--json", timeout=120)
    assert r.returncode == 0, r.stderr


def test_a_user_policy_may_command_a_continuous_charge_where_charging_is_allowed(tmp_path):
    f = tmp_path / "cont.py"
    f.write_text("class P:\n"
                 "    def reset(self, sim, seed): self.hours = []\n"
                 "    def act(self, d):\n"
                 "        sp = d.sim.space\n"
                 "        if any(a >= sp.charge0 for a in d.actions):\n"
                 "            self.hours.append(0.75)\n"
                 "            return ('charge', 0.75)\n"
                 "        return d.actions[0]\n")
    inst = shipped("1T3S")
    pol = load_policy(f"{f}:P", inst)
    sim = Simulator(inst, trace=True)
    m = run_episode(sim, pol, 7)
    assert pol.hours and m.charging_sessions == len(pol.hours)
    assert m.charging_time_h == pytest.approx(0.75 * len(pol.hours), abs=1e-9)
