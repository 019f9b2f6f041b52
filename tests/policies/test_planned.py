"""Planners as policies: solve, then follow, in the same simulator as every other method."""
import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.instance import load_instance
from etruck_opt.policies import load_policy
from etruck_opt.policies.registry import policy_names
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import ROOT


def test_every_planner_is_a_policy():
    names = set(policy_names())
    assert {"milp", "milp-replan", "nn2opt", "nn2opt+", "ortools", "construct", "hgs"} <= names


@pytest.mark.parametrize("method", ["nn2opt+", "ortools", "hgs"])
def test_planner_policy_follows_its_plan_without_deviation(method):
    inst = load_instance(ROOT / "instances" / "1T3S.json").deterministic()
    policy = load_policy(f"{method}:time_limit=3", inst, 0)
    m = run_episode(Simulator(inst), policy, 0)
    assert m.success and m.plan_deviations == 0
    predicted = policy.plan.predicted_totals()
    assert m.total_time_h == pytest.approx(predicted["total_time_h"], rel=1e-6)


def test_planner_policy_bad_option():
    inst = load_instance(ROOT / "instances" / "1T3S.json")
    with pytest.raises(InstanceError):
        load_policy("ortools:gap=3", inst, 0)
