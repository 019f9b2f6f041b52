"""Travel-time, energy and unloading noise (PAPER_FACTS.md), with common random numbers.

Every draw is a pure function of a key: (scenario seed, truck, from, to, half-hour bucket of the
departure, repeat), where `repeat` counts earlier identical (from, to, bucket) trips of that
truck in the episode. Two methods whose trucks make the same trip at the same time in the same
scenario therefore see the same realised time and energy, whatever they did before. The key is
hashed with SplitMix64 into two uniforms and turned into two normals by Box–Muller; no global
or stateful generator is involved, so results are identical in any process.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

_MASK = (1 << 64) - 1
_TWO_PI = 2.0 * math.pi
_INV_2_53 = 1.0 / (1 << 53)


def _mix(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def key_normals(*key: int) -> tuple[float, float]:
    """Two independent standard normals determined by the integer key."""
    h = 0x243F6A8885A308D3
    for k in key:
        h = _mix(h ^ (k & _MASK))
    u1 = ((h >> 11) + 0.5) * _INV_2_53
    h2 = _mix(h)
    u2 = (h2 >> 11) * _INV_2_53
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(_TWO_PI * u2), r * math.sin(_TWO_PI * u2)


@dataclass(frozen=True)
class TravelNoise:
    cv: float = 0.15
    rush_multiplier: float = 2.0
    sigma_cap_h: float = 1.0
    clip: tuple[float, float] = (0.85, 2.5)
    rush_windows_h: tuple[tuple[float, float], ...] = ((7.0, 9.0), (17.0, 19.0))


@dataclass(frozen=True)
class EnergyNoise:
    traffic_coupling: float = 0.5
    noise_cv: float = 0.05
    clip: tuple[float, float] = (0.90, 1.20)


@dataclass(frozen=True)
class UnloadingNoise:
    enabled: bool = False
    cv: float = 0.2
    business_multiplier: float = 1.5
    business_hours_h: tuple[float, float] = (9.0, 17.0)
    std_cap_h: float = 0.25
    clip: tuple[float, float] = (0.75, 1.5)
    floor_h: float = 0.1


@dataclass(frozen=True)
class Uncertainty:
    """The uncertainty model of an instance; `enabled=False` is the deterministic mode."""

    enabled: bool = True
    travel: TravelNoise = field(default_factory=TravelNoise)
    energy: EnergyNoise = field(default_factory=EnergyNoise)
    unloading: UnloadingNoise = field(default_factory=UnloadingNoise)

    def rush_fraction(self, depart_h: float, duration_h: float) -> float:
        """Exact fraction of [depart, depart + duration] inside the daily rush windows."""
        if duration_h <= 0.0:
            h = depart_h % 24.0
            return 1.0 if any(a <= h <= b for a, b in self.travel.rush_windows_h) else 0.0
        windows = self.travel.rush_windows_h
        return (_in_windows(depart_h + duration_h, windows) - _in_windows(depart_h, windows)) / duration_h

    def trip(self, tau_h: float, e_kwh: float, depart_h: float, z1: float, z2: float) -> tuple[float, float]:
        """Realised (time, energy) of a trip with nominal (tau, e) departing at `depart_h`."""
        tr, en = self.travel, self.energy
        f = self.rush_fraction(depart_h, tau_h)
        sigma = min(tr.sigma_cap_h, tr.cv * tau_h * (1.0 + (tr.rush_multiplier - 1.0) * f))
        lo, hi = tr.clip[0] * tau_h, tr.clip[1] * tau_h
        t = min(hi, max(lo, tau_h + sigma * z1))
        ratio = t / tau_h if tau_h > 0 else 1.0
        e = e_kwh * (1.0 + en.traffic_coupling * (ratio - 1.0)) + en.noise_cv * e_kwh * z2
        a, b = en.clip[0] * e_kwh, en.clip[1] * e_kwh
        if a > b:
            a, b = b, a
        return t, min(b, max(a, e))

    def unloading_time(self, u0_h: float, at_h: float, z: float) -> float:
        """Realised unloading time (nominal when unloading noise is off)."""
        un = self.unloading
        if not (self.enabled and un.enabled) or u0_h <= 0.0:
            return u0_h
        hour = at_h % 24.0
        busy = un.business_hours_h[0] <= hour < un.business_hours_h[1]
        std = un.cv * u0_h * (un.business_multiplier if busy else 1.0)
        std = min(std, un.std_cap_h)
        q = min(un.clip[1] * u0_h, max(un.clip[0] * u0_h, u0_h + std * z))
        return max(un.floor_h, q)


def _in_windows(x_h: float, windows: tuple[tuple[float, float], ...]) -> float:
    """Hours of [0, x] that lie inside the daily windows (x ≥ 0)."""
    days, rest = divmod(x_h, 24.0)
    per_day = sum(b - a for a, b in windows)
    return days * per_day + sum(min(max(rest - a, 0.0), b - a) for a, b in windows)
