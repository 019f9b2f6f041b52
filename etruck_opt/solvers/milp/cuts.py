"""Cuts for the flexible MILP (`arc_model.Model`, `segments.SegmentModel`): DFJ subtour row
generation on the LP relaxation, and a lower bound on the number of charger stops from a
minimum-energy tour.

* `dfj_rounds`: relax the binaries, solve the LP, separate violated subtour constraints
  Σ_{p,q∈S} y_pq ≤ |S| − 1 exactly (a max-flow from the start to every delivery on the support
  graph, the terminal merged into the start), add them, repeat; then restore the binaries. The
  cuts stay in the MIP (they are valid for every route).
* `min_charges_tour`: every route with k charger stops spends at most b0 − b_min + k·(cap − b_min)
  of α-scaled energy between its stops (the conservative chain restarts at each target ≤ cap and
  never drops below b_min), so k ≥ ⌈(E* − (b0 − b_min)) / (cap − b_min)⌉ with E* the minimum
  α-energy of a Hamiltonian path start → deliveries → terminal, each arc at its cheapest option.
  E* is bounded from below by a small ATSP (HiGHS, subtours eliminated lazily); any valid lower
  bound (the dual bound when the time cap is hit) keeps the cut valid.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .builder import value


@dataclass(frozen=True)
class CutRounds:
    """What a row-generation loop did: LP rounds, rows added, the last LP value (None if none)."""

    rounds: int
    cuts: int
    lp: float | None


def quiet_highs():
    """A highspy.Highs with its output off (it prints a banner on stdout when constructed)."""
    import highspy
    from pyomo.common.tee import capture_output

    with capture_output(capture_fd=True):
        h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    return h


def separate_dfj(spec, y_val: dict[tuple[int, int], float], tol: float = 1e-4) -> list[frozenset]:
    """Delivery sets S whose subtour constraint the arc values y_val violate (by > tol)."""
    import networkx as nx

    term = spec.terminal
    G = nx.DiGraph()
    for (p, q), v in y_val.items():
        if v <= 1e-9:
            continue
        qq = 0 if q == term else q
        if G.has_edge(p, qq):
            G[p][qq]["capacity"] += v
        else:
            G.add_edge(p, qq, capacity=v)
    dels = [p for p, s in enumerate(spec.stops) if s.kind == "delivery"]
    out: list[frozenset] = []
    for k in dels:
        if k not in G or 0 not in G:
            continue
        f, (_, side) = nx.minimum_cut(G, 0, k)
        if f < 1.0 - tol:
            S = frozenset(side) - {0}
            if len(S) >= 2 and S not in out:
                out.append(S)
    return out


def cut_rounds(model, separate, time_cap: float, max_rounds: int = 50) -> CutRounds:
    """Row generation on the LP relaxation of `model`: add the rows `separate()` returns (Pyomo relations) for
    each LP point until none or the time cap, then restore the binaries; the rows stay, so they must be valid
    for every integer solution."""
    import pyomo.environ as pe

    t_end = time.perf_counter() + time_cap
    m = model.m
    bins = list(m.y.values())
    bounds = [(v.lb, v.ub) for v in bins]
    for v in bins:  # the LP relaxation: [lb, ub] ∩ [0, 1] as reals
        v.domain = pe.Reals
        v.setlb(max(0.0, v.lb if v.lb is not None else 0.0))
        v.setub(min(1.0, v.ub if v.ub is not None else 1.0))
    rounds = n_cuts = 0
    lp = None
    try:
        while rounds < max_rounds and time.perf_counter() < t_end:
            r = model.run(max(0.05, t_end - time.perf_counter()), warm=False)
            if r.status != "optimal":
                break
            lp = r.objective
            rounds += 1
            rows = separate()
            for row in rows:
                model.add(row)
            n_cuts += len(rows)
            if not rows:
                break
    finally:
        for v, (lb, ub) in zip(bins, bounds):
            v.domain = pe.Binary
            v.setlb(lb)
            v.setub(ub)
    return CutRounds(rounds, n_cuts, lp)


def dfj_separator(y_ofs: list[tuple[Any, dict]]):
    """Subtour rows violated at the current LP point, for all trucks in y_ofs: (spec, {(p, q):
    y expression}); each set once."""
    seen: set = set()

    def separate() -> list:
        rows = []
        for spec, y_of in y_ofs:
            vals = {k: value(y) for k, y in y_of.items()}
            for S in separate_dfj(spec, vals):
                key = (spec.index, S)
                if key in seen:
                    continue
                seen.add(key)
                terms = [y_of[(p, q)] for p in S for q in S if p != q and (p, q) in y_of]
                if len(terms) > len(S) - 1:
                    rows.append(sum(terms) <= len(S) - 1)
        return rows

    return separate


def dfj_rounds(model, y_ofs: list[tuple[Any, dict]], time_cap: float, max_rounds: int = 50) -> CutRounds:
    """Row generation of subtour cuts on the LP relaxation of `model` (all trucks in y_ofs:
    (spec, {(p, q): y expression}))."""
    return cut_rounds(model, dfj_separator(y_ofs), time_cap, max_rounds)


def min_tour_energy(spec, time_cap: float = 2.0, stops: int = 0) -> float:
    """A lower bound on the α-energy of any route of a flexible truck that makes at least `stops`
    charger stops (each arc at its cheapest option with that many chargers; 0 when it cannot be
    computed)."""
    import highspy

    term = spec.terminal
    arcs = []  # (p, q, α-energy, chargers)
    for p, a in spec.arcs.items():
        for q, opts in a:
            best: dict[int, float] = {}
            for o in opts:
                best[o.m] = min(best.get(o.m, math.inf), sum(o.e))
            for m_, e in sorted(best.items()):
                if not any(m2 >= m_ and e2 <= e for m2, e2 in best.items() if (m2, e2) != (m_, e)):
                    arcs.append((p, 0 if q == term else q, e, m_))
    if not arcs or any(e < 0 for _, _, e, _ in arcs):
        return 0.0  # gains: the chain argument below would need their clipping at capacity
    n = len(spec.stops) - 1  # the terminal merged into the start
    h = quiet_highs()
    h.setOptionValue("threads", 1)
    na = len(arcs)
    idx = np.arange(na, dtype=np.int32)
    for _ in range(na):
        h.addVar(0.0, 1.0)
    h.changeColsCost(na, idx, np.array([e for _, _, e, _ in arcs], dtype=float))
    h.changeColsIntegrality(na, idx, np.array([highspy.HighsVarType.kInteger] * na))
    for v in range(n):
        o = np.array([i for i, a in enumerate(arcs) if a[0] == v], dtype=np.int32)
        ii = np.array([i for i, a in enumerate(arcs) if a[1] == v], dtype=np.int32)
        h.addRow(1.0, 1.0, len(o), o, np.ones(len(o)))
        h.addRow(1.0, 1.0, len(ii), ii, np.ones(len(ii)))
    if stops > 0:
        ch = np.array([i for i, a in enumerate(arcs) if a[3]], dtype=np.int32)
        if not len(ch):
            return math.inf
        h.addRow(float(stops), np.inf, len(ch), ch, np.array([float(arcs[i][3]) for i in ch]))
    t_end = time.perf_counter() + time_cap
    best = 0.0
    while True:
        h.setOptionValue("time_limit", float(max(0.1, t_end - time.perf_counter())))
        h.run()
        info = h.getInfo()
        st = h.getModelStatus()
        if st == highspy.HighsModelStatus.kInfeasible:
            return math.inf
        if st != highspy.HighsModelStatus.kOptimal:
            bd = info.mip_dual_bound
            return max(best, float(bd)) if np.isfinite(bd) else best
        x = h.getSolution().col_value
        best = max(best, float(info.objective_function_value))
        succ = {arcs[i][0]: arcs[i][1] for i in range(na) if x[i] > 0.5}
        seen: set = set()
        comps = []
        for s in range(n):
            if s in seen:
                continue
            c, u = [], s
            while u not in seen:
                seen.add(u)
                c.append(u)
                u = succ[u]
            comps.append(c)
        if len(comps) == 1 or time.perf_counter() >= t_end:
            return best  # an optimal relaxation value is a bound; with one component it is E*
        for c in comps:
            if 0 in c:
                continue
            S = set(c)
            r = np.array([i for i, a in enumerate(arcs) if a[0] in S and a[1] in S], dtype=np.int32)
            h.addRow(-np.inf, len(S) - 1.0, len(r), r, np.ones(len(r)))


def min_charges_tour(spec, time_cap: float = 2.0, max_stops: int = 8) -> int:
    """The smallest k with k ≥ ⌈(E*(k) − (b0 − b_min)) / (cap − b_min)⌉, E*(k) the least α-energy of a route with
    ≥ k charger stops (`min_tour_energy`): a route with k stops spends at least E*(k) and at most
    b0 − b_min + k·(cap − b_min), so no route has fewer. E*(k) grows with k by the detours to the chargers."""
    per = spec.cap - spec.bmin
    if per <= 0 or spec.start_charger >= 0:
        return 0
    t_end = time.perf_counter() + time_cap
    k = 0
    while k < max_stops:
        left = t_end - time.perf_counter()
        if left <= 0.05:
            break
        need = min_tour_energy(spec, left, stops=k) - (spec.b0 - spec.bmin)
        if need == math.inf:
            return k  # no route with k stops at all: nothing better to state cheaply
        need_k = 0 if need <= 0 else int(math.ceil(need / per - 1e-9))
        if need_k <= k:
            return k
        k = need_k
    return k
