"""The instance's matrices as the planners read them, computed once per instance.

Energies are α-conservative for planning (a trip costs α·e, a gain e < 0 counts e/α), so that a
plan stays feasible under the simulator's energy noise; missing entries (NaN) become +inf.
"""
from __future__ import annotations

from typing import Any

import numpy as np


class FleetData:
    """Matrices and charger facts of one instance, shared by the MILP and the heuristics."""

    def __init__(self, inst: Any):
        self.inst = inst
        net = inst.network
        self.alpha = a = float(inst.decision.alpha)
        self.energy = e = np.where(np.isnan(net.energy_kwh), np.inf, net.energy_kwh)
        with np.errstate(invalid="ignore"):
            self.energy_alpha = np.where(e >= 0, a * e, e / a)
        self.time = np.where(np.isnan(net.time_h), np.inf, net.time_h)
        idx = net.index
        self.charger_nodes = np.array([idx[c.node] for c in inst.chargers], dtype=int)
        self.charger_at = {int(v): k for k, v in enumerate(self.charger_nodes)}
        self.ports = [c.ports for c in inst.chargers]
        self.curves = [c.curve for c in inst.chargers]
        curve_ids: dict[Any, int] = {}
        self.curve_group = [curve_ids.setdefault(c, len(curve_ids)) for c in self.curves]
        self.group_curves = list(curve_ids)
        self.to_charger_kwh = self.nearest_charger_energy(e)
        u_by = dict(inst.unloading_h_by_node)
        self.unload = [u_by.get(nm, inst.unloading_h) for nm in net.nodes]

    def nearest_charger_energy(self, energy: np.ndarray) -> np.ndarray:
        """Per node, the least `energy` to drive to a charger other than itself (inf if none)."""
        cn = self.charger_nodes
        if not len(cn):
            return np.full(energy.shape[0], np.inf)
        ec = energy[:, cn].copy()
        ec[cn, np.arange(len(cn))] = np.inf
        return ec.min(axis=1)
