"""The road network: named nodes, asymmetric travel-time (h) and energy (kWh) matrices.

Networks come embedded in an instance, from a network JSON file, or from a directory in the
California format (read by etruck_opt.networks.california). Referenced networks are cached per
process, so 200 scenarios over one network share one copy of its matrices.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InstanceError
from .util import read_json
from .validate import check_schema


@dataclass(frozen=True, eq=False)
class Network:
    """Nodes with asymmetric travel-time and energy matrices (read-only; NaN where no edge)."""

    nodes: tuple[str, ...]
    time_h: np.ndarray  # (n, n), NaN where there is no edge
    energy_kwh: np.ndarray
    coordinates: np.ndarray | None = None
    distance_km: np.ndarray | None = None
    stations: tuple[tuple[str, int, str], ...] = ()  # (node, ports, kind) of the network's infrastructure

    @cached_property
    def index(self) -> dict[str, int]:
        """Node name → index."""
        return {n: k for k, n in enumerate(self.nodes)}

    @cached_property
    def time_rows(self) -> list[list[float]]:
        """Row lists for fast scalar access in the simulator."""
        return self.time_h.tolist()

    @cached_property
    def energy_rows(self) -> list[list[float]]:
        """Energy row lists for fast scalar access in the simulator."""
        return self.energy_kwh.tolist()

    @property
    def n(self) -> int:
        """Number of nodes."""
        return len(self.nodes)

    def has_edge(self, u: int, v: int) -> bool:
        """Whether u → v is a road."""
        return not math.isnan(self.time_h[u, v])

    def to_json(self) -> dict:
        """The embedded-network JSON object (null where no edge)."""

        def mat(a: np.ndarray) -> list:
            return [[None if math.isnan(x) else x for x in row] for row in a.tolist()]

        out: dict[str, Any] = {"nodes": list(self.nodes), "travel_time_h": mat(self.time_h),
                               "energy_kwh": mat(self.energy_kwh)}
        if self.distance_km is not None:
            out["distance_km"] = mat(self.distance_km)
        if self.coordinates is not None:
            out["coordinates"] = self.coordinates.tolist()
        if self.stations:
            out["stations"] = [{"node": s, "ports": p, "kind": k} for s, p, k in self.stations]
        return out


def _matrix(rows: Any, n: int, source: Any, field: str) -> np.ndarray:
    if not isinstance(rows, list) or len(rows) != n or any(not isinstance(r, list) or len(r) != n for r in rows):
        raise InstanceError(source, field, f"must be a {n}×{n} matrix (one row and column per node)")
    try:
        a = np.array([[np.nan if x is None else x for x in r] for r in rows], dtype=float)
    except (TypeError, ValueError):
        raise InstanceError(source, field, "entries must be numbers or null") from None
    if np.isinf(a).any():
        i, j = map(int, np.argwhere(np.isinf(a))[0])
        raise InstanceError(source, f"{field}[{i}][{j}]", "is infinite")
    nulls = np.array([[x is None for x in r] for r in rows])
    if (np.isnan(a) & ~nulls).any():
        i, j = map(int, np.argwhere(np.isnan(a) & ~nulls)[0])
        raise InstanceError(source, f"{field}[{i}][{j}]", "is NaN")
    return a


def network_from_json(d: Any, source: Any, field: str = "network") -> Network:
    """Build a Network from its embedded JSON object (shape checked, NaN / inf rejected)."""
    if not isinstance(d, dict) or "nodes" not in d:
        raise InstanceError(source, field, "must be an object with nodes, travel_time_h and energy_kwh")
    nodes = d["nodes"]
    if not isinstance(nodes, list) or not nodes or not all(isinstance(x, str) for x in nodes):
        raise InstanceError(source, f"{field}.nodes", "must be a non-empty list of node names")
    if len(set(nodes)) != len(nodes):
        dup = next(x for x in nodes if nodes.count(x) > 1)
        raise InstanceError(source, f"{field}.nodes", f"node {dup!r} appears twice")
    n = len(nodes)
    for key in ("travel_time_h", "energy_kwh"):
        if key not in d:
            raise InstanceError(source, f"{field}.{key}", "is missing")
    t = _matrix(d["travel_time_h"], n, source, f"{field}.travel_time_h")
    e = _matrix(d["energy_kwh"], n, source, f"{field}.energy_kwh")
    if (np.isnan(t) != np.isnan(e)).any():
        i, j = map(int, np.argwhere(np.isnan(t) != np.isnan(e))[0])
        raise InstanceError(source, f"{field}.energy_kwh[{i}][{j}]", "null in one matrix but not in the other")
    off = ~np.eye(n, dtype=bool)
    if (t[off] <= 0).any():
        i, j = map(int, np.argwhere((t <= 0) & off)[0])
        raise InstanceError(source, f"{field}.travel_time_h[{i}][{j}]", "travel times off the diagonal must be > 0")
    diag = np.diag(t)
    if np.any(np.nan_to_num(diag, nan=0.0) != 0) or np.any(np.nan_to_num(np.diag(e), nan=0.0) != 0):
        raise InstanceError(source, f"{field}.travel_time_h", "diagonal entries must be 0")
    np.fill_diagonal(t, 0.0)
    np.fill_diagonal(e, 0.0)
    coords = None
    if d.get("coordinates") is not None:
        coords = np.array(d["coordinates"], dtype=float)
        if coords.shape != (n, 2) or not np.isfinite(coords).all():
            raise InstanceError(source, f"{field}.coordinates", f"must be {n} finite [x, y] pairs")
    dist = _matrix(d["distance_km"], n, source, f"{field}.distance_km") if d.get("distance_km") is not None else None
    stations = tuple((s["node"], int(s["ports"]), str(s.get("kind", ""))) for s in d.get("stations", []))
    idx = set(nodes)
    for k, s in enumerate(stations):
        if s[0] not in idx:
            raise InstanceError(source, f"{field}.stations[{k}].node", f"{s[0]!r} is not a network node")
    for a in (t, e, coords, dist):
        if a is not None:
            a.setflags(write=False)
    return Network(tuple(nodes), t, e, coords, dist, stations)


_CACHE: dict[tuple[str, float], Network] = {}


def load_network_ref(path: str | os.PathLike, source: Any = None) -> Network:
    """Load a network file or California-format directory once per process (cached by path, mtime)."""
    path = Path(path).resolve()
    if not path.exists():
        raise InstanceError(source or path, "network.path", f"{path} does not exist")
    key = (str(path), path.stat().st_mtime)
    if key in _CACHE:
        return _CACHE[key]
    if path.is_dir():
        from .networks.california import read_california

        d = read_california(path)
    else:
        d = read_json(path)
        check_schema(d, path, "network")
    net = network_from_json(d, path, "network")
    _CACHE[key] = net
    return net


def synthetic(seed: int = 0) -> Network:
    """The generated synthetic network of this seed (cached per process)."""
    key = (f"synthetic:{seed}", 0.0)
    if key not in _CACHE:
        from .networks.synthetic import synthetic_network

        _CACHE[key] = network_from_json(synthetic_network(seed), f"synthetic:{seed}", "network")
    return _CACHE[key]


def resolve_network(spec: str) -> tuple[Network, str]:
    """A `--network` argument: 'synthetic[:SEED]', a California-format directory or a network JSON
    file. Returns the network and its reference (as stored in Instance.network_path)."""
    if spec == "synthetic" or spec.startswith("synthetic:"):
        seed_text = spec.partition(":")[2] or "0"
        if not seed_text.isdigit():
            raise InstanceError("--network", "network", f"{spec!r}: the seed after 'synthetic:' must be an integer")
        return synthetic(int(seed_text)), f"synthetic:{int(seed_text)}"
    path = Path(spec)
    if not path.exists():
        raise InstanceError(spec, "--network", "no such file or directory (expected synthetic, a DIR or a FILE)")
    return load_network_ref(path, spec), str(path.resolve())
