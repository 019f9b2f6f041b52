"""The synthetic network generator: reproducible, well-formed, the paper's statistics."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from etruck_opt.networks.synthetic import save_network, synthetic_network
from tests.helpers import ROOT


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
