"""Plan: JSON round trip, bad files, predicted totals; PlanFollower: execution and recovery."""
import json

import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.instance import instance_from_json
from etruck_opt.plan import Plan, Step, TruckRoute
from etruck_opt.policies.registry import load_policy
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import follow_plan


def tiny(ports=1, trucks=1):
    # s --1 h, 60 kWh-- c --1.5 h, 90 kWh-- d ; direct s → d: 2 h, 150 kWh (more than the battery)
    net = {"nodes": ["s", "c", "d"], "travel_time_h": [[0, 1.0, 2.0], [1.0, 0, 1.5], [2.0, 1.5, 0]],
           "energy_kwh": [[0, 60.0, 150.0], [60.0, 0, 90.0], [150.0, 90.0, 0]]}
    return instance_from_json({
        "format": "etruck-opt/instance", "version": 1, "name": "tiny", "network": net,
        "chargers": [{"node": "c", "ports": ports, "curve": {"type": "linear", "power_kw": 50.0, "efficiency": 1.0}}],
        "trucks": [{"id": f"T{k}", "battery_kwh": 100.0, "min_energy_kwh": 0.0, "initial_energy_kwh": 100.0,
                    "start": "s", "deliveries": ["d"], "order": "sequential"} for k in range(trucks)],
        "unloading_h": 0.5, "uncertainty": {"enabled": False},
        "decision": {"alpha": 1.0, "require_reachable_charger": False}})


def hand_plan(steps, status="feasible"):
    return Plan(method="hand", status=status, objective=4.0, bound=3.5, gap=0.125, runtime_s=0.01,
                routes=(TruckRoute("T0", tuple(steps)),), instance="tiny", info=(("k", 1),))


GOOD = [Step("drive", "c", 1.0, 40.0, 1.0), Step("charge", "c", 1.0, 90.0, 2.0, target_kwh=90.0),
        Step("drive", "d", 1.5, 0.0, 3.5), Step("unload", "d", 0.5, 0.0, 4.0)]


SAFE = [GOOD[0], Step("charge", "c", 1.1, 95.0, 2.1, target_kwh=95.0), Step("drive", "d", 1.5, 5.0, 3.6),
        Step("unload", "d", 0.5, 5.0, 4.1)]


def follow(inst, plan):
    sim, fol = follow_plan(inst, plan)
    return sim.metrics(), fol


def test_json_round_trip(tmp_path):
    plan = hand_plan(GOOD)
    back = Plan.from_json(json.loads(json.dumps(plan.to_json())))
    assert back == plan
    p = tmp_path / "sub" / "plan.json"
    plan.save(p)
    assert Plan.load(p) == plan
    assert not list(p.parent.glob(".*.tmp"))


def test_infeasible_plan_round_trip():
    plan = Plan(method="milp", status="infeasible", reason="leg s → d too long")
    d = plan.to_json()
    assert d["objective"] is None and d["routes"] == []
    assert Plan.from_json(d) == plan
    assert plan.summary()["status"] == "infeasible"


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(format="x"), "format"),
    (lambda d: d.update(status="great"), "status"),
    (lambda d: d["routes"][0]["steps"][0].update(kind="fly"), "routes[0].steps[0].kind"),
    (lambda d: d["routes"][0]["steps"][1].update(hours="long"), "routes[0].steps[1].hours"),
    (lambda d: d["routes"][0]["steps"][1].update(hours=-1.0), "routes[0].steps[1].hours"),
    (lambda d: d["routes"].append(dict(d["routes"][0])), "routes[1].truck"),
    (lambda d: d.update(objective=float("nan")), "objective"),
])
def test_bad_plan_files_name_the_field(tmp_path, mutate, field):
    d = hand_plan(GOOD).to_json()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d, allow_nan=True))
    with pytest.raises(InstanceError) as ei:
        Plan.load(p)
    assert ei.value.field == field and ei.value.file == str(p)


def test_unreadable_plan_file(tmp_path):
    p = tmp_path / "nope.json"
    with pytest.raises(InstanceError):
        Plan.load(p)
    p.write_text("{not json")
    with pytest.raises(InstanceError) as ei:
        Plan.load(p)
    assert "JSON" in ei.value.reason


def test_predicted_totals():
    tot = hand_plan(GOOD).predicted_totals()
    assert tot == {"routing_time_h": 2.5, "charging_time_h": 1.0, "waiting_time_h": 0.0,
                   "unloading_time_h": 0.5, "total_time_h": 4.0, "charging_sessions": 1}


def test_follower_executes_a_continuous_plan():
    m, fol = follow(tiny(), hand_plan(SAFE))
    assert m.success and fol.deviations == 0
    assert m.total_time_h == pytest.approx(4.1, abs=1e-9)
    assert m.trucks[0].soc_at_finish == pytest.approx(0.05)


def test_follower_tops_up_a_target_that_is_too_low():
    m, fol = follow(tiny(), hand_plan(GOOD))  # target 90 = the need exactly; the check is strict
    assert m.success and fol.deviations == 1
    assert m.total_time_h == pytest.approx(4.0 + 1e-6 / 50.0, abs=1e-7)  # a hair above the need


def test_recovery_shortest_charge_when_the_plan_forgot_to_charge():
    steps = [GOOD[0], GOOD[2], GOOD[3]]  # no charge step: d is not reachable from c
    m, fol = follow(tiny(), hand_plan(steps))
    assert m.success
    assert fol.deviations == 1
    assert m.charging_time_h == pytest.approx(1.0, abs=1e-6)  # R1: exactly what the trip needs


def test_recovery_nearest_charger_when_the_trip_is_impossible():
    steps = [Step("drive", "d", 2.0, -50.0, 2.0), Step("unload", "d", 0.5, 0.0, 2.5)]
    m, fol = follow(tiny(), hand_plan(steps))
    assert m.success
    assert fol.deviations == 2  # R2: drive to c, then R1: charge enough for d
    assert m.total_time_h == pytest.approx(4.0, abs=1e-5)


def test_plan_policy_by_path_and_missing_truck(tmp_path):
    p = tmp_path / "plan.json"
    hand_plan(SAFE).save(p)
    pol = load_policy(f"plan:{p}", tiny(), 0)
    m = run_episode(Simulator(tiny().deterministic()), pol, 0)
    assert m.success and m.plan_deviations == 0
    pol2 = load_policy(f"plan:{p}", tiny(trucks=2), 0)
    with pytest.raises(InstanceError):
        run_episode(Simulator(tiny(trucks=2).deterministic()), pol2, 0)


def test_milp_policy_registered_and_solves():
    inst = tiny(trucks=2)
    pol = load_policy("milp", inst, 0)
    m = run_episode(Simulator(inst.deterministic()), pol, 0)
    assert m.success and m.waiting_time_h == pytest.approx(1.0, abs=1e-5)
    pol2 = load_policy("milp:noports", inst, 0)
    assert pol2.plan.objective == pytest.approx(8.0, abs=1e-5)


def test_replan_policy_runs():
    inst = tiny(trucks=2)
    pol = load_policy("milp-replan", inst, 0)
    m = run_episode(Simulator(inst.deterministic()), pol, 0)
    assert m.success
    # the second truck knows the port is taken until the first one's charge ends: it waits 1 h
    assert m.total_time_h == pytest.approx(9.0, abs=1e-4)


# ---------------------------------------------------------------------------- fingerprints, JSON, text

def test_instance_fingerprint_is_content_not_name_or_place(tmp_path):
    import dataclasses

    from etruck_opt.instance import load_instance, save_instance
    from etruck_opt.plan import instance_fingerprint

    inst = tiny()
    fp = instance_fingerprint(inst)
    assert fp.startswith("sha256:") and len(fp) == 7 + 64
    save_instance(inst, tmp_path / "a" / "copy.json")
    assert instance_fingerprint(load_instance(tmp_path / "a" / "copy.json")) == fp
    assert instance_fingerprint(dataclasses.replace(inst, unloading_h=0.6)) != fp
    assert instance_fingerprint(tiny(ports=2)) != fp
    net = inst.network
    moved = dataclasses.replace(net, energy_kwh=net.energy_kwh * 1.01)
    assert instance_fingerprint(dataclasses.replace(inst, network=moved)) != fp


def test_fingerprint_round_trip_and_bad_value():
    import dataclasses

    plan = dataclasses.replace(hand_plan(GOOD), instance_fingerprint="sha256:" + "0" * 64)
    assert Plan.from_json(json.loads(json.dumps(plan.to_json()))) == plan
    d = plan.to_json()
    del d["instance_fingerprint"]
    assert Plan.from_json(d).instance_fingerprint == ""  # plans written before fingerprints
    with pytest.raises(InstanceError, match="instance_fingerprint"):
        Plan.from_json({**plan.to_json(), "instance_fingerprint": 7})


def test_summary_and_json_hold_no_nan():
    import math

    from etruck_opt.plan import json_safe

    plan = Plan("m", "feasible", objective=math.nan, bound=-math.inf, gap=math.inf, info=(("x", math.nan),))
    assert json.dumps(plan.summary(), allow_nan=False)
    assert json.dumps(plan.to_json(), allow_nan=False)
    assert json_safe({"a": (1.0, math.nan), "b": [math.inf]}) == {"a": [1.0, None], "b": [None]}


def test_routes_text_names_stops_charges_and_times():
    text = hand_plan(GOOD).routes_text({"T0": 100.0})
    lines = text.splitlines()
    assert lines[0] == "T0: 4 steps, starts with 100.0 kWh, finishes at 4.00 h"
    assert lines[1].split()[:3] == ["drive", "to", "c"] and "60 min" in lines[1] and "40.0 kWh on arrival" in lines[1]
    assert "charge at c" in lines[2] and "+50.0 kWh to 90.0 kWh" in lines[2] and "until     2.00 h" in lines[2]
    assert lines[4].split()[:3] == ["unload", "at", "d"] and "30 min" in lines[4]
