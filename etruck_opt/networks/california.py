"""Reader for the California network folder (the paper's case-study data)."""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InstanceError
from ..util import read_json

TIME_FILE = "shortest_path_time_dict.json"
ENERGY_FILE = "shortest_path_energy_dict.json"
STATION_FILE = "station_info_dict.json"
BASE_SPEED_KMH = 40.0
STATION_KINDS = ("DCFast", "Level2")


def _load_object(path: Path) -> dict:
    """Read a file that must hold a JSON object."""
    if not path.exists():
        raise InstanceError(path, "file", "not found")
    data = read_json(path)
    if not isinstance(data, dict):
        raise InstanceError(path, "top level", "expected a JSON object")
    return data


def _number(path: Path, field: str, value: Any) -> float:
    """A finite JSON number (booleans and strings are rejected)."""
    if type(value) not in (int, float) or not math.isfinite(value):
        raise InstanceError(path, field, f"expected a finite number, got {value!r}")
    return float(value)


def _pairs(path: Path) -> dict[tuple[int, int], float]:
    """Parse a {"(u, v)": value} file into {(u, v): value}."""
    out: dict[tuple[int, int], float] = {}
    for key, value in _load_object(path).items():
        parts = key[1:-1].split(", ") if key[:1] == "(" and key[-1:] == ")" else []
        try:
            u, v = (int(p) for p in parts)
        except ValueError:
            raise InstanceError(path, key, 'malformed key, expected "(u, v)" with integer ids') from None
        out[(u, v)] = _number(path, key, value)
    return out


def _stations(path: Path, known: set[int]) -> list[dict]:
    """Station list sorted by numeric node id: node, ports (integer >= 1), kind."""
    rows = []
    for key, info in _load_object(path).items():
        try:
            node = int(key)
        except ValueError:
            raise InstanceError(path, key, "malformed node id, expected an integer") from None
        if node not in known:
            raise InstanceError(path, key, "station node is not a network node")
        if not isinstance(info, dict):
            raise InstanceError(path, key, "expected an object")
        kind = info.get("station_type")
        if kind not in STATION_KINDS:
            raise InstanceError(path, f"{key}.station_type", f"expected one of {STATION_KINDS}, got {kind!r}")
        ports = _number(path, f"{key}.total_capacity", info.get("total_capacity"))
        if ports != int(ports) or ports < 1:
            raise InstanceError(path, f"{key}.total_capacity", f"expected an integer >= 1, got {ports!r}")
        rows.append((node, {"node": str(node), "ports": int(ports), "kind": kind}))
    return [station for _, station in sorted(rows, key=lambda r: r[0])]


def _matrix(pairs: dict[tuple[int, int], float], index: dict[int, int]) -> np.ndarray:
    """Dense matrix with NaN for missing pairs and 0 on the diagonal."""
    n = len(index)
    mat = np.full((n, n), np.nan)
    if pairs:
        rows = np.fromiter((index[u] for u, _ in pairs), dtype=np.int64, count=len(pairs))
        cols = np.fromiter((index[v] for _, v in pairs), dtype=np.int64, count=len(pairs))
        mat[rows, cols] = np.fromiter(pairs.values(), dtype=float, count=len(pairs))
    np.fill_diagonal(mat, 0.0)
    return mat


def _lists(mat: np.ndarray) -> list[list[float | None]]:
    """Nested lists with None where the matrix holds NaN."""
    rows = mat.tolist()
    for i, j in np.argwhere(np.isnan(mat)):
        rows[i][j] = None
    return rows


def read_california(directory: str | os.PathLike) -> dict:
    """Embedded network object from a folder in the California format (no coordinates)."""
    folder = Path(directory)
    if not folder.is_dir():
        raise InstanceError(folder, "directory", "not found")
    time_path, energy_path = folder / TIME_FILE, folder / ENERGY_FILE
    time, energy = _pairs(time_path), _pairs(energy_path)
    for here, there, other in ((time, energy, energy_path), (energy, time, time_path)):
        extra = next((k for k in here if k not in there), None)
        if extra is not None:
            raise InstanceError(other, f"({extra[0]}, {extra[1]})", "pair missing (present in the other matrix)")
    ids = sorted({u for u, _ in time} | {v for _, v in time})
    index = {node: i for i, node in enumerate(ids)}
    stations = _stations(folder / STATION_FILE, set(index))
    hours = _matrix(time, index)
    return {
        "nodes": [str(node) for node in ids],
        "travel_time_h": _lists(hours),
        "energy_kwh": _lists(_matrix(energy, index)),
        "distance_km": _lists(hours * BASE_SPEED_KMH),
        "stations": stations,
    }
