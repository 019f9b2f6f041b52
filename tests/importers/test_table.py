"""`etruck import table`: a CSV of nodes and a CSV of trucks (and optional matrices) become a valid
instance; every bad row is exit 2 and one stderr line naming the file, the row and the column."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from etruck_opt.cli import main
from etruck_opt.errors import InstanceError
from etruck_opt.importers.table import table_model
from etruck_opt.instance import load_instance
from tests.cli.commands import etruck, ok
from tests.helpers import ROOT

NODES = """id,kind,lat,lon,service_h,ports,power_kw,truck,order
D,depot,0.0,0.0,,,,,
A,customer,0.0,1.0,0.5,,,T1,2
B,customer,1.0,1.0,,,,T1,1
C,customer,1.0,0.0,0.25,,,T2,
E,customer,0.5,0.2,,,,T2,
P,customer,-0.5,0.5,,,,,
S,charger,0.5,0.5,,2,100,,
"""
TRUCKS = """id,battery_kwh,kwh_per_km,min_soc,initial_soc,start,end,max_duration_h
T1,400,1.2,0.1,0.9,D,D,
T2,300,1.2,,,,,
T3,350,1.2,0.1,1.0,D,D,12
"""
KM_PER_DEGREE = 2 * math.pi * 6371.0088 / 360  # along a meridian or the equator


def write(tmp: Path, nodes: str = NODES, trucks: str = TRUCKS) -> tuple[Path, Path]:
    n, t = tmp / "nodes.csv", tmp / "trucks.csv"
    n.write_text(nodes)
    t.write_text(trucks)
    return n, t


def test_round_trip_through_the_cli(tmp_path):
    n, t = write(tmp_path)
    out = tmp_path / "inst.json"
    r = ok(etruck("import", "table", str(n), "--trucks", str(t), "-o", str(out)))
    assert "1 depot, 5 customers, 1 charger, 2 trucks, 1 pooled delivery for up to 1 pool truck" in r.stderr
    ok(etruck("validate", str(out)))
    d = json.loads(out.read_text())
    inst = load_instance(out)
    net = inst.network
    assert net.nodes == ("D", "A", "B", "C", "E", "P", "S")
    i = net.index
    # great-circle × 1.3, time at 60 km/h, energy 1.2 kWh/km
    km = 1.3 * KM_PER_DEGREE
    assert net.distance_km[i["D"], i["A"]] == pytest.approx(km, rel=1e-9)
    assert net.time_h[i["D"], i["A"]] == pytest.approx(km / 60.0, rel=1e-9)
    assert net.energy_kwh[i["A"], i["B"]] == pytest.approx(1.2 * km, rel=1e-9)
    assert np.allclose(net.coordinates[i["A"]], [1.0, 0.0])  # [lon, lat]
    t1, t2 = inst.trucks
    assert (t1.id, t1.deliveries, t1.order) == ("T1", ("B", "A"), "sequential")  # sorted by `order`
    assert (t1.min_energy_kwh, t1.initial_energy_kwh, t1.end) == (40.0, 360.0, "D")
    assert (t2.deliveries, t2.order, t2.start, t2.end) == (("C", "E"), "flexible", "D", None)
    assert (t2.min_energy_kwh, t2.initial_energy_kwh) == (15.0, 300.0)  # defaults: 5 % and full
    assert inst.deliveries_pool == ("P",)
    assert d["fleet"] == {"max_trucks": 1, "start": "D", "end": "D", "battery_kwh": 350.0, "min_energy_kwh": 35.0,
                          "initial_energy_kwh": 350.0, "max_duration_h": 12.0}
    (s,) = inst.chargers
    assert (s.node, s.ports, s.curve.kind, s.curve.peak_kw, s.curve.floor_kw) == ("S", 2, "cccv", 100.0, 50.0)
    assert dict(inst.unloading_h_by_node) == {"A": 0.5, "C": 0.25}
    assert inst.name == "inst"


def test_trucks_without_customers_stay_trucks_when_nothing_is_pooled(tmp_path):
    nodes = NODES.replace("P,customer,-0.5,0.5,,,,,", "P,customer,-0.5,0.5,,,,T1,3")
    inst = table_model(*write(tmp_path, nodes)).data()
    assert [t.id for t in inst.trucks] == ["T1", "T2", "T3"] and inst.trucks[2].deliveries == ()
    assert inst.deliveries_pool == () and inst.fleet == ()


def matrix_csv(path: Path, ids: list[str], a: np.ndarray, order: list[int] | None = None) -> Path:
    order = order if order is not None else list(range(len(ids)))
    lines = ["," + ",".join(ids[j] for j in order)]
    lines += [ids[i] + "," + ",".join("" if np.isnan(a[i, j]) else f"{a[i, j]:.6f}" for j in order) for i in order]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_matrices_replace_the_great_circle(tmp_path):
    n, t = write(tmp_path)
    ids = ["D", "A", "B", "C", "E", "P", "S"]
    rng = np.random.default_rng(0)
    dist = rng.uniform(20, 80, (7, 7))
    np.fill_diagonal(dist, 0)
    dur = dist / 50.0
    dur[5, 6] = dist[5, 6] = np.nan  # no road P → S (OSRM: null)
    order = [6, 3, 0, 1, 5, 2, 4]  # the labelled tables may list the nodes in any order
    inst = table_model(n, t, durations_h=matrix_csv(tmp_path / "dur.csv", ids, dur, order),
                       distances_km=matrix_csv(tmp_path / "dist.csv", ids, dist, order)).data()
    net = inst.network
    assert np.allclose(net.time_h, dur, equal_nan=True, atol=1e-6)
    assert np.allclose(net.distance_km, dist, equal_nan=True, atol=1e-6)
    assert np.allclose(net.energy_kwh, 1.2 * dist, equal_nan=True, atol=1e-5)
    # only distances: times at --speed-kmh; a bare table (no labels) is in NODES.csv order
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(",".join(f"{x:.6f}" for x in row) for row in np.nan_to_num(dist, nan=40.0)) + "\n")
    inst = table_model(n, t, distances_km=bare, speed_kmh=80.0).data()
    assert inst.network.time_h[2, 3] == pytest.approx(dist[2, 3] / 80.0, abs=1e-6)


def cli_error(capsys, argv: list[str]) -> str:
    """Run `etruck ARGV` in-process; assert exit 2 and one stderr line; return that line."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    return err[0]


BAD_NODES = [  # (old text, new text, row, column, words of the reason)
    ("A,customer,0.0,1.0", "A,customer,0.0,x1", 3, "lon", "not a number"),
    ("A,customer,0.0,1.0", "A,customer,0.0,190", 3, "lon", "≤ 180"),
    ("A,customer,0.0,1.0", "A,customer,,1.0", 3, "lat", "empty"),
    ("B,customer", "B,custmer", 4, "kind", "must be depot, customer or charger"),
    ("C,customer,1.0,0.0", "A,customer,1.0,0.0", 5, "id", "also the id of row 3"),
    ("C,customer,1.0,0.0,0.25,,,T2", "C,customer,1.0,0.0,-1,,,T2", 5, "service_h", "≥ 0"),
    ("C,customer,1.0,0.0,0.25,,,T2", "C,customer,1.0,0.0,0.25,,,T9", 5, "truck", "not an id of"),
    ("B,customer,1.0,1.0,,,,T1,1", "B,customer,1.0,1.0,,,,T1,2", 4, "order", "also the order of row 3"),
    ("B,customer,1.0,1.0,,,,T1,1", "B,customer,1.0,1.0,,,,T1,", 4, "order", "empty while other customers"),
    ("B,customer,1.0,1.0,,,,T1,1", "B,customer,1.0,1.0,,,,T1,one", 4, "order", "not an integer"),
    ("P,customer,-0.5,0.5,,,,,", "P,customer,-0.5,0.5,,,,,4", 7, "order", "no truck"),
    ("S,charger,0.5,0.5,,2,100", "S,charger,0.5,0.5,,0,100", 8, "ports", "≥ 1"),
    ("S,charger,0.5,0.5,,2,100", "S,charger,0.5,0.5,,2,", 8, "power_kw", "empty"),
    ("S,charger,0.5,0.5,,2,100", "S,charger,0.5,0.5,1,2,100", 8, "service_h", "only customers"),
    ("D,depot,0.0,0.0,,,,,", "D,depot,0.0,0.0,,3,,,", 2, "ports", "only chargers"),
    ("E,customer,0.5,0.2", "E,customer,1.0,0.0", 6, "lat", "the same place as row 5"),
    ("E,customer,0.5,0.2,,,,T2,", "E,customer,0.5,0.2,,,,T2,,", 6, "10", "10 cells but the header has 9"),
]


@pytest.mark.parametrize("old,new,row,column,words", BAD_NODES, ids=[f"{b[3]}-{b[4][:12]}" for b in BAD_NODES])
def test_bad_node_row(tmp_path, capsys, old, new, row, column, words):
    assert old in NODES
    n, t = write(tmp_path, NODES.replace(old, new))
    line = cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "-o", str(tmp_path / "o.json")])
    assert line.startswith(f"{n}: row {row}, column {column}: "), line
    assert words in line
    assert not (tmp_path / "o.json").exists()


BAD_TRUCKS = [
    ("T2,300,1.2", "T2,300,1.4", 3, "kwh_per_km", "one energy matrix for every truck"),
    ("T2,300,1.2", "T2,abc,1.2", 3, "battery_kwh", "not a number"),
    ("T2,300,1.2", "T2,0,1.2", 3, "battery_kwh", "> 0"),
    ("T2,300,1.2", "T1,300,1.2", 3, "id", "also the id of row 2"),
    ("T1,400,1.2,0.1,0.9", "T1,400,1.2,1.0,0.9", 2, "min_soc", "< 1"),
    ("T1,400,1.2,0.1,0.9", "T1,400,1.2,0.1,0.05", 2, "initial_soc", "below the minimum SoC"),
    ("T1,400,1.2,0.1,0.9,D", "T1,400,1.2,0.1,0.9,X", 2, "start", "not an id of"),
    ("T3,350,1.2,0.1,1.0,D,D,12", "T3,350,1.2,0.1,1.0,D,D,-2", 4, "max_duration_h", "> 0"),
]


@pytest.mark.parametrize("old,new,row,column,words", BAD_TRUCKS, ids=[b[3] for b in BAD_TRUCKS])
def test_bad_truck_row(tmp_path, capsys, old, new, row, column, words):
    assert old in TRUCKS
    n, t = write(tmp_path, trucks=TRUCKS.replace(old, new))
    line = cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "-o", str(tmp_path / "o.json")])
    assert line.startswith(f"{t}: row {row}, column {column}: "), line
    assert words in line


def test_pool_trucks_must_be_alike_and_exist(tmp_path):
    trucks = TRUCKS + "T4,300,1.2,0.1,1.0,D,D,12\n"
    n, t = write(tmp_path, trucks=trucks)
    with pytest.raises(InstanceError) as e:
        table_model(n, t)
    assert (e.value.file, e.value.field) == (str(t), "row 5, column battery_kwh")
    assert "serve the pool and must be alike" in e.value.reason
    n, t = write(tmp_path, trucks=TRUCKS.replace("T3,350,1.2,0.1,1.0,D,D,12\n", ""))
    with pytest.raises(InstanceError) as e:
        table_model(n, t)
    assert (e.value.file, e.value.field) == (str(n), "row 7, column truck")
    assert "add a truck with no customers" in e.value.reason


def test_bad_headers_and_files(tmp_path, capsys):
    n, t = write(tmp_path, NODES.replace("service_h", "servce_h"))
    line = cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "-o", str(tmp_path / "o.json")])
    assert line.startswith(f"{n}: row 1, column 5: unknown column 'servce_h'")
    n, t = write(tmp_path, NODES.replace(",lat,", ",latitude,"))
    assert "unknown column 'latitude'" in cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "-o", "x"])
    n, t = write(tmp_path, trucks=TRUCKS.replace("kwh_per_km,", ""))
    line = cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "-o", "x"])
    assert line.startswith(f"{t}: row 1, column kwh_per_km: missing")
    line = cli_error(capsys, ["import", "table", str(tmp_path / "none.csv"), "--trucks", str(t), "-o", "x"])
    assert line == f"{tmp_path / 'none.csv'}: (file): no such file"


BAD_MATRIX = [  # (row index, column index, text, words)
    (1, 2, "abc", "not a number"),
    (1, 2, "-3", "≥ 0"),
    (2, 2, "5", "diagonal"),
    (1, 2, "9000", "seconds (divide by 3600)"),
]


@pytest.mark.parametrize("i,j,text,words", BAD_MATRIX, ids=[b[3][:10] for b in BAD_MATRIX])
def test_bad_matrix_cell(tmp_path, capsys, i, j, text, words):
    n, t = write(tmp_path)
    ids = ["D", "A", "B", "C", "E", "P", "S"]
    dur = np.ones((7, 7))
    np.fill_diagonal(dur, 0)
    path = matrix_csv(tmp_path / "dur.csv", ids, dur)
    lines = path.read_text().splitlines()
    cells = lines[i + 1].split(",")
    cells[j + 1] = text
    lines[i + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    line = cli_error(capsys, ["import", "table", str(n), "--trucks", str(t), "--durations-h", str(path),
                              "-o", str(tmp_path / "o.json")])
    assert line.startswith(f"{path}: row {i + 2}, column {ids[j]}: "), line
    assert words in line


def test_matrix_units_and_holes(tmp_path):
    n, t = write(tmp_path)
    ids = ["D", "A", "B", "C", "E", "P", "S"]
    dist = np.full((7, 7), 5.0)
    np.fill_diagonal(dist, 0)
    dur = dist / 50.0
    with pytest.raises(InstanceError) as e:  # distances in metres: 50 000 km/h
        table_model(n, t, durations_h=matrix_csv(tmp_path / "h.csv", ids, dur),
                    distances_km=matrix_csv(tmp_path / "m.csv", ids, dist * 1000))
    assert "median speed" in e.value.reason and e.value.file == str(tmp_path / "h.csv")
    hole = dist.copy()
    hole[3, 4] = np.nan
    with pytest.raises(InstanceError) as e:  # a duration without a distance: no energy
        table_model(n, t, durations_h=matrix_csv(tmp_path / "h.csv", ids, dur),
                    distances_km=matrix_csv(tmp_path / "km.csv", ids, hole))
    assert e.value.field == "row 5, column E" and "no energy without a distance" in e.value.reason


def test_shipped_example_imports(tmp_path):
    ex = ROOT / "docs" / "examples"
    inst = table_model(ex / "stops.csv", ex / "trucks.csv").data()
    assert len(inst.trucks) == 2 and len(inst.deliveries_pool) == 4 and dict(inst.fleet)["max_trucks"] == 2
