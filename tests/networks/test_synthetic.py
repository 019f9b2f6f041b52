"""Tests for the synthetic network generator and the California reader."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.networks.california import read_california
from etruck_opt.networks.synthetic import save_network, synthetic_network

ROOT = Path(__file__).resolve().parents[1]
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"
needs_california = pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data absent")


@pytest.fixture(scope="module")
def net() -> dict:
    return synthetic_network(0)


def _off_diagonal(mat: np.ndarray) -> np.ndarray:
    return mat[~np.eye(len(mat), dtype=bool)]


def test_same_seed_identical(net: dict) -> None:
    assert synthetic_network(0) == net


def test_same_seed_identical_across_processes(net: dict, tmp_path: Path) -> None:
    code = (
        "import json, sys; from etruck_opt.networks.synthetic import synthetic_network; "
        "json.dump(synthetic_network(0), sys.stdout)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == json.loads(json.dumps(net))


def test_different_seed_differs(net: dict) -> None:
    other = synthetic_network(1)
    assert other["travel_time_h"] != net["travel_time_h"]
    assert other["coordinates"] != net["coordinates"]


def test_shapes_and_stations(net: dict) -> None:
    n = 258
    assert len(net["nodes"]) == len(set(net["nodes"])) == n
    for key in ("travel_time_h", "energy_kwh", "distance_km"):
        assert len(net[key]) == n and all(len(row) == n for row in net[key])
    assert len(net["coordinates"]) == n and all(len(c) == 2 for c in net["coordinates"])
    stations = net["stations"]
    assert len(stations) == 25
    assert sum(s["ports"] for s in stations) == 209
    assert all(isinstance(s["ports"], int) and 1 <= s["ports"] <= 50 for s in stations)
    assert sorted(s["node"] for s in stations) == [f"c{i:02d}" for i in range(25)]
    assert sum(s["kind"] == "DCFast" for s in stations) == 10
    assert sum(s["kind"] == "Level2" for s in stations) == 15
    assert set(net["nodes"]) - {s["node"] for s in stations} == {f"n{i:03d}" for i in range(233)}


def test_json_serialisable_and_finite(net: dict) -> None:
    json.dumps(net, allow_nan=False)
    for key in ("travel_time_h", "energy_kwh", "distance_km"):
        mat = np.array(net[key], dtype=float)
        assert np.isfinite(mat).all()
        assert (np.diag(mat) == 0.0).all()
        assert all(type(x) is float for row in net[key] for x in row)


def test_asymmetric_and_positive_times(net: dict) -> None:
    time = np.array(net["travel_time_h"])
    energy = np.array(net["energy_kwh"])
    assert (_off_diagonal(time) > 0).all()
    assert not np.allclose(time, time.T)
    assert not np.allclose(energy, energy.T)


def test_shortest_path_property(net: dict) -> None:
    time = np.array(net["travel_time_h"])
    rng = np.random.default_rng(123)
    i, j, k = rng.integers(0, len(time), size=(3, 20000))
    assert (time[i, k] <= time[i, j] + time[j, k] + 1e-9).all()


def test_distance_follows_time_path(net: dict) -> None:
    time = _off_diagonal(np.array(net["travel_time_h"]))
    dist = _off_diagonal(np.array(net["distance_km"]))
    speed = dist / time
    assert (speed <= 40.0 + 1e-9).all() and (speed >= 28.0).all()


def test_median_statistics(net: dict) -> None:
    time = _off_diagonal(np.array(net["travel_time_h"]))
    energy = _off_diagonal(np.array(net["energy_kwh"]))
    assert 10.0 <= np.median(time) <= 16.0
    assert 250.0 <= np.median(energy) <= 400.0
    assert energy.max() < 1500.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_statistics_other_seeds(seed: int) -> None:
    other = synthetic_network(seed)
    time = _off_diagonal(np.array(other["travel_time_h"]))
    energy = _off_diagonal(np.array(other["energy_kwh"]))
    assert 10.0 <= np.median(time) <= 16.0
    assert 250.0 <= np.median(energy) <= 400.0
    assert energy.max() < 1500.0
    assert sum(s["ports"] for s in other["stations"]) == 209


def test_port_total_validated() -> None:
    with pytest.raises(ValueError):
        synthetic_network(0, n_chargers=5, total_ports=300)


def test_save_network_roundtrip(net: dict, tmp_path: Path) -> None:
    path = tmp_path / "net.json"
    save_network(net, path)
    loaded = json.loads(path.read_text())
    assert loaded["nodes"] == net["nodes"]
    assert loaded["stations"] == net["stations"]
    np.testing.assert_allclose(loaded["energy_kwh"], net["energy_kwh"], atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["net.json"]


@needs_california
def test_california_shape() -> None:
    net = read_california(CALIFORNIA)
    assert len(net["nodes"]) == 258
    assert net["nodes"] == sorted(net["nodes"], key=int)
    assert "coordinates" not in net
    assert len(net["stations"]) == 25
    assert sum(s["ports"] for s in net["stations"]) == 209
    assert {s["kind"] for s in net["stations"]} == {"DCFast", "Level2"}
    sink = net["nodes"].index("310981005")
    for key in ("travel_time_h", "energy_kwh", "distance_km"):
        row = net[key][sink]
        assert row[sink] == 0.0
        assert all(x is None for j, x in enumerate(row) if j != sink)
        assert all(net[key][i][i] == 0.0 for i in range(258))
    time = np.array(net["travel_time_h"], dtype=float)
    assert np.isnan(time).sum() == 257
    np.testing.assert_allclose(np.array(net["distance_km"], dtype=float), time * 40.0)
    json.dumps(net, allow_nan=False)


def _copy_california(tmp_path: Path) -> Path:
    folder = tmp_path / "cal"
    folder.mkdir()
    for name in ("shortest_path_time_dict.json", "shortest_path_energy_dict.json", "station_info_dict.json"):
        shutil.copyfile(CALIFORNIA / name, folder / name)
    return folder


@needs_california
def test_california_broken_json(tmp_path: Path) -> None:
    folder = _copy_california(tmp_path)
    (folder / "shortest_path_energy_dict.json").write_text('{"(1, 2)": 3.0,')
    with pytest.raises(InstanceError) as err:
        read_california(folder)
    assert err.value.file.endswith("shortest_path_energy_dict.json")


@needs_california
def test_california_missing_file(tmp_path: Path) -> None:
    folder = _copy_california(tmp_path)
    (folder / "station_info_dict.json").unlink()
    with pytest.raises(InstanceError) as err:
        read_california(folder)
    assert err.value.file.endswith("station_info_dict.json")


def _small_folder(tmp_path: Path, time: dict, energy: dict | None = None) -> Path:
    folder = tmp_path / "small"
    folder.mkdir()
    (folder / "shortest_path_time_dict.json").write_text(json.dumps(time))
    (folder / "shortest_path_energy_dict.json").write_text(json.dumps(energy if energy is not None else time))
    (folder / "station_info_dict.json").write_text(
        json.dumps({"2": {"station_type": "DCFast", "total_capacity": 3.0}})
    )
    return folder


def test_small_folder_reads(tmp_path: Path) -> None:
    net = read_california(_small_folder(tmp_path, {"(10, 2)": 1.5, "(2, 10)": 2.0}))
    assert net["nodes"] == ["2", "10"]
    assert net["travel_time_h"] == [[0.0, 2.0], [1.5, 0.0]]
    assert net["stations"] == [{"node": "2", "ports": 3, "kind": "DCFast"}]


@pytest.mark.parametrize(
    "time, field",
    [({"(1; 2)": 1.0}, "(1; 2)"), ({"(1, x)": 1.0}, "(1, x)"), ({"(1, 2)": "fast"}, "(1, 2)")],
)
def test_malformed_values(tmp_path: Path, time: dict, field: str) -> None:
    with pytest.raises(InstanceError) as err:
        read_california(_small_folder(tmp_path, time))
    assert err.value.field == field
    assert err.value.file.endswith("shortest_path_time_dict.json")


def test_nan_rejected(tmp_path: Path) -> None:
    folder = _small_folder(tmp_path, {"(1, 2)": 1.0, "(2, 1)": 1.0})
    (folder / "shortest_path_energy_dict.json").write_text('{"(1, 2)": NaN, "(2, 1)": 1.0}')
    with pytest.raises(InstanceError) as err:
        read_california(folder)
    assert err.value.file.endswith("shortest_path_energy_dict.json")
    assert err.value.field == "(1, 2)"


def test_missing_directory(tmp_path: Path) -> None:
    with pytest.raises(InstanceError):
        read_california(tmp_path / "nowhere")
