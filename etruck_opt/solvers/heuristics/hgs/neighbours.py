"""Granular neighbourhoods: each customer's nearest customers by travel time (either way)."""
from __future__ import annotations

from typing import Sequence


def nearest(tau: Sequence[Sequence[float]], customers: Sequence[int], k: int) -> dict[int, list[int]]:
    """For every customer, the `k` other customers closest by tau(u, v) + tau(v, u), nearest first."""
    out = {}
    for u in customers:
        others = [v for v in customers if v != u]
        others.sort(key=lambda v: (tau[u][v] + tau[v][u], v))
        out[u] = others[:k]
    return out
