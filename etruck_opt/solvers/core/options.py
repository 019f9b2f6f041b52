"""Charger options of an arc, and their screening without loss (dominance among chargers of one curve)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def nondominated_singles(candidates: np.ndarray, group: np.ndarray, detour_h: np.ndarray,
                         to_kwh: np.ndarray, from_kwh: np.ndarray) -> list[int]:
    """The candidate chargers (indices, in the given order) that no other candidate of the same
    curve group dominates: no larger detour time, energy to reach it and energy from it, one of
    them smaller, or all equal and a lower index (ties keep the first)."""
    keep = []
    for k in candidates:
        same = candidates[group[candidates] == group[k]]
        le = (detour_h[same] <= detour_h[k]) & (to_kwh[same] <= to_kwh[k]) & (from_kwh[same] <= from_kwh[k])
        lt = (detour_h[same] < detour_h[k]) | (to_kwh[same] < to_kwh[k]) | (from_kwh[same] < from_kwh[k])
        if not (le & (lt | (same < k))).any():
            keep.append(int(k))
    return keep


@dataclass(frozen=True)
class Option:
    """One way to drive an arc: direct or through chargers, with each hop's α-energy and time."""

    chargers: tuple[int, ...]  # charger indices, in visiting order
    e: tuple[float, ...]  # α-scaled energies of the m + 1 hops
    t: tuple[float, ...]  # travel times of the hops
    null: bool = False  # arc into the virtual sink (no trip)
    en: tuple[float, ...] = ()  # nominal energies of the hops (e when empty)

    @property
    def e_nom(self) -> tuple[float, ...]:
        """The hops' nominal energies."""
        return self.en or self.e

    @property
    def m(self) -> int:
        """The number of chargers visited."""
        return len(self.chargers)
