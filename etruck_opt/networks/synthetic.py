"""Seeded synthetic road network shaped like the paper's California case study."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

REGION_KM = (1000.0, 700.0)
BASE_SPEED_KMH = 40.0
KWH_PER_KM = 0.55
MASS_KG = 30_000.0
G = 9.81
REGEN = 0.6
MAX_ELEVATION_M = 1500.0
K_NEAREST = 4
MAX_PORTS = 50


def _coordinates(rng: np.random.Generator, n: int) -> np.ndarray:
    """Node positions: about half in Gaussian 'cities', the rest uniform over the region."""
    w, h = REGION_KM
    n_cities = 12
    centres = rng.uniform([60.0, 60.0], [w - 60.0, h - 60.0], size=(n_cities, 2))
    spread = rng.uniform(20.0, 60.0, size=n_cities)
    n_city = int(round(0.5 * n))
    which = rng.integers(0, n_cities, size=n_city)
    city = centres[which] + rng.normal(size=(n_city, 2)) * spread[which, None]
    rural = rng.uniform([0.0, 0.0], [w, h], size=(n - n_city, 2))
    xy = np.vstack([city, rural])
    return np.clip(xy, [0.0, 0.0], [w, h])


def _elevation(rng: np.random.Generator, xy: np.ndarray) -> np.ndarray:
    """Smooth elevation (m) at the nodes: a sum of Gaussian hills scaled to 0..1500 m."""
    w, h = REGION_KM
    n_hills = 6
    centres = rng.uniform([0.0, 0.0], [w, h], size=(n_hills, 2))
    sigma = rng.uniform(25.0, 120.0, size=n_hills)
    height = rng.uniform(0.3, 1.0, size=n_hills)
    d2 = ((xy[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    field = (height * np.exp(-d2 / (2.0 * sigma**2))).sum(axis=1)
    return MAX_ELEVATION_M * field / field.max()


def _gabriel(d2: np.ndarray) -> np.ndarray:
    """Gabriel graph: i-j is a road when no third node lies in the circle with diameter i-j."""
    n = len(d2)
    adj = np.zeros((n, n), dtype=bool)
    for i in range(n):
        through = d2[i][None, :] + d2  # [j, k] = |ik|^2 + |jk|^2
        through[:, i] = np.inf
        np.fill_diagonal(through, np.inf)
        adj[i] = through.min(axis=1) >= d2[i]
    adj[np.arange(n), np.arange(n)] = False
    return adj & adj.T


def _roads(rng: np.random.Generator, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected roads (pairs i<j): k nearest neighbours plus the Gabriel graph, one component."""
    n = len(xy)
    d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=2)
    dist = np.sqrt(d2)
    np.fill_diagonal(dist, np.inf)
    k = min(K_NEAREST, n - 1)
    nearest = np.argsort(dist, axis=1, kind="stable")[:, :k]
    adj = _gabriel(d2)
    adj[np.repeat(np.arange(n), k), nearest.ravel()] = True
    adj |= adj.T
    while True:  # the Gabriel graph is connected already; this only guards degenerate inputs
        n_comp, label = connected_components(csr_matrix(adj), directed=False)
        if n_comp == 1:
            break
        inside = label == label[0]
        sub = np.where(inside[:, None] & ~inside[None, :], dist, np.inf)
        i, j = np.unravel_index(int(np.argmin(sub)), sub.shape)
        adj[i, j] = adj[j, i] = True
    u, v = np.nonzero(np.triu(adj, 1))
    detour = rng.uniform(1.05, 1.3, size=len(u))
    return np.stack([u, v], axis=1), dist[u, v] * detour


def _edge_costs(
    roads: np.ndarray, length: np.ndarray, elev: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Both directions of every road: from, to, hours, kWh (uphill slower, downhill regenerates)."""
    src = np.concatenate([roads[:, 0], roads[:, 1]])
    dst = np.concatenate([roads[:, 1], roads[:, 0]])
    km = np.concatenate([length, length])
    rise = elev[dst] - elev[src]
    grade = np.maximum(rise, 0.0) / (km * 1000.0)
    speed = BASE_SPEED_KMH * (1.0 - np.minimum(0.3, 5.0 * grade))
    potential = MASS_KG * G * rise / 3.6e6
    kwh = km * KWH_PER_KM + np.where(rise > 0.0, potential, REGEN * potential)
    return src, dst, km / speed, kwh


def _along_paths(pred: np.ndarray, order: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Sum an edge quantity along the shortest-path tree of every source (vectorised by rank)."""
    n = len(pred)
    rows = np.arange(n)
    total = np.zeros((n, n))
    for r in range(1, n):
        j = order[:, r]
        p = pred[rows, j]
        total[rows, j] = total[rows, p] + edge[p, j]
    return total


def _ports(rng: np.random.Generator, weights: np.ndarray, total: int) -> np.ndarray:
    """Integer ports in 1..50 summing exactly to total, roughly proportional to weights."""
    ports = np.ones(len(weights), dtype=np.int64)
    left = total - len(weights)
    while left > 0:
        room = MAX_PORTS - ports
        w = np.where(room > 0, weights, 0.0)
        add = np.minimum(rng.multinomial(left, w / w.sum()), room)
        ports += add
        left -= int(add.sum())
    return ports


def _charger_nodes(rng: np.random.Generator, xy: np.ndarray, k: int) -> list[int]:
    """Farthest-point sampling over Euclidean distance from a seeded start node."""
    if k == 0:
        return []
    chosen = [int(rng.integers(len(xy)))]
    gap = np.sqrt(((xy - xy[chosen[0]]) ** 2).sum(axis=1))
    while len(chosen) < k:
        nxt = int(np.argmax(gap))
        chosen.append(nxt)
        gap = np.minimum(gap, np.sqrt(((xy - xy[nxt]) ** 2).sum(axis=1)))
    return chosen


def synthetic_network(
    seed: int = 0, n_nodes: int = 258, n_chargers: int = 25, total_ports: int = 209
) -> dict:
    """Embedded network object (doc 'network' section), reproducible from the seed."""
    if n_nodes < 2 or not 0 <= n_chargers <= n_nodes:
        raise ValueError("need n_nodes >= 2 and 0 <= n_chargers <= n_nodes")
    if n_chargers and not n_chargers <= total_ports <= MAX_PORTS * n_chargers:
        raise ValueError(f"total_ports must lie in [{n_chargers}, {MAX_PORTS * n_chargers}]")
    rng = np.random.default_rng(seed)
    xy = _coordinates(rng, n_nodes)
    elev = _elevation(rng, xy)
    roads, length = _roads(rng, xy)
    src, dst, hours, kwh = _edge_costs(roads, length, elev)
    graph = csr_matrix((hours, (src, dst)), shape=(n_nodes, n_nodes))
    time, pred = shortest_path(graph, method="D", directed=True, return_predecessors=True)
    order = np.argsort(time, axis=1, kind="stable")
    edge_e = np.zeros((n_nodes, n_nodes))
    edge_d = np.zeros((n_nodes, n_nodes))
    edge_e[src, dst] = kwh
    edge_d[src, dst] = np.concatenate([length, length])
    energy = _along_paths(pred, order, edge_e)
    dist = _along_paths(pred, order, edge_d)

    chargers = _charger_nodes(rng, xy, n_chargers)
    names = [""] * n_nodes
    for c, node in enumerate(chargers):
        names[node] = f"c{c:02d}"
    others = [i for i in range(n_nodes) if not names[i]]
    for k, node in enumerate(others):
        names[node] = f"n{k:03d}"
    n_dc = int(round(0.4 * n_chargers))
    is_dc = np.zeros(n_chargers, dtype=bool)
    is_dc[rng.permutation(n_chargers)[:n_dc]] = True
    weights = rng.lognormal(0.0, 0.8, size=n_chargers) * np.where(is_dc, 2.5, 1.0)
    ports = _ports(rng, weights, total_ports) if n_chargers else np.zeros(0, dtype=np.int64)
    stations = [
        {"node": names[node], "ports": int(ports[c]), "kind": "DCFast" if is_dc[c] else "Level2"}
        for c, node in enumerate(chargers)
    ]
    return {
        "nodes": names,
        "travel_time_h": time.tolist(),
        "energy_kwh": energy.tolist(),
        "distance_km": dist.tolist(),
        "coordinates": xy.tolist(),
        "stations": stations,
    }


def _rounded(value: Any) -> Any:
    """Copy of a JSON-like value with floats rounded to 6 decimals."""
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return value


def save_network(net: dict, path: str | os.PathLike) -> None:
    """Write a network object as JSON atomically (temp file in the same folder, then rename)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(_rounded(net), fh, allow_nan=False, separators=(",", ":"))
            fh.write("\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
