"""The California network reader: the shared data's shape, and clear errors on broken folders."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from etruck_opt.errors import InstanceError
from etruck_opt.networks.california import read_california
from tests.helpers import CALIFORNIA

needs_california = pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data absent")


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
