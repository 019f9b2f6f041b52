"""Charging curves as data: CCCV (the paper's SoC-dependent power), piecewise-linear, linear.

Every curve is reduced to one monotone function T(b): the hours to charge from empty to b kWh.
Charging from b0 for h hours then reaches T⁻¹(T(b0) + h), and the time from b0 to b1 is
T(b1) − T(b0) — the E-VRP-NL convention Φ(Φ⁻¹(b0) + t), shared by all three curve types.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# Grid for the CCCV time table. Between grid points T(b) is interpolated linearly; the
# integrand 1/P is integrated analytically on each cell where P is linear in SoC and by a
# 16-point Gauss–Legendre rule on the taper, so the table is exact to ~1e-12 h at the grid
# points and the interpolation error is below 1e-7 h (far below the paper's dt = 0.01 h).
_CCCV_CELLS = 2000


def cccv_power_kw(soc: float, peak_kw: float, floor_kw: float) -> float:
    """The paper's CCCV charging power P(SoC) in kW (before efficiency)."""
    if soc <= 0.10:
        return peak_kw * (0.6 + 3.0 * max(soc, 0.0))
    if soc <= 0.50:
        return peak_kw * (0.9 + 0.25 * (soc - 0.10))
    if soc <= 0.80:
        return peak_kw
    p = (min(soc, 1.0) - 0.80) / 0.20
    return max(floor_kw, peak_kw * (1.0 - 0.6 * p**1.5))


@dataclass(frozen=True)
class ChargingCurve:
    """A station's charging curve. `kind` is 'cccv', 'piecewise_linear' or 'linear'."""

    kind: str
    peak_kw: float = 0.0
    floor_kw: float = 0.0
    efficiency: float = 1.0
    power_kw: float = 0.0
    breakpoints: tuple[tuple[float, float], ...] = ()

    def table(self, capacity_kwh: float) -> "ChargeTable":
        """The time table of this curve for a battery of `capacity_kwh`."""
        return _table(self, float(capacity_kwh))

    def energy_after(self, b0_kwh: float, hours: float, capacity_kwh: float) -> float:
        """Battery energy after charging `hours` from `b0_kwh` (capped at capacity)."""
        return self.table(capacity_kwh).energy_after(b0_kwh, hours)

    def time_to(self, b0_kwh: float, b1_kwh: float, capacity_kwh: float) -> float:
        """Hours to charge from `b0_kwh` to `b1_kwh` (0 if b1 ≤ b0)."""
        return self.table(capacity_kwh).time_to(b0_kwh, b1_kwh)

    def to_json(self) -> dict:
        if self.kind == "cccv":
            return {"type": "cccv", "peak_kw": self.peak_kw, "floor_kw": self.floor_kw,
                    "efficiency": self.efficiency}
        if self.kind == "linear":
            return {"type": "linear", "power_kw": self.power_kw, "efficiency": self.efficiency}
        return {"type": "piecewise_linear", "breakpoints": [list(p) for p in self.breakpoints]}


class ChargeTable:
    """Piecewise-linear T(b) on sorted knots: exact for piecewise-linear and linear curves."""

    __slots__ = ("capacity", "b", "t", "full_h")

    def __init__(self, b_knots: list[float], t_knots: list[float]):
        self.b = b_knots
        self.t = t_knots
        self.capacity = b_knots[-1]
        self.full_h = t_knots[-1]

    def time_from_empty(self, b_kwh: float) -> float:
        b, t = self.b, self.t
        if b_kwh <= 0.0:
            return 0.0
        if b_kwh >= self.capacity:
            return self.full_h
        k = bisect_right(b, b_kwh) - 1
        return t[k] + (t[k + 1] - t[k]) * (b_kwh - b[k]) / (b[k + 1] - b[k])

    def energy_from_time(self, hours: float) -> float:
        b, t = self.b, self.t
        if hours <= 0.0:
            return 0.0
        if hours >= self.full_h:
            return self.capacity
        k = bisect_right(t, hours) - 1
        return b[k] + (b[k + 1] - b[k]) * (hours - t[k]) / (t[k + 1] - t[k])

    def energy_after(self, b0_kwh: float, hours: float) -> float:
        if b0_kwh >= self.capacity:
            return b0_kwh
        return self.energy_from_time(self.time_from_empty(b0_kwh) + hours)

    def time_to(self, b0_kwh: float, b1_kwh: float) -> float:
        if b1_kwh <= b0_kwh:
            return 0.0
        return self.time_from_empty(min(b1_kwh, self.capacity)) - self.time_from_empty(b0_kwh)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)


def _cccv_knots(curve: ChargingCurve, capacity: float) -> tuple[list[float], list[float]]:
    soc = np.linspace(0.0, 1.0, _CCCV_CELLS + 1)
    dt = np.empty(_CCCV_CELLS)
    eta = curve.efficiency
    for k in range(_CCCV_CELLS):
        s0, s1 = soc[k], soc[k + 1]
        mid = 0.5 * (s0 + s1)
        if mid < 0.80:
            # P linear in SoC on this cell (pieces meet at 0.1 and 0.5, which are grid points).
            p0 = cccv_power_kw(s0, curve.peak_kw, curve.floor_kw)
            p1 = cccv_power_kw(s1, curve.peak_kw, curve.floor_kw)
            if abs(p1 - p0) < 1e-12:
                dt[k] = (s1 - s0) / p0
            else:
                dt[k] = (s1 - s0) * math.log(p1 / p0) / (p1 - p0)
        else:
            xs = mid + 0.5 * (s1 - s0) * _GL_X
            inv = np.array([1.0 / cccv_power_kw(x, curve.peak_kw, curve.floor_kw) for x in xs])
            dt[k] = 0.5 * (s1 - s0) * float(inv @ _GL_W)
    t = np.concatenate([[0.0], np.cumsum(dt)]) * capacity / eta
    return (soc * capacity).tolist(), t.tolist()


@lru_cache(maxsize=256)
def _table(curve: ChargingCurve, capacity: float) -> ChargeTable:
    if curve.kind == "cccv":
        b, t = _cccv_knots(curve, capacity)
    elif curve.kind == "linear":
        b, t = [0.0, capacity], [0.0, capacity / (curve.power_kw * curve.efficiency)]
    elif curve.kind == "piecewise_linear":
        t = [p[0] for p in curve.breakpoints]
        b = [p[1] for p in curve.breakpoints]
    else:
        raise ValueError(f"unknown curve kind {curve.kind!r}")
    return ChargeTable(b, t)


def cccv_euler(b0_kwh: float, hours: float, capacity_kwh: float, peak_kw: float, floor_kw: float,
               efficiency: float, dt_h: float = 0.01) -> float:
    """The paper's explicit integration (step dt_h); a reference for tests and plots."""
    b, elapsed = b0_kwh, 0.0
    while elapsed < hours - 1e-12 and b < capacity_kwh:
        step = min(dt_h, hours - elapsed)
        b = min(capacity_kwh, b + efficiency * cccv_power_kw(b / capacity_kwh, peak_kw, floor_kw) * step)
        elapsed += step
    return b
