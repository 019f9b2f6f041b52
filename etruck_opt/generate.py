"""The paper's instance generator (PAPER_FACTS.md), reproducible from a seed.

Per truck: a random start node (not a charger, has outgoing edges) and S delivery nodes whose
hops have nominal energy in [lo, hi] kWh. A sequence is accepted only if it is feasible under
conservative energy (α·e, the minimum buffer, charging to 95 %, at most two charger stops per
hop); after `tries` failed sequences the maximum hop energy shrinks ×0.8 and it retries.
Every station is DC fast: CCCV, 50 kW peak, 25 kW floor, efficiency 0.85, ports from the data.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .charging import ChargingCurve
from .errors import InstanceError
from .instance import Charger, DecisionSettings, Instance, Truck
from .network import Network
from .uncertainty import Uncertainty


@dataclass(frozen=True)
class Profile:
    """The paper's two benchmark families."""

    hop_energy_kwh: tuple[float, float]
    unloading_h: float
    order: str
    return_to_start: bool
    battery_kwh: float = 400.0
    min_energy_frac: float = 0.05


FLEET = Profile((100.0, 250.0), 0.2, "sequential", False)
EVRP = Profile((10.0, 50.0), 0.1, "flexible", True)


def parse_setting(text: str) -> tuple[int, int]:
    """'10T3S' → (10, 3)."""
    m = re.fullmatch(r"\s*(\d+)\s*[Tt]\s*(\d+)\s*[Ss]\s*", text)
    if not m or int(m.group(1)) < 1:
        raise InstanceError("--setting", "setting", f"{text!r} is not of the form NTSS (e.g. 10T3S, 1T20S)")
    return int(m.group(1)), int(m.group(2))


def default_mode(trucks: int, stops: int) -> str:
    """The order mode a setting implies: one truck with ≥ 10 stops is the flexible EVRP benchmark (1T20S)."""
    return "flexible" if trucks == 1 and stops >= 10 else "sequential"


def profile_for(mode: str) -> Profile:
    return EVRP if mode == "flexible" else FLEET


def paper_chargers(net: Network) -> tuple[Charger, ...]:
    curve = ChargingCurve("cccv", peak_kw=50.0, floor_kw=25.0, efficiency=0.85)
    if not net.stations:
        raise InstanceError("--network", "stations", "the network lists no charging stations")
    return tuple(Charger(node=s, ports=p, curve=curve, name=k) for s, p, k in net.stations)


class _Feasibility:
    """Conservative reachability between nodes with up to two charger stops."""

    def __init__(self, net: Network, chargers: np.ndarray, alpha: float, cap: float, bmin: float):
        e = np.nan_to_num(net.energy_kwh, nan=np.inf) * alpha
        self.e = e
        self.c = chargers
        self.full = 0.95 * cap - bmin  # usable energy after charging to 95 %
        self.ecc = e[np.ix_(chargers, chargers)] < self.full
        self.bmin = bmin

    def hop(self, u: int, v: int, usable: float) -> float | None:
        """Usable energy left on arrival at v (best option), or None if infeasible."""
        e, c = self.e, self.c
        best = usable - e[u, v] if e[u, v] < usable else -np.inf
        first = e[u, c] < usable
        last_ok = e[c, v] < self.full
        if first.any():
            via1 = first & last_ok
            if via1.any():
                best = max(best, self.full - e[c[via1], v].min())
            second = (first[:, None] & self.ecc).any(axis=0) & last_ok
            if second.any():
                best = max(best, self.full - e[c[second], v].min())
        return None if best == -np.inf else float(best)


def generate_instance(net: Network, n_trucks: int, n_stops: int, mode: str = "sequential", seed: int = 0,
                      network_path: str | None = None, profile: Profile | None = None,
                      decision: DecisionSettings | None = None, tries: int = 20, name: str | None = None) -> Instance:
    prof = profile or profile_for(mode)
    decision = decision or DecisionSettings()
    rng = np.random.default_rng(seed)
    chargers = paper_chargers(net)
    idx = net.index
    cidx = np.array([idx[c.node] for c in chargers])
    is_charger = np.zeros(net.n, dtype=bool)
    is_charger[cidx] = True
    has_out = (~np.isnan(net.time_h)).sum(axis=1) > 1
    candidates = np.flatnonzero(~is_charger & has_out)
    if len(candidates) < n_stops + 1:
        raise InstanceError("--network", "nodes", f"only {len(candidates)} candidate nodes for {n_stops} stops")
    cap = prof.battery_kwh
    bmin = prof.min_energy_frac * cap
    feas = _Feasibility(net, cidx, decision.alpha, cap, bmin)
    energy = np.nan_to_num(net.energy_kwh, nan=np.inf)
    trucks = []
    for i in range(n_trucks):
        start, stops = _sequence(rng, candidates, energy, feas, n_stops, prof, cap - bmin, tries)
        order_stops = [net.nodes[s] for s in stops]
        trucks.append(Truck(
            id=f"T{i}", battery_kwh=cap, min_energy_kwh=bmin, initial_energy_kwh=cap, start=net.nodes[start],
            deliveries=tuple(order_stops), order=prof.order,
            end=net.nodes[start] if prof.return_to_start else None,
        ))
    return Instance(
        name=name or f"{n_trucks}T{n_stops}S-{mode}-seed{seed}", network=net, chargers=chargers,
        trucks=tuple(trucks), unloading_h=prof.unloading_h, uncertainty=Uncertainty(), decision=decision,
        network_path=network_path,
    )


def _sequence(rng: np.random.Generator, candidates: np.ndarray, energy: np.ndarray, feas: _Feasibility,
              n_stops: int, prof: Profile, usable0: float, tries: int) -> tuple[int, list[int]]:
    lo, hi = prof.hop_energy_kwh
    for _level in range(40):
        for _ in range(tries):
            start = int(rng.choice(candidates))
            seq = _attempt(rng, start, candidates, energy, feas, n_stops, lo, hi, usable0, prof.return_to_start)
            if seq is not None:
                return start, seq
        hi *= 0.8
        lo = min(lo, 0.5 * hi)
    raise InstanceError("--network", "deliveries", "no feasible delivery sequence found (network too sparse?)")


def _attempt(rng, start, candidates, energy, feas, n_stops, lo, hi, usable, back) -> list[int] | None:
    seq: list[int] = []
    used = {start}
    u = start
    for _ in range(n_stops):
        row = energy[u, candidates]
        ok = (row >= lo) & (row <= hi)
        pool = [int(v) for v in candidates[ok] if int(v) not in used]
        if not pool:
            return None
        v = pool[int(rng.integers(len(pool)))]
        usable = feas.hop(u, v, usable)
        if usable is None:
            return None
        seq.append(v)
        used.add(v)
        u = v
    if back and n_stops and feas.hop(u, start, usable) is None:
        return None
    return seq
