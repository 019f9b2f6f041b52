"""The MILP's view of an instance: the shared fleet matrices, the curve PWLs, the charger options.

Options are screened without loss for identical curves: a single charger is dropped when another
with the same curve has no larger detour time, no larger energy to reach it and no larger energy
from it (arrive fuller, charge a sub-interval, arrive as full); a pair is dropped when a single
charger or another pair dominates it the same way.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..core.fleet import FleetData
from ..core.options import nondominated_singles
from ..core.pwl import PWL, curve_pwl
from .types import EPS_KWH, Option, Settings


class Ctx(FleetData):
    """The fleet matrices with the model's settings, curve PWLs and arc options."""

    def __init__(self, inst: Any, settings: Settings):
        super().__init__(inst)
        self.settings = settings
        self._pwl: dict[tuple[int, float, float], PWL] = {}

    def pwl(self, g: int, cap: float, bmin: float) -> PWL:
        """The PWL charging-time model of curve group g for a battery (cap, bmin), cached."""
        key = (g, cap, bmin)
        p = self._pwl.get(key)
        if p is None:
            p = self._pwl[key] = curve_pwl(self.group_curves[g], cap, bmin, self.settings.tol_frac)
        return p

    # ------------------------------------------------------------------ options
    def options(self, u: int, v: int, cap: float, bmin: float, K: int, alt: int = 0) -> list[Option]:
        """Non-dominated ways to drive u → v with at most K (≤ 2) charger stops, plus the `alt`
        fastest dominated single-charger detours (useful only when ports are contended)."""
        E, T, cn = self.energy_alpha, self.time, self.charger_nodes
        R = cap - bmin - EPS_KWH
        out: list[Option] = []
        if E[u, v] <= R and np.isfinite(T[u, v]):
            out.append(Option((), (float(E[u, v]),), (float(T[u, v]),), en=(float(self.energy[u, v]),)))
        if K < 1 or not len(cn):
            return out
        grp = np.array(self.curve_group)
        ok_node = (cn != u) & (cn != v)
        e1, e2 = E[u, cn], E[cn, v]
        ts = T[u, cn] + T[cn, v]
        ok1 = ok_node & (e1 <= R) & (e2 <= R) & np.isfinite(ts)
        singles = np.flatnonzero(ok1)
        keep1 = nondominated_singles(singles, grp, ts, e1, e2)
        extra = [int(k) for k in singles[np.argsort(ts[singles], kind="stable")] if int(k) not in keep1][:alt]
        for k in keep1 + extra:
            c = int(cn[k])
            out.append(Option((k,), (float(e1[k]), float(e2[k])), (float(T[u, c]), float(T[c, v])),
                              en=(float(self.energy[u, c]), float(self.energy[c, v]))))
        if K < 2:
            return out
        cand = np.flatnonzero(ok_node & (e1 <= R))
        last = np.flatnonzero(ok_node & (e2 <= R))
        if not len(cand) or not len(last):
            return out
        E12 = E[np.ix_(cn[cand], cn[last])]
        T12 = T[np.ix_(cn[cand], cn[last])]
        P1, P2 = np.meshgrid(cand, last, indexing="ij")
        ok2 = (E12 <= R) & (P1 != P2) & np.isfinite(T12)
        if not ok2.any():
            return out
        p1, p2 = P1[ok2], P2[ok2]
        pe1, pe12, pe2 = e1[p1], E12[ok2], e2[p2]
        pt = T[u, cn[p1]] + T12[ok2] + T[cn[p2], v]
        alive = np.ones(len(p1), dtype=bool)
        # dominated by a single charger of the same curve (valid when the middle hop costs ≥ 0)
        if keep1:
            s = np.array(keep1)
            same_g = (grp[p1] == grp[p2])
            for k in s:
                d = (same_g & (grp[p1] == grp[k]) & (pe12 >= 0) & (ts[k] <= pt) & (e1[k] <= pe1) & (e2[k] <= pe2))
                alive &= ~d
        idx = np.flatnonzero(alive)
        keep2 = []
        for j in idx:
            same = idx[(grp[p1[idx]] == grp[p1[j]]) & (grp[p2[idx]] == grp[p2[j]])]
            le = (pt[same] <= pt[j]) & (pe1[same] <= pe1[j]) & (pe12[same] <= pe12[j]) & (pe2[same] <= pe2[j])
            lt = (pt[same] < pt[j]) | (pe1[same] < pe1[j]) | (pe12[same] < pe12[j]) | (pe2[same] < pe2[j])
            if (le & lt).any() or (le & ~lt & (same < j)).any():
                continue
            keep2.append(int(j))
        for j in keep2:
            k1, k2 = int(p1[j]), int(p2[j])
            c1, c2 = int(cn[k1]), int(cn[k2])
            out.append(Option((k1, k2), (float(pe1[j]), float(pe12[j]), float(pe2[j])),
                              (float(T[u, c1]), float(T[c1, c2]), float(T[c2, v])),
                              en=(float(self.energy[u, c1]), float(self.energy[c1, c2]), float(self.energy[c2, v]))))
        return out
