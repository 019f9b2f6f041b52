"""The routing units of an instance: its trucks (each over its own deliveries) and, for pooled
deliveries, vehicles of the fleet (`Instance.fleet`) that may serve any of them."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...instance import Instance


@dataclass(frozen=True)
class Vehicle:
    """One route to plan: start, end (None = open), deliveries (None = any pooled one), battery, limits."""

    label: str
    start: int
    end: int | None
    customers: tuple[int, ...] | None  # None: may serve any pooled delivery
    battery_kwh: float
    min_energy_kwh: float
    initial_kwh: float
    max_duration_h: float | None
    truck: int = -1  # index of the instance's truck, -1 for a pool vehicle


def fleet_value(inst: Instance, key: str, default=None):
    """A field of the instance's fleet description (`Instance.fleet`), or `default`."""
    return dict(inst.fleet).get(key, default)


def pool_vehicle_count(inst: Instance) -> int:
    """How many pool vehicles to offer: the fleet limit, else a generous estimate (unlimited fleet)."""
    pool = inst.deliveries_pool
    if not pool:
        return 0
    limit = fleet_value(inst, "max_trucks")
    if limit:
        return int(limit)
    net = inst.network
    idx = net.index
    start = idx[fleet_value(inst, "start", inst.network.nodes[0])]
    tau = np.nan_to_num(net.time_h, nan=0.0)
    u_by = dict(inst.unloading_h_by_node)
    work = sum(u_by.get(d, inst.unloading_h) + 2.0 * tau[start, idx[d]] / max(1, len(pool)) ** 0.5 for d in pool)
    dmax = fleet_value(inst, "max_duration_h") or inst.decision.max_time_h
    est = work / max(dmax, 1e-9)
    return int(min(len(pool), max(3, math.ceil(2.0 * est) + 2)))


def vehicles_of(inst: Instance, mode: str | None = None) -> list[Vehicle]:
    """The instance's trucks as vehicles, then `pool_vehicle_count` pool vehicles V0, V1, … (names
    not taken by a truck) with the fleet's battery, start, end and maximum duration."""
    idx = inst.network.index
    out = []
    for i, t in enumerate(inst.trucks):
        out.append(Vehicle(t.id, idx[t.start], idx[t.end] if t.end is not None else None,
                           tuple(idx[d] for d in t.deliveries), t.battery_kwh, t.min_energy_kwh,
                           t.initial_energy_kwh, t.max_duration_h, i))
    if inst.deliveries_pool:
        cap = float(fleet_value(inst, "battery_kwh", 400.0))
        bmin = float(fleet_value(inst, "min_energy_kwh", 0.05 * cap))
        b0 = float(fleet_value(inst, "initial_energy_kwh", cap))
        start = idx[fleet_value(inst, "start", inst.trucks[0].start if inst.trucks else inst.network.nodes[0])]
        end = fleet_value(inst, "end")
        taken = {t.id for t in inst.trucks}
        k = 0
        for _ in range(pool_vehicle_count(inst)):
            while f"V{k}" in taken:
                k += 1
            out.append(Vehicle(f"V{k}", start, idx[end] if end is not None else None, None, cap, bmin, b0,
                               fleet_value(inst, "max_duration_h")))
            k += 1
    return out
