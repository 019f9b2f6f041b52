"""Charge-to-need candidates: charge just enough for the next k deliveries, at the α margin.

The simulator's charge actions are fixed durations (paper: 1…12 h), so a policy that wants the
energy a planner would charge rounds up to the next hour. These candidates add, at a decision where
charging is allowed, "charge until b = b_min + α·(energy to drive through the next k remaining
deliveries, then to a station toward the (k+1)-th, or to the end after the last)" for
k = 1 … `k_max` and for the whole remaining route. The station after the k-th delivery is the one
with the smallest detour toward the next delivery (the first the simulator's screening offers), or,
when that needs more than a full battery, the nearest one (what the screening requires for the
delivery to be offered). A candidate that asks no charge, or as much as a full battery, is left out
(the durations cover it).

A candidate is executed with `Simulator.step_charge(hours)`; in a policy's action list it has the
id `space.n + j` (past the simulator's action ids), its hours in `StateGraph.need_h[j]`.

The route a flexible truck is expected to drive is nearest-neighbour from where it is. Its
reference tour (`reference_tour`, what the tour feature of `graph_obs` measures against) is not
used here: candidates along it trained a worse 1T20S policy (docs/benchmarks.md).
"""
from __future__ import annotations

from typing import Any

from ..sim.actions import precomputed
from ..solvers.heuristics.tsp import short_tour

_MARGIN_KWH = 1e-6  # above the α-level, so that the simulator's strict test α·e < b − b_min holds
_SAME_H = 1e-3  # candidates closer than this are one


def reference_tour(sim: Any, i: int) -> list[int]:
    """Truck i's deliveries in a short tour from its start to its end by travel time (nearest
    neighbour, 2-opt, or-opt, 2-opt). It depends on the instance alone: made once per simulator."""
    tours = sim.__dict__.setdefault("_reference_tours", {})
    tour = tours.get(i)
    if tour is None:
        end = sim.end_node[i] if sim.end_node[i] >= 0 else None
        tour = tours[i] = short_tour(sim.tau, sim.start_node[i], sim.stops[i], end)
    return tour


def route_order(sim: Any, i: int) -> list[int]:
    """Truck i's remaining deliveries in the order it is expected to serve them: the listed order
    (sequential), or nearest-neighbour by travel time from where it is (flexible)."""
    rem = list(sim.remaining[i])
    if not sim.flexible[i] or len(rem) < 2:
        return rem
    out, here, tau = [], sim.node[i], sim.tau
    while rem:
        v = min(rem, key=tau[here].__getitem__)
        out.append(v)
        rem.remove(v)
        here = v
    return out


def need_charges(sim: Any, i: int, k_max: int) -> list[tuple[float, float]]:
    """(hours, energy after) of truck i's charge-to-need candidates now; [] unless charging is
    feasible for it (it holds a port and has not just charged)."""
    if k_max <= 0 or sim.port[i] < 0 or sim.just_charged[i]:
        return []
    b, cap = sim.energy[i], sim.cap[i]
    if not b < cap:
        return []
    st = precomputed(sim)
    table = sim.tables[i][sim.port[i]]
    t0 = table.time_from_empty(b)
    en, alpha, bmin = sim.en, sim.alpha, sim.bmin[i]
    order = route_order(sim, i)
    end = sim.end_node[i]
    cnode = sim.charger_node
    out: list[tuple[float, float]] = []
    here, drive = sim.node[i], 0.0
    legs = order + ([end] if end >= 0 and (not order or order[-1] != end) else [])
    for k, v in enumerate(legs):
        drive += en[here][v]
        here = v
        last = k == len(legs) - 1
        if not last and k + 1 > k_max and k + 1 < len(order):
            continue
        if last:
            tail = 0.0
        else:
            ranked = st.ranking(v, legs[k + 1])
            if not ranked:
                continue
            tail = en[v][cnode[ranked[0]]]
            if not bmin + alpha * (drive + tail) + _MARGIN_KWH < cap:
                tail = st.min_charger_energy[v]  # the nearest station instead, as the screening demands
        target = bmin + alpha * (drive + tail) + _MARGIN_KWH
        if not b < target < cap:
            continue
        hours = table.time_from_empty(target) - t0
        if hours > 0.0 and all(abs(hours - h) > _SAME_H for h, _ in out):
            out.append((hours, target))
    return out


def command(sim: Any, a: int, need_h: tuple[float, ...]) -> int | tuple[str, float]:
    """What a policy returns for action id `a`: the id itself, or ("charge", hours) for candidate j
    (id space.n + j), which the runner executes with `step_charge`."""
    n = sim.space.n
    return int(a) if a < n else ("charge", need_h[a - n])


def take(sim: Any, a: int, need_h: tuple[float, ...]) -> float:
    """Step the simulator with action id `a` (a candidate by `step_charge`); the step's reward."""
    n = sim.space.n
    return sim.step(a) if a < n else sim.step_charge(need_h[a - n])
