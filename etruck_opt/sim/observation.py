"""Flat observation for Stable-Baselines3 (fixed size per action space and charger count).

Layout (float32): for every action slot a: [feasible, est. SoC after, est. duration / T_max];
for every charger: [ports in use / ports, queue length / ports]; the active truck: [SoC,
remaining deliveries / max, elapsed / T_max, at a charger, holding a port, just charged];
the fleet: [fraction of trucks terminated, mean SoC].

Every entry lies in [0, 1] except the queue lengths, in [0, trucks]; the duration saturates at 1
(an action that outlasts the episode's horizon).
"""
from __future__ import annotations

from operator import truediv

import numpy as np

from .engine import Simulator

TRUCK_FEATURES = 6
FLEET_FEATURES = 2


def flat_size(sim: Simulator) -> int:
    """Length of the flat observation of `sim`."""
    return 3 * sim.space.n + 2 * len(sim.ports) + TRUCK_FEATURES + FLEET_FEATURES


def flat_bounds(sim: Simulator, max_trucks: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of every entry: 0 and 1, except a queue of up to `max_trucks` (default: the
    fleet of `sim`) trucks per port."""
    low = np.zeros(flat_size(sim), dtype=np.float32)
    high = np.ones(flat_size(sim), dtype=np.float32)
    q = 3 * sim.space.n + len(sim.ports)
    high[q:q + len(sim.ports)] = float(max_trucks if max_trucks is not None else sim.n_trucks)
    return low, high


class FlatObserver:
    """Writes the observation of the current decision into one preallocated array."""

    def __init__(self, sim: Simulator):
        self.sim = sim
        self.A = sim.space.n
        self.C = len(sim.ports)
        self.out = np.zeros(flat_size(sim), dtype=np.float32)
        self.mask = np.zeros(self.A, dtype=bool)
        self.inv_ports = 1.0 / np.maximum(np.array(sim.ports, dtype=np.float32), 1.0)
        self.inv_T = 1.0 / sim.max_time
        self.max_stops = max(sim.space.max_deliveries, 1)
        self.low, self.high = flat_bounds(sim)

    def observe(self) -> np.ndarray:
        sim, out, A, C = self.sim, self.out, self.A, self.C
        out[:] = 0.0
        self.mask[:] = False
        i = sim.active
        if i < 0:
            return out
        acts = sim.feasible
        idx = np.fromiter(acts, dtype=np.intp, count=len(acts))
        cap = sim.cap[i]
        self.mask[idx] = True
        out[idx] = 1.0
        out[A + idx] = np.fromiter(sim.est_energy, dtype=np.float32, count=len(acts)) * (1.0 / cap)
        out[2 * A + idx] = (np.fromiter(sim.est_time, dtype=np.float32, count=len(acts)) - sim.t) * self.inv_T
        base = 3 * A
        out[base:base + C] = np.fromiter(sim.in_use, dtype=np.float32, count=C) * self.inv_ports
        out[base + C:base + 2 * C] = np.fromiter(map(len, sim.queue), dtype=np.float32, count=C) * self.inv_ports
        base += 2 * C
        n = sim.node[i]
        out[base] = sim.energy[i] / cap
        out[base + 1] = len(sim.remaining[i]) / self.max_stops
        out[base + 2] = sim.t * self.inv_T
        out[base + 3] = 1.0 if sim.charger_at[n] >= 0 else 0.0
        out[base + 4] = 1.0 if sim.port[i] >= 0 else 0.0
        out[base + 5] = 1.0 if sim.just_charged[i] else 0.0
        nt = sim.n_trucks
        out[base + 6] = sim.n_terminated / nt
        out[base + 7] = sum(map(truediv, sim.energy, sim.cap)) / nt
        np.clip(out, self.low, self.high, out=out)  # durations past the horizon; float32 rounding
        return out
