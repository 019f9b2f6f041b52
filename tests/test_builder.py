"""The Python builder (`etruck_opt.builder.Model`): the instance it builds equals the JSON it mirrors,
coordinates become great-circle matrices, bad input is one InstanceError, and `solve()` returns a
result whose feasibility, cost, routes and text are the plan's."""
from __future__ import annotations

import math

import numpy as np
import pytest

from etruck_opt.builder import Model, great_circle_km
from etruck_opt.charging import ChargingCurve
from etruck_opt.errors import InstanceError, SolverError
from etruck_opt.instance import instance_from_json, instance_to_json

NODES = ["D", "C1", "C2", "C3", "S"]
TIME = [[0, 1.0, 1.5, 2.0, 0.8], [1.1, 0, 0.7, 1.2, 0.6], [1.4, 0.8, 0, 0.9, 0.5], [2.1, 1.2, 1.0, 0, 1.1],
        [0.8, 0.5, 0.6, 1.0, 0]]
DIST = [[60 * x for x in row] for row in TIME]
ENERGY = [[1.1 * x for x in row] for row in DIST]
ENERGY[1][2] = -5.0  # downhill: an explicit energy overrides kWh/km × km
COORDS = [[4.0, 52.0], [4.5, 52.1], [4.7, 51.9], [5.0, 52.3], [4.4, 51.95]]

MIRRORED = {
    "format": "etruck-opt/instance", "version": 1, "name": "mirror",
    "network": {"nodes": NODES, "travel_time_h": TIME, "energy_kwh": ENERGY, "distance_km": DIST,
                "coordinates": COORDS},
    "chargers": [{"node": "S", "ports": 2, "curve": {"type": "linear", "power_kw": 120.0, "efficiency": 0.9}}],
    "trucks": [
        {"id": "T1", "battery_kwh": 300.0, "min_energy_kwh": 30.0, "initial_energy_kwh": 270.0, "start": "D",
         "deliveries": ["C2", "C1"], "order": "sequential", "end": "D", "max_duration_h": None},
        {"id": "T2", "battery_kwh": 250.0, "min_energy_kwh": 12.5, "initial_energy_kwh": 250.0, "start": "D",
         "deliveries": [], "order": "sequential", "end": None, "max_duration_h": 9.0},
    ],
    "unloading_h": 0.3,
    "unloading_h_by_node": {"C1": 0.5},
    "uncertainty": {"enabled": False},
    "deliveries_pool": ["C3"],
    "fleet": {"max_trucks": 2, "start": "D", "end": "D", "battery_kwh": 200.0, "min_energy_kwh": 20.0,
              "initial_energy_kwh": 200.0, "max_duration_h": None},
}


def mirror_model() -> Model:
    m = Model("mirror", unloading_h=0.3, uncertainty=False)
    d = m.add_depot("D", lat=52.0, lon=4.0)
    m.add_customer("C1", lat=52.1, lon=4.5, service_h=0.5)
    m.add_customer("C2", lat=51.9, lon=4.7)
    m.add_customer("C3", lat=52.3, lon=5.0)
    m.add_charger("S", lat=51.95, lon=4.4, ports=2, curve=ChargingCurve("linear", power_kw=120.0, efficiency=0.9))
    m.add_truck("T1", battery_kwh=300, kwh_per_km=1.1, deliveries=["C2", "C1"], end=d, min_soc=0.1, initial_soc=0.9)
    m.add_truck("T2", battery_kwh=250, kwh_per_km=1.1, max_duration_h=9)
    m.set_fleet(battery_kwh=200, kwh_per_km=1.1, max_trucks=2, end=d, min_soc=0.1)
    for i, u in enumerate(NODES):
        for j, v in enumerate(NODES):
            if i != j:
                m.add_edge(u, v, time_h=TIME[i][j], distance_km=DIST[i][j])
    m.add_edge("C1", "C2", energy_kwh=-5.0)
    return m


def test_the_builder_makes_the_instance_of_the_json_it_mirrors():
    built = mirror_model().data()
    assert instance_to_json(built) == instance_to_json(instance_from_json(MIRRORED, "mirror.json"))
    assert built.deliveries_pool == ("C3",) and dict(built.fleet)["max_trucks"] == 2


def test_coordinates_give_great_circle_matrices():
    m = Model("gc", speed_kmh=50.0, road_factor=1.25)
    m.add_depot("D", 0.0, 0.0)
    m.add_customer("A", 0.0, 1.0)
    m.add_customer("B", 1.0, 1.0)
    m.add_truck("T", battery_kwh=500, kwh_per_km=1.3, deliveries=["A", "B"])
    m.add_edge("A", "B", time_h=3.0)  # a slow road: its time only
    net = m.data().network
    km = 1.25 * 2 * math.pi * 6371.0088 / 360
    assert net.distance_km[0, 1] == pytest.approx(km)
    assert net.time_h[0, 1] == pytest.approx(km / 50.0)
    assert net.energy_kwh[0, 1] == pytest.approx(1.3 * km)
    assert net.time_h[1, 2] == 3.0 and net.energy_kwh[1, 2] == pytest.approx(1.3 * net.distance_km[1, 2])
    assert np.allclose(net.coordinates, [[0, 0], [1, 0], [1, 1]])
    d = great_circle_km(np.array([0.0, 0.0]), np.array([0.0, 180.0]))
    assert d[0, 1] == pytest.approx(math.pi * 6371.0088)


def small(battery: float = 300.0) -> Model:
    m = Model("small", uncertainty=False)
    m.add_depot("D", 52.0, 4.0)
    m.add_customer("A", 52.3, 4.4, service_h=0.25)
    m.add_customer("B", 52.1, 4.9)
    m.add_customer("C", 51.8, 4.6)
    m.add_charger("S", 52.15, 4.55, ports=1, power_kw=150)
    m.add_truck("T1", battery_kwh=battery, kwh_per_km=1.2, deliveries=["A", "B"], order="flexible", end="D")
    m.set_fleet(battery_kwh=battery, kwh_per_km=1.2, max_trucks=1, end="D")
    return m


@pytest.mark.parametrize("change,field,words", [
    (lambda m: m.add_truck("T2", battery_kwh=300, kwh_per_km=1.4), "trucks['T2'].kwh_per_km", "one energy matrix"),
    (lambda m: m.add_truck("T2", battery_kwh=300, deliveries=["A"]), "trucks['T2'].deliveries[0]", "already"),
    (lambda m: m.add_truck("T2", battery_kwh=300, deliveries=["S"]), "trucks['T2'].deliveries[0]", "a charger"),
    (lambda m: m.add_truck("T2", battery_kwh=300, deliveries=["Z"]), "trucks['T2'].deliveries[0]", "not a node"),
    (lambda m: m.add_truck("T2", battery_kwh=300, start="Q"), "trucks['T2'].start", "not a node"),
    (lambda m: m.add_customer("A", 1.0, 1.0), "nodes['A'].id", "a second node"),
    (lambda m: m.add_customer("Z", 95.0, 1.0), "nodes['Z'].lat", "[-90, 90]"),
    (lambda m: m.add_charger("S2", 52.0, 4.1, ports=0, power_kw=50), "nodes['S2'].ports", "≥ 1"),
    (lambda m: m.add_edge("A", "Q", time_h=1.0), "edges['A' → 'Q']", "not a node"),
    (lambda m: m.add_edge("A", "B", time_h=-1.0), "edges['A' → 'B'].time_h", "> 0"),
    (lambda m: m.add_depot("D2"), "trucks['T1'].start", "2 depots"),
    (lambda m: m.add_truck("T2", battery_kwh=300, kwh_per_km=1.2, min_soc=1.5), "trucks['T2'].min_soc", "[0, 1]"),
])
def test_bad_input_is_one_instance_error(change, field, words):
    m = small()
    with pytest.raises(InstanceError) as e:
        change(m)
        m.data()
    assert e.value.file == "Model('small')" and e.value.field == field and words in e.value.reason


def test_a_customer_nobody_serves_is_an_error_without_a_fleet():
    m = Model("nofleet")
    m.add_depot("D", 0.0, 0.0)
    m.add_customer("A", 0.0, 0.5)
    m.add_truck("T", battery_kwh=300, kwh_per_km=1.0)
    with pytest.raises(InstanceError, match="delivery of no truck"):
        m.data()


def test_solve_returns_the_plan_as_a_result():
    m = small(battery=200.0)  # T1 must charge at S
    r = m.solve("nn2opt+", time_limit=5)
    assert r.is_feasible() and r.plan.status == "feasible"
    assert r.cost() == pytest.approx(r.plan.predicted_totals()["total_time_h"])
    routes = {x.truck: x for x in r.routes}
    assert set(routes["T1"].deliveries) == {"A", "B"} and routes["V0"].deliveries == ("C",)
    (charge,) = routes["T1"].charges
    step = next(s for s in r.plan.routes[0].steps if s.kind == "charge")
    assert charge.node == "S" and charge.charge_h == pytest.approx(step.hours) and charge.charged_kwh > 10
    assert charge.energy_out_kwh == pytest.approx(step.energy_after_kwh)
    for x in r.routes:
        assert x.stops[0].node == "D" and x.stops[0].arrive_h == 0.0 and x.stops[-1].node == "D"
        assert x.finish_h == pytest.approx(x.stops[-1].depart_h)
    text = str(r)
    assert text.startswith("nn2opt+ on small: feasible, cost ") and "T1:" in text and "V0:" in text
    runs = r.simulate(scenarios=2, seed=3)
    assert list(runs["scenario"]) == [3, 4]
    assert (runs["deliveries"] == 3).all() and (runs["success"] == 1.0).all()  # the pool's route included


def test_an_infeasible_plan_costs_infinity():
    r = small(battery=60.0).solve("nn2opt+", time_limit=5)
    assert not r.is_feasible() and r.cost() == math.inf
    assert r.plan.status == "infeasible" and "infeasible" in str(r)
    with pytest.raises(SolverError):
        r.simulate(1)
