"""Instance load / save round trips, network references, defaults."""
from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from etruck_opt.charging import ChargingCurve
from etruck_opt.instance import (
    DecisionSettings,
    Instance,
    RewardWeights,
    instance_to_json,
    load_instance,
    save_instance,
)
from etruck_opt.network import synthetic
from etruck_opt.uncertainty import EnergyNoise, TravelNoise, Uncertainty, UnloadingNoise
from tests.helpers import (
    CALIFORNIA,
    INSTANCES,
    build,
    charger,
    instance_dict,
    line_network,
    shipped,
    truck,
    write_json,
)

SETTINGS = {"1T3S": (1, 3), "5T3S": (5, 3), "10T3S": (10, 3), "30T3S": (30, 3), "50T3S": (50, 3),
            "100T3S": (100, 3), "1T20S": (1, 20)}


def _same_content(a: Instance, b: Instance) -> None:
    assert a.trucks == b.trucks
    assert a.chargers == b.chargers
    assert a.decision == b.decision
    assert a.uncertainty == b.uncertainty
    assert a.unloading_h == b.unloading_h
    assert a.unloading_h_by_node == b.unloading_h_by_node
    assert a.name == b.name
    assert a.network.nodes == b.network.nodes
    assert np.array_equal(a.network.time_h, b.network.time_h, equal_nan=True)
    assert np.array_equal(a.network.energy_kwh, b.network.energy_kwh, equal_nan=True)


# ---------------------------------------------------------------- shipped instances

@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_shipped_instances_load_and_match_paper(name):
    inst = shipped(name)
    n, s = SETTINGS[name]
    assert len(inst.trucks) == n
    assert all(len(t.deliveries) == s for t in inst.trucks)
    assert inst.network.n == 258 and len(inst.chargers) == 25
    assert sum(c.ports for c in inst.chargers) == 209
    for c in inst.chargers:
        assert c.curve == ChargingCurve("cccv", peak_kw=50.0, floor_kw=25.0, efficiency=0.85)
    charger_nodes = {c.node for c in inst.chargers}
    for t in inst.trucks:
        assert t.battery_kwh == 400.0 and t.min_energy_kwh == pytest.approx(20.0)
        assert t.initial_energy_kwh == 400.0
        assert t.start not in charger_nodes
        if name == "1T20S":
            assert t.order == "flexible" and t.end == t.start
        else:
            assert t.order == "sequential" and t.end is None
    assert inst.unloading_h == pytest.approx(0.1 if name == "1T20S" else 0.2)
    raw = json.loads((INSTANCES / f"{name}.json").read_text())
    assert raw["network"] == {"path": "synthetic_network.json"}  # referenced, not copied


# ---------------------------------------------------------------- round trips

def test_round_trip_referenced_network_same_folder(tmp_path):
    src = shipped("10T3S")
    out = tmp_path / "copy.json"
    save_instance(src, out)
    back = load_instance(out)
    _same_content(src, back)
    assert back.network_path == src.network_path


def test_round_trip_referenced_network_other_folder(tmp_path):
    src = shipped("5T3S")
    out = tmp_path / "deep" / "er" / "x.json"
    save_instance(src, out)
    raw = json.loads(out.read_text())
    ref = raw["network"]["path"]
    assert not os.path.isabs(ref), ref  # stays relative
    assert (out.parent / ref).resolve() == (INSTANCES / "synthetic_network.json").resolve()
    back = load_instance(out)
    _same_content(src, back)
    # saving the copy again, elsewhere, still points at the same network file
    out2 = tmp_path / "other" / "y.json"
    save_instance(back, out2)
    ref2 = json.loads(out2.read_text())["network"]["path"]
    assert (out2.parent / ref2).resolve() == (INSTANCES / "synthetic_network.json").resolve()
    _same_content(src, load_instance(out2))


def test_round_trip_after_moving_the_saved_file_with_its_network(tmp_path):
    # a relative reference keeps working when instance and network move together
    net = tmp_path / "a" / "net.json"
    net.parent.mkdir()
    write_json(net, line_network())
    d = instance_dict(network={"path": "net.json"})
    write_json(tmp_path / "a" / "inst.json", d)
    first = load_instance(tmp_path / "a" / "inst.json")
    (tmp_path / "a").rename(tmp_path / "b")
    moved = load_instance(tmp_path / "b" / "inst.json")
    _same_content(first, moved)


def test_round_trip_embedded_network(tmp_path):
    net = line_network()
    net["travel_time_h"][4][0] = None  # a sink-like missing edge, kept as null
    net["energy_kwh"][4][0] = None
    net["distance_km"] = [[abs(i - j) * 40.0 for j in range(5)] for i in range(5)]
    d = instance_dict(network=net, unloading_h_by_node={"n3": 0.5},
                      trucks=[truck("T0", "n0", ["n3", "n4"]), truck("T1", "n1", ["n4", "n3"], order="flexible",
                                                                       end="n1", max_duration_h=30.0)],
                      chargers=[charger("n2", 3), charger("n0", 1, {"type": "linear", "power_kw": 40.0,
                                                                     "efficiency": 0.9})])
    src = build(d, tmp_path / "src.json")
    out = tmp_path / "emb.json"
    save_instance(src, out)
    raw = json.loads(out.read_text())
    assert "nodes" in raw["network"] and "path" not in raw["network"]
    assert raw["network"]["travel_time_h"][4][0] is None
    back = load_instance(out)
    _same_content(src, back)
    assert np.array_equal(back.network.coordinates, src.network.coordinates)
    assert np.array_equal(back.network.distance_km, src.network.distance_km)
    assert back.network_path is None
    assert back.unloading_time_h("n3") == 0.5 and back.unloading_time_h("n4") == 0.2
    # JSON → Instance → JSON is a fixed point
    assert instance_to_json(back, tmp_path) == raw


def test_round_trip_non_default_settings(tmp_path):
    d = instance_dict(
        uncertainty={"enabled": False, "travel": {"cv": 0.3, "clip": [0.9, 2.0]},
                     "energy": {"traffic_coupling": 0.25}, "unloading": {"enabled": True, "floor_h": 0.05}},
        decision={"alpha": 1.5, "charge_durations_h": [0.5, 1, 2.5], "k_chg": 2, "detour_metric": "time",
                  "require_reachable_charger": False, "reward": {"time": 2.0, "delivery": 100.0, "failure": -7.0},
                  "max_time_h": 50.0, "max_steps": 99},
    )
    src = build(d)
    assert src.decision.charge_durations_h == (0.5, 1.0, 2.5)
    assert src.decision.reward == RewardWeights(2.0, 100.0, -7.0)
    assert src.uncertainty.travel.clip == (0.9, 2.0)
    assert src.uncertainty.travel.cv == 0.3
    assert src.uncertainty.energy.traffic_coupling == 0.25
    assert src.uncertainty.unloading.enabled and src.uncertainty.unloading.floor_h == 0.05
    assert src.max_steps == 99
    out = tmp_path / "x.json"
    save_instance(src, out)
    _same_content(src, load_instance(out))


def test_synthetic_reference(tmp_path):
    d = instance_dict(network={"synthetic": {"seed": 0}},
                      chargers=[charger("c00", 2)], trucks=[truck("T0", "n000", ["n001", "n002"])])
    p = write_json(tmp_path / "syn.json", d)
    inst = load_instance(p)
    assert inst.network is synthetic(0)  # cached per process
    assert inst.network.n == 258
    assert inst.network_path == "synthetic:0"
    out = tmp_path / "sub" / "syn2.json"
    save_instance(inst, out)
    assert json.loads(out.read_text())["network"] == {"synthetic": {"seed": 0}}
    _same_content(inst, load_instance(out))
    # the shipped network file is the synthetic network of seed 0
    shipped_net = shipped("1T3S").network
    assert shipped_net.nodes == inst.network.nodes
    assert np.allclose(shipped_net.time_h, inst.network.time_h, equal_nan=True)


def test_absolute_network_path(tmp_path):
    d = instance_dict(network={"path": str((INSTANCES / "synthetic_network.json").resolve())},
                      chargers=[charger("c00", 2)], trucks=[truck("T0", "n000", ["n001"])])
    inst = load_instance(write_json(tmp_path / "abs.json", d))
    assert inst.network.n == 258
    assert inst.network is shipped("1T3S").network  # one copy per process


@pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data absent")
def test_california_directory_reference(tmp_path):
    from etruck_opt.network import resolve_network

    net, _ = resolve_network(str(CALIFORNIA))
    cands = [n for n in net.nodes if n not in {s for s, _, _ in net.stations}]
    d = instance_dict(network={"path": os.path.relpath(CALIFORNIA, tmp_path)},
                      chargers=[charger(net.stations[0][0], net.stations[0][1])],
                      trucks=[truck("T0", cands[0], cands[1:3])])
    inst = load_instance(write_json(tmp_path / "cal.json", d))
    assert inst.network.n == 258
    out = tmp_path / "x" / "cal2.json"
    save_instance(inst, out)
    ref = json.loads(out.read_text())["network"]["path"]
    assert not os.path.isabs(ref)
    assert (out.parent / ref).resolve() == CALIFORNIA.resolve()


# ---------------------------------------------------------------- defaults

def test_defaults(tmp_path):
    d = {
        "format": "etruck-opt/instance", "version": 1,
        "network": line_network(),
        "chargers": [{"node": "n2", "ports": 2, "curve": {"type": "cccv"}}],
        "trucks": [{"id": "A", "battery_kwh": 300.0, "start": "n0", "deliveries": ["n3", "n4"]},
                   {"id": "B", "battery_kwh": 300.0, "start": "n1", "deliveries": []}],
    }
    inst = load_instance(write_json(tmp_path / "minimal.json", d))
    assert inst.name == "minimal"  # file stem
    t = inst.trucks[0]
    assert t.min_energy_kwh == pytest.approx(15.0)  # 5 % of capacity
    assert t.initial_energy_kwh == 300.0
    assert t.order == "sequential" and t.end is None and t.max_duration_h is None
    assert t.deliveries == ("n3", "n4")
    assert inst.chargers[0].curve == ChargingCurve("cccv", peak_kw=50.0, floor_kw=25.0, efficiency=0.85)
    assert inst.unloading_h == 0.2 and inst.unloading_h_by_node == ()
    assert inst.uncertainty == Uncertainty()
    u = inst.uncertainty
    assert u.enabled
    assert u.travel == TravelNoise(0.15, 2.0, 1.0, (0.85, 2.5), ((7.0, 9.0), (17.0, 19.0)))
    assert u.energy == EnergyNoise(0.5, 0.05, (0.90, 1.20))
    assert u.unloading == UnloadingNoise(False, 0.2, 1.5, (9.0, 17.0), 0.25, (0.75, 1.5), 0.1)
    dec = inst.decision
    assert dec == DecisionSettings()
    assert dec.alpha == 1.2 and dec.k_chg == 5 and dec.detour_metric == "energy"
    assert dec.charge_durations_h == tuple(float(h) for h in range(1, 13))
    assert dec.require_reachable_charger is True
    assert dec.reward == RewardWeights(1.0, 500.0, -1000.0)
    assert dec.max_time_h == 200.0 and dec.max_steps is None
    assert inst.max_stops == 2
    assert inst.max_steps == math.ceil(2 * 2 * 7.5)


def test_max_steps_default_formula():
    assert shipped("10T3S").max_steps == 225  # trucks × stops × 7.5
    assert shipped("1T20S").max_steps == 150
    inst = build(instance_dict(trucks=[truck("T0", "n0", [])]))
    assert inst.max_steps == 8  # ceil(1 × max(0, 1) × 7.5)


def test_instances_are_frozen_and_deterministic_copy():
    inst = shipped("1T3S")
    with pytest.raises(dataclasses.FrozenInstanceError):
        inst.name = "x"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        inst.trucks[0].battery_kwh = 1.0  # type: ignore[misc]
    det = inst.deterministic()
    assert not det.uncertainty.enabled and inst.uncertainty.enabled
    assert det.trucks == inst.trucks and det.uncertainty.travel == inst.uncertainty.travel
    assert not inst.network.time_h.flags.writeable  # shared matrices cannot be mutated


def test_load_accepts_str_and_pathlike(tmp_path):
    p = write_json(tmp_path / "s.json", instance_dict())
    assert load_instance(str(p)).trucks == load_instance(Path(p)).trucks


def test_save_is_valid_json_and_validates(tmp_path):
    import subprocess
    import sys

    src = shipped("1T20S")
    out = tmp_path / "z.json"
    save_instance(src, out)
    json.loads(out.read_text())
    r = subprocess.run([sys.executable, "-m", "etruck_opt.cli", "validate", str(out)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "ok" in r.stdout
