"""E-VRP-NL importer: reads the shared benchmark at run time (skipped when it is absent)."""
import json
import math

import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.importers.evrpnl import (
    EvrpnlData,
    evrpnl_instance,
    read_bks,
    read_bks_routes,
    read_evrpnl,
)
from tests.helpers import SHARED

DATA = SHARED / "benchmarks" / "evrpnl"
INSTANCES = DATA / "instances"

pytestmark = pytest.mark.skipif(not INSTANCES.is_dir(), reason=f"E-VRP-NL benchmark not found at {DATA}")


def _xml_files():
    return sorted(INSTANCES.glob("*.xml")) if INSTANCES.is_dir() else []


@pytest.fixture(scope="module")
def small() -> EvrpnlData:
    return read_evrpnl(INSTANCES / "tc0c10s2cf1.xml")


def test_reads_every_xml():
    files = _xml_files()
    assert files, "no XML instance found"
    for f in files:
        data = read_evrpnl(f)
        assert data.name == f.stem
        assert len(data.node_ids) == len(data.node_types) == len(data.coordinates)
        assert data.node_types.count(0) == 1
        assert set(data.service_time_h) == set(data.customers)
        assert set(data.cs_type) == set(data.stations)
        assert all(kind in data.charging_functions for kind in data.cs_type.values())


def test_small_instance_facts(small):
    assert small.name == "tc0c10s2cf1"
    assert len(small.customers) == 10
    assert len(small.stations) == 2
    assert small.battery_kwh == pytest.approx(16.0)
    assert small.consumption_kwh_per_km == pytest.approx(0.125)
    assert small.speed_kmh == pytest.approx(40.0)
    assert small.max_travel_time_h == pytest.approx(10.0)
    assert small.depot == 0
    assert small.cs_type == {11: "fast", 12: "fast"}
    assert small.service_time_h[1] == pytest.approx(0.5)


def test_breakpoints_increasing_and_concave():
    for f in _xml_files():
        data = read_evrpnl(f)
        for kind, points in data.charging_functions.items():
            assert points[0] == (0.0, 0.0), (f.name, kind)
            assert points[-1][1] == pytest.approx(data.battery_kwh)
            slopes = []
            for (t0, b0), (t1, b1) in zip(points, points[1:]):
                assert t1 > t0 and b1 > b0, (f.name, kind)
                slopes.append((b1 - b0) / (t1 - t0))
            assert all(s1 <= s0 for s0, s1 in zip(slopes, slopes[1:])), (f.name, kind, slopes)


def test_published_routes_drive_time_lower_bound():
    rows = read_bks_routes(DATA)
    assert rows
    cache: dict[str, dict] = {}
    for row in rows:
        name = row["instance"]
        if name not in cache:
            cache[name] = evrpnl_instance(read_evrpnl(INSTANCES / f"{name}.xml"), None, "sequential")
        net = cache[name]["network"]
        index = {n: i for i, n in enumerate(net["nodes"])}
        tt = net["travel_time_h"]
        path = ["0"] + [str(c) for c in row["customers"]] + ["0"]
        drive = sum(tt[index[a]][index[b]] for a, b in zip(path, path[1:]))
        assert drive <= row["drive_h"] + 1e-6, (name, row["route"], drive, row["drive_h"])
        if row["n_charges"] == 0:
            assert drive == pytest.approx(row["drive_h"], abs=1e-6)


def test_bks_table():
    bks = read_bks(DATA)
    assert bks["tc0c10s2cf1"] == pytest.approx(19.753119)
    rows = read_bks_routes(DATA)
    assert {r["instance"] for r in rows} == set(bks)
    for name, total in bks.items():
        obj = sum(r["obj_h"] for r in rows if r["instance"] == name)
        assert obj == pytest.approx(total, abs=1e-4)
    first = rows[0]
    assert isinstance(first["customers"], list) and all(isinstance(c, int) for c in first["customers"])
    assert isinstance(first["drive_h"], float)


def test_route_with_non_customer_raises(small):
    with pytest.raises(InstanceError) as exc:
        evrpnl_instance(small, [[1, 2], [17]], "sequential")
    assert exc.value.field == "route"
    assert "17" in exc.value.reason and "tc0c10s2cf1" in exc.value.reason
    with pytest.raises(InstanceError):
        evrpnl_instance(small, [[1, 11]], "flexible")  # a station, not a customer
    with pytest.raises(InstanceError):
        evrpnl_instance(small, [[0, 1]], "flexible")  # the depot
    with pytest.raises(InstanceError):
        evrpnl_instance(small, [[1, 2], [2]], "flexible")  # customer twice


def test_malformed_xml_raises(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<instance><network><nodes>", encoding="utf-8")
    with pytest.raises(InstanceError) as exc:
        read_evrpnl(bad)
    assert exc.value.file == str(bad)

    with pytest.raises(InstanceError) as exc:
        read_evrpnl(tmp_path / "missing.xml")
    assert exc.value.field == "file"

    text = (INSTANCES / "tc0c10s2cf1.xml").read_text(encoding="utf-8")
    no_tag = tmp_path / "no_tag.xml"
    no_tag.write_text(text.replace("<max_travel_time>10</max_travel_time>", ""), encoding="utf-8")
    with pytest.raises(InstanceError) as exc:
        read_evrpnl(no_tag)
    assert exc.value.field == "fleet/vehicle_profile/max_travel_time"

    nan = tmp_path / "nan.xml"
    nan.write_text(text.replace("<speed_factor>40</speed_factor>", "<speed_factor>fast</speed_factor>"),
                   encoding="utf-8")
    with pytest.raises(InstanceError) as exc:
        read_evrpnl(nan)
    assert exc.value.field == "fleet/vehicle_profile/speed_factor"


def test_instance_dict(small):
    inst = evrpnl_instance(small, [[2, 5, 9, 7], [1, 3, 4, 8], [6, 10]], "sequential")
    json.dumps(inst, allow_nan=False)
    net = inst["network"]
    assert net["nodes"] == [str(i) for i in range(13)]
    for key in ("travel_time_h", "energy_kwh", "distance_km", ):
        assert len(net[key]) == 13 and all(len(row) == 13 for row in net[key])
    assert len(net["coordinates"]) == 13
    d01 = math.hypot(77.59 - 12.44, 78.35 - 47.61)
    assert net["distance_km"][0][1] == pytest.approx(d01, rel=1e-15)
    assert net["travel_time_h"][0][1] == pytest.approx(d01 / 40.0, rel=1e-15)
    assert net["energy_kwh"][0][1] == pytest.approx(d01 * 0.125, rel=1e-15)
    assert all(net["distance_km"][i][i] == 0.0 for i in range(13))

    assert [c["node"] for c in inst["chargers"]] == ["11", "12"]
    assert all(c["ports"] == 3 for c in inst["chargers"])
    assert inst["chargers"][0]["curve"]["breakpoints"][0] == [0.0, 0.0]
    assert inst["chargers"][0]["curve"]["breakpoints"][-1][1] == pytest.approx(16.0)

    assert [t["id"] for t in inst["trucks"]] == ["R0", "R1", "R2"]
    t0 = inst["trucks"][0]
    assert t0["deliveries"] == ["2", "5", "9", "7"]
    assert t0["order"] == "sequential" and t0["start"] == "0" and t0["end"] == "0"
    assert t0["initial_energy_kwh"] == t0["battery_kwh"] == pytest.approx(16.0)
    assert t0["max_duration_h"] == pytest.approx(10.0)
    assert inst["unloading_h"] == 0.0
    assert inst["unloading_h_by_node"] == {str(c): 0.5 for c in range(1, 11)}
    assert inst["uncertainty"] == {"enabled": False}
    assert inst["decision"] == {"alpha": 1.0, "k_chg": 2, "require_reachable_charger": False}
    assert "deliveries_pool" not in inst and "fleet" not in inst

    flex = evrpnl_instance(small, [[6, 10]], "flexible", name="custom")
    assert flex["name"] == "custom" and flex["trucks"][0]["order"] == "flexible"
    assert flex["chargers"][0]["ports"] == 1


def test_full_problem_dict(small):
    inst = evrpnl_instance(small, None, "flexible")
    json.dumps(inst, allow_nan=False)
    assert inst["trucks"] == []
    assert inst["deliveries_pool"] == [str(c) for c in range(1, 11)]
    assert inst["fleet"] == {"max_trucks": None, "start": "0", "end": "0", "max_duration_h": 10.0,
                             "battery_kwh": 16.0, "min_energy_kwh": 0.0}
    assert all(c["ports"] == 1 for c in inst["chargers"])
    assert len(inst["network"]["travel_time_h"]) == 13


def test_bad_mode(small):
    with pytest.raises(InstanceError):
        evrpnl_instance(small, [[1]], "random")
