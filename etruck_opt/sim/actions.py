"""The fixed action space and the feasible action set of the active truck (paper §4.1.2).

Action indices, for an instance with C chargers, at most D deliveries per truck and H durations:
  [0, C)            drive to charger k
  [C, C + D)        drive to delivery slot j of the active truck (its j-th listed delivery)
  C + D             drive to the truck's end node (flexible return to depot, or a fixed end)
  [C + D + 1, +H)   charge for durations_h[h] hours (only at a charger, holding a port)

Feasibility: drive to v only if α·e(n, v) < b − b_min; deliveries are the next one (sequential)
or any remaining one (flexible); with `require_reachable_charger` a delivery is offered only if,
conservatively, a charger (or the end, or nothing) is still reachable after it; chargers are the
k_chg *reachable* ones (α·e < b − b_min) with the smallest detour Δ = x(n,c) + x(c,r) − x(n,r)
toward the reference stop r (x is energy or time per `detour_metric`); after charging the truck
must leave.

Screening among the reachable chargers (rather than taking the k_chg smallest detours and then
dropping the unreachable ones) keeps the two rules consistent: the charger that made a delivery
admissible is still offered after it. With the other order, on California 10T3S 3 of 60 GraphPPO
episodes stranded a truck at a delivery with "no feasible action" although a charger was in
reach, and trucks could shuttle between two chargers whose screened sets held only each other.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..instance import Instance

NAV_CHARGER, NAV_DELIVERY, NAV_END, CHARGE = range(4)


@dataclass(frozen=True)
class ActionSpace:
    n_chargers: int
    max_deliveries: int
    durations: tuple[float, ...]

    @staticmethod
    def of(inst: Instance) -> "ActionSpace":
        return ActionSpace(len(inst.chargers), inst.max_stops, inst.decision.charge_durations_h)

    @property
    def end_action(self) -> int:
        return self.n_chargers + self.max_deliveries

    @property
    def charge0(self) -> int:
        return self.n_chargers + self.max_deliveries + 1

    @property
    def n(self) -> int:
        return self.charge0 + len(self.durations)

    def kind(self, a: int) -> int:
        if a < self.n_chargers:
            return NAV_CHARGER
        if a < self.end_action:
            return NAV_DELIVERY
        return NAV_END if a == self.end_action else CHARGE

    def target_node(self, sim: Any, i: int, a: int) -> int:
        """Network node index a navigation action of truck i drives to."""
        if a < self.n_chargers:
            return sim.charger_node[a]
        if a < self.end_action:
            return sim.stops[i][a - self.n_chargers]
        return sim.end_node[i]

    def describe(self, sim: Any, i: int, a: int) -> str:
        nodes = sim.instance.network.nodes
        if a >= self.charge0:
            return f"charge {self.durations[a - self.charge0]:g} h"
        return f"drive to {nodes[self.target_node(sim, i, a)]}"


class _Static:
    """Per-simulator precomputation: nearest-charger energy per node, detour ranking cache."""

    def __init__(self, sim: Any):
        inst = sim.instance
        net = inst.network
        cn = np.array(sim.charger_node, dtype=int)
        self.cn = cn
        e = np.nan_to_num(net.energy_kwh, nan=np.inf)
        if len(cn):
            ec = e[:, cn].copy()
            ec[cn, np.arange(len(cn))] = np.inf  # a charger does not count as reachable from itself
            self.min_charger_energy = ec.min(axis=1).tolist()
        else:
            self.min_charger_energy = [math.inf] * net.n
        metric = np.nan_to_num(net.energy_kwh if inst.decision.detour_metric == "energy" else net.time_h, nan=np.inf)
        self.metric = metric
        self.k = inst.decision.k_chg
        self.cache: dict[tuple[int, int], list[int]] = {}

    def ranking(self, n: int, r: int) -> list[int]:
        """Every charger other than n (finite detour), by increasing detour from n toward r."""
        key = (n, r)
        out = self.cache.get(key)
        if out is None:
            m, cn = self.metric, self.cn
            if r < 0:
                det = m[n, cn]
            else:
                det = m[n, cn] + m[cn, r] - m[n, r]
            order = np.argsort(det, kind="stable")
            out = [int(k) for k in order if cn[k] != n and np.isfinite(det[k])]
            self.cache[key] = out
        return out

    def chargers_toward(self, n: int, r: int, en_row: Any, alpha: float, avail: float, charger_node: Any) -> list[int]:
        """The k_chg reachable chargers (α·en_row[node] < avail, avail = b − b_min) with the
        smallest detour from n toward r."""
        out: list[int] = []
        if self.k <= 0:
            return out
        for k in self.ranking(n, r):
            if alpha * en_row[charger_node[k]] < avail:
                out.append(k)
                if len(out) == self.k:
                    break
        return out


def precomputed(sim: Any) -> _Static:
    """The simulator's per-instance precomputation (nearest-charger energies, detour rankings), built on
    first use and kept on the simulator."""
    st = sim.__dict__.get("_static")
    if st is None:
        st = sim._static = _Static(sim)
    return st


def _drives(sim: Any, i: int, b: float, acts: list[int], eb: list[float], et: list[float]) -> None:
    """Append truck i's feasible drives from its node with energy b (deliveries, end, chargers)."""
    st = precomputed(sim)
    sp = sim.space
    n = sim.node[i]
    cap = sim.cap[i]
    avail = b - sim.bmin[i]
    alpha = sim.alpha
    en_row = sim.en[n]
    tau_row = sim.tau[n]
    t = sim.t
    rem = sim.remaining[i]
    end = sim.end_node[i]
    stops = sim.stops[i]
    C = sp.n_chargers
    require = sim.instance.decision.require_reachable_charger
    mce = st.min_charger_energy
    if sim.flexible[i]:
        cands = rem
        ref = min(rem, key=tau_row.__getitem__) if rem else end
    else:
        cands = rem[:1]
        ref = rem[0] if rem else end
    left_after = len(rem) - 1
    for v in cands:
        e = en_row[v]
        need = alpha * e
        if need < avail:
            if require and (left_after > 0 or end >= 0):
                after = avail - need
                if not (alpha * mce[v] < after or (left_after == 0 and (end == v or alpha * sim.en[v][end] < after))):
                    continue
            acts.append(C + stops.index(v))
            eb.append(min(cap, b - e))
            et.append(t + tau_row[v])
    if not rem and end >= 0 and end != n:
        e = en_row[end]
        if alpha * e < avail:
            acts.append(sp.end_action)
            eb.append(min(cap, b - e))
            et.append(t + tau_row[end])
    cnode = sim.charger_node
    for k in st.chargers_toward(n, ref, en_row, alpha, avail, cnode):
        e = en_row[cnode[k]]
        acts.append(k)
        eb.append(min(cap, b - e))
        et.append(t + tau_row[cnode[k]])


def feasible_actions(sim: Any, i: int) -> list[int]:
    """Fill sim.feasible / est_energy / est_time for truck i; return the feasible action list."""
    sp = sim.space
    b = sim.energy[i]
    cap = sim.cap[i]
    t = sim.t
    acts: list[int] = []
    eb: list[float] = []
    et: list[float] = []
    _drives(sim, i, b, acts, eb, et)
    kp = sim.port[i]
    if kp >= 0 and not sim.just_charged[i] and b < cap:
        table = sim.tables[i][kp]
        t0 = table.time_from_empty(b)
        c0 = sp.charge0
        for h_idx, h in enumerate(sp.durations):
            acts.append(c0 + h_idx)
            if t0 + h >= table.full_h:
                eb.append(cap)
                et.append(t + table.full_h - t0)
            else:
                eb.append(table.energy_from_time(t0 + h))
                et.append(t + h)
    sim.feasible = acts
    sim.est_energy = eb
    sim.est_time = et
    return acts


def charged_energy(sim: Any, i: int, hours: float) -> float:
    """Truck i's energy after charging `hours` at the port it holds (the simulator's own timing)."""
    table = sim.tables[i][sim.port[i]]
    t0 = table.time_from_empty(sim.energy[i])
    return sim.cap[i] if t0 + hours >= table.full_h else max(sim.energy[i], table.energy_from_time(t0 + hours))


def strands(sim: Any, i: int, energy: float) -> bool:
    """Whether truck i, leaving its node with `energy` after a charge (it must then drive on), would
    have no feasible drive: such a charge ends the truck with "no feasible action". Every drive rule
    is a threshold on the energy, so more energy never strands a truck that less did not."""
    acts: list[int] = []
    _drives(sim, i, energy, acts, [], [])
    return not acts


def drive_action(sim: Any, i: int, v: int, acts: list[int]) -> Any:
    """Truck i should drive to node v: the offered action that does it, else ("drive", v) for
    Simulator.step_drive (a node the screening does not offer)."""
    sp = sim.space
    k = sim.charger_at[v]
    if k >= 0 and k in acts:
        return k
    rem = sim.remaining[i]
    if v in rem:
        a = sp.n_chargers + sim.stops[i].index(v)
        if a in acts:  # sequential trucks are offered only their next stop
            return a
    if v == sim.end_node[i] and not rem and sp.end_action in acts:
        return sp.end_action
    return ("drive", v)
