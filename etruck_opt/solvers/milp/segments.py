"""Segment formulation of one flexible truck: the route cut at its charges.

Why: in the arc formulation (`arc_model.Model`) the battery runs along the route through big-M
rows, so its LP relaxation hardly sees that the energy between two charges is limited; where the
chargers lie far from the deliveries it spreads the charging detours thin over fractional options
and its bound stays far below the best route.

Here a route with J charges is J + 1 *segments*: segment 0 leaves the start with b0, segment
r ≥ 1 leaves the charger of boundary r at the charge's target level y_r, and each ends at the
charger of the next boundary or at the end node. Every segment has its own copy of the arcs
(like the vehicles of a vehicle-indexed VRP), so its energy is a knapsack without big-M:
y_r − Σ_arcs ê·x^r ≥ b_min (conservative, α-scaled) and the nominal arrival N_{r+1} ≤ y_r −
Σ e·x^r, from which the charge's time T(y) − T(N) is measured on the same PWL of the curve as in
the arc model (exact from below at the arrival, from above at the target).

    variables   x[r, p→q] (deliveries), start → q, charger k → q (segment r ≥ 1), p → charger k
                (boundary r + 1), p → end; empty segments: start → k, k → k' (two charges in a
                row; at most K − 1 in a row: K chargers per leg), k → end; u_j (boundary j
                active), w[j, k] (its charger), N_j, y_j (per curve group).
    rows        flow per segment and boundary, each delivery in one segment; the segment
                knapsacks (both chains); conservative levels B_p per delivery for the
                reachable-charger reserve (one row per trip over all segments, smallest big-M);
                MTZ on arrival times against subtours, plus, separated on the LP relaxation,
                the DFJ rows (chargers merged into the start) and per-segment connectivity
                rows x^r(δ⁻(S)) ≥ in^r(q) (`gsec_separator`).
    objective   Σ travel times + Σ charging times + unloading (= the arc model's finish).
    tail        (optional) segment J may charge again on the way: the arc model's charger
                options as arcs of segment J with their fastest time and least energies, a
                refill of ≤ cap − b_min per charger, the level after them ≤ cap − last hop, and
                a charging time ≥ n·φ(E/n) (`_tail_rows`). With it the model holds every route
                with ≥ J charges; without it, exactly J (u_j fixed to 1).

It is a *relaxation* of the arc model for its class of routes (its arcs are the first and last
hops of the arc model's options, combined freely; gains are not clipped at capacity; the
horizon, max duration and discrete durations are left out), so its dual bound is a valid lower
bound for that class. `charge_classes.solve_segments` partitions the routes by their number of
charges (exact classes k_min … m_inc and a tail class), bounds each with the incumbent as
cutoff, and re-solves a better route in the arc model with its visiting order fixed
(`Model.solve_order`), which gives the plan: the plan is always the arc model's (it agrees with
the simulator). Measured figures: docs/benchmarks.md.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .builder import Builder, value
from .context import Ctx
from .cuts import CutRounds, cut_rounds, dfj_separator
from .types import EPS_KWH, Settings, TruckSpec


class SegmentModel(Builder):
    """One flexible truck with up to J charges (see the module docstring)."""

    def __init__(self, ctx: Ctx, spec: TruckSpec, J: int, settings: Settings, k_min: int = 0, tail: bool = True):
        import pyomo.environ as pe

        self.ctx, self.spec, self.settings, self.J = ctx, spec, settings, J
        m = self.m = pe.ConcreteModel()
        m.v = pe.VarList()
        m.y = pe.VarList(domain=pe.Binary)
        m.c = pe.ConstraintList()
        self._build(k_min, tail)
        m.obj = pe.Objective(expr=self.finish, sense=pe.minimize)

    # ------------------------------------------------------------------ arcs
    def _hops(self) -> tuple[set, set, set, set, set]:
        """The arc model's charger hops: (p, k) first hops, (k, q) last hops, (k, k') middle
        hops, and which of them leave the start / reach the terminal."""
        first, last, mid = set(), set(), set()
        for p, arcs in self.spec.arcs.items():
            for q, opts in arcs:
                for o in opts:
                    if o.m:
                        first.add((p, o.chargers[0]))
                        last.add((o.chargers[-1], q))
                        mid.update(zip(o.chargers, o.chargers[1:]))
        return first, last, mid, {k for p, k in first if p == 0}, {k for k, q in last if q == self.spec.terminal}

    def _build(self, k_min: int, tail: bool) -> None:
        ctx, spec, J, K = self.ctx, self.spec, self.J, max(1, self.settings.K)
        E, En, T, cn = ctx.energy_alpha, ctx.energy, ctx.time, ctx.charger_nodes
        cap, bmin, margin = spec.cap, spec.bmin, EPS_KWH
        stops = spec.stops
        term = spec.terminal
        sink = stops[term].kind == "sink"
        dels = [p for p, s in enumerate(stops) if s.kind == "delivery"]
        node = {p: stops[p].node for p in range(len(stops))}

        def e_(a, b):  # α-scaled, nominal, time of a trip between network nodes (sink: free); no charge
            if b is None:
                return 0.0, 0.0, 0.0, 0
            return float(E[a, b]), float(En[a, b]), float(T[a, b]), 0

        end_node = None if sink else node[term]
        first, last, mid, from_start, to_end = self._hops()
        direct = {(p, q) for p, arcs in spec.arcs.items() for q, opts in arcs if any(not o.m for o in opts)}
        # -------- variables: arcs per segment, with their (α-energy, nominal energy, time)
        self.arcs: list[list[tuple[str, Any, Any, Any, tuple]]] = [[] for _ in range(J + 1)]
        arc = self._arc

        for r in range(J + 1):
            for p in dels:
                for q in dels:
                    if p != q and (p, q) in direct:
                        arc(r, "dd", p, q, e_(node[p], node[q]))
                if (p, term) in direct:
                    arc(r, "de", p, term, e_(node[p], end_node))
            if r == 0:
                for q in dels:
                    if (0, q) in direct:
                        arc(0, "sd", 0, q, e_(node[0], node[q]))
            else:
                for k, q in last:
                    if q in dels:
                        arc(r, "cd", k, q, e_(int(cn[k]), node[q]))
                for k in to_end:
                    arc(r, "ce", k, term, e_(int(cn[k]), end_node))
            if r < J:
                for p, k in first:
                    if p in dels:
                        arc(r, "dc", p, k, e_(node[p], int(cn[k])))
                if r == 0:
                    for k in from_start:
                        arc(0, "sc", 0, k, e_(node[0], int(cn[k])))
                else:
                    for k, k2 in mid:
                        arc(r, "cc", k, k2, e_(int(cn[k]), int(cn[k2])))
        if tail:
            self._tail(dels, first, last, mid, to_end, node, end_node)
        charger_ids = sorted({k for _, k in first} | {k for k, _ in last})
        u = [None] + [self.binary() for _ in range(J)]
        for j in range(1, J + 1):
            if j <= k_min:
                u[j].setlb(1)
            if j > 1:
                self.add(u[j] <= u[j - 1])
        act = [1.0] + u[1:]  # segment r is driven iff boundary r is active (segment 0 always)
        w = self.w = {(j, k): self.binary() for j in range(1, J + 1) for k in charger_ids}
        for j in range(1, J + 1):
            self.add(sum(w[j, k] for k in charger_ids) == u[j])
        # -------- flow
        def out_of(r, kind, a):
            return [x for kd, aa, _, x, _ in self.arcs[r] if kd in kind and aa == a]

        def into(r, kind, b):
            return [x for kd, _, bb, x, _ in self.arcs[r] if kd in kind and bb == b]

        self.add(sum(out_of(0, ("sd", "sc"), 0)) == 1)
        for j in range(1, J + 1):
            for k in charger_ids:
                self.add(sum(into(j - 1, ("dc", "sc", "cc"), k)) == w[j, k])
                self.add(sum(out_of(j, ("cd", "cc", "ce"), k)) == w[j, k])
        for q in dels:
            ins = []
            for r in range(J + 1):
                i_r = into(r, ("dd", "sd", "cd"), q)
                o_r = out_of(r, ("dd", "dc", "de"), q)
                self.add(sum(i_r) == sum(o_r))
                ins.append(sum(i_r))
            self.add(sum(ins) == 1)
        for r in range(J + 1):  # segment r ends at the end node iff it is the last active one
            nxt = u[r + 1] if r < J else 0.0
            self.add(sum(into(r, ("de", "ce"), term)) == act[r] - nxt)
        # at most K chargers in a row: K − 1 empty segments (k → k'), the tail's chained arcs included
        chain = [[x for kd, *_, x, d in self.arcs[r] if kd == "cc" or (kd in ("cd", "ce") and d[3])]
                 for r in range(J + 1)]
        for r in range(1, J + 1):
            win = [x for rr in range(r, min(J + 1, r + K)) for x in chain[rr]]
            if len(win) > 0 and min(J + 1, r + K) - r == K:
                self.add(sum(win) <= K - 1)
        # -------- energy: segment knapsacks (conservative and nominal) and the charges
        self.y_lvl: list[Any] = [spec.b0] + [None] * J
        n_in: list[Any] = [None] * (J + 1)
        charge_t = 0.0
        groups = sorted({ctx.curve_group[k] for k in charger_ids})
        for j in range(1, J + 1):
            nj, yj = 0.0, 0.0
            for g in groups:
                use = sum(w[j, k] for k in charger_ids if ctx.curve_group[k] == g)
                ng, yg, t_in, t_out = self.charge_slot(use, ctx.pwl(g, cap, bmin), cap, bmin + margin)
                charge_t = charge_t + (t_out - t_in)
                nj, yj = nj + ng, yj + yg
            n_in[j], self.y_lvl[j] = nj, yj
        for r in range(J + 1):
            cons = sum(d[0] * x for *_, x, d in self.arcs[r])
            nom = sum(d[1] * x for *_, x, d in self.arcs[r])
            refill = (cap - bmin) * sum(d[3] * x for *_, x, d in self.arcs[r] if d[3])
            self.add(self.y_lvl[r] - cons + refill >= (bmin + margin) * act[r])
            if r and isinstance(refill, float):  # the same without y_r ≤ cap: a knapsack HiGHS can cover
                self.add(cons <= (cap - bmin - margin) * act[r])
            if ctx.alpha != 1.0:
                self.add(self.y_lvl[r] - nom + refill >= (bmin + margin) * act[r])
            if r < J:
                self.add(n_in[r + 1] <= self.y_lvl[r] - nom)
            elif not isinstance(refill, float):
                charge_t = charge_t + self._tail_rows(r, cons, nom, groups, act[r])
        # -------- per-delivery levels for the reachable-charger reserve
        ypq: dict[tuple[int, int], Any] = {}
        for r in range(J + 1):
            for kd, a, b, x, d in self.arcs[r]:
                key = (a if kd in ("dd", "dc", "de") else 0, b if kd in ("dd", "sd", "cd") else term)
                if key != (0, term):
                    ypq[key] = ypq.get(key, 0.0) + x
        if any(stops[p].mask_lb > 0 for p in dels):
            self._levels(dels, out_of, margin)
        # -------- subtours: MTZ on arrival times, DFJ on pairs (more rows: `dfj_rounds`)
        Mt = spec.horizon + float(np.nanmax(np.where(np.isfinite(T), T, 0.0))) + 1.0
        A = {p: self.var(0.0, Mt) for p in dels}
        for r in range(J + 1):
            for kd, a, b, x, d in self.arcs[r]:
                if kd == "dd":
                    self.add(A[b] >= A[a] + stops[a].unload + d[2] - Mt * (1 - x))
        for i, p in enumerate(dels):
            for q in dels[i + 1:]:
                if (p, q) in ypq and (q, p) in ypq:
                    self.add(ypq[(p, q)] + ypq[(q, p)] <= 1)
        self.y_ofs = [(spec, ypq)]
        self.u = u
        drive = sum(d[2] * x for r in range(J + 1) for *_, x, d in self.arcs[r])
        unload = sum(stops[p].unload for p in dels)
        self.finish = spec.t0 + drive + charge_t + unload

    def _levels(self, dels: list[int], out_of, margin: float) -> None:
        """Conservative levels B_p at the deliveries, for the reachable-charger reserve (the last
        delivery's smaller one). One row per trip, over all segments (a trip is in one at most),
        with the smallest big-M that keeps it valid when the trip is not taken."""
        spec, J = self.spec, self.J
        cap, bmin, stops = spec.cap, spec.bmin, spec.stops
        lbB, B = {}, {}
        for p in dels:
            st = stops[p]
            lb_last = st.mask_lb if st.mask_lb_last is None else st.mask_lb_last
            lbB[p] = bmin + margin + min(st.mask_lb, lb_last)
            B[p] = self.var(lbB[p], cap)
            is_last = sum(x for r in range(J + 1) for x in out_of(r, ("de",), p))
            self.add(B[p] >= bmin + margin + st.mask_lb - (st.mask_lb - lb_last) * is_last)
        rows: dict[tuple, list] = {}
        for r in range(J + 1):
            for kd, a, b, x, d in self.arcs[r]:
                key = (kd, a, b, d[0]) if kd != "cd" else (kd, a, b, d[0], r)
                if d[3]:  # a tail arc charges on the way: it arrives with at most cap − its last hop
                    if kd in ("dd", "cd"):
                        rows.setdefault(("tail", b, d[6], None), []).append(x)
                    continue
                rows.setdefault(key, []).append(x)
        for key, xs in rows.items():
            kd, a, b, e = key[0], key[1], key[2], key[3]
            y = sum(xs)
            if kd == "tail":  # (tail, delivery, last hop energy)
                self.add(B[a] <= cap - b + max(0.0, b) * (1 - y))
            elif kd == "dd":
                self.add(B[b] <= B[a] - e + max(0.0, cap - lbB[a] + e) * (1 - y))
            elif kd == "sd":
                self.add(B[b] <= spec.b0 - e + max(0.0, cap - spec.b0 + e) * (1 - y))
            elif kd == "cd":
                self.add(B[b] <= self.y_lvl[key[4]] - e + max(0.0, cap + e) * (1 - y))
            elif kd in ("dc", "de"):
                self.add(B[a] - e >= bmin + margin - max(0.0, bmin + margin + e - lbB[a]) * (1 - y))

    def _tail(self, dels, first, last, mid, to_end, node, end_node) -> None:
        """Segment J may hold further charges: the arc model's charger options between two stops
        (and boundary J's charger → another charger → the next stop) as arcs of segment J with
        their fastest time, least energies and a refill of ≤ (cap − b_min) per charger (the
        chains restart at a target ≤ cap and stay ≥ b_min). So routes with more than J charges
        are bounded too, by the time of their extra detours."""
        ctx, spec, J = self.ctx, self.spec, self.J
        cn, E, En, T = ctx.charger_nodes, ctx.energy_alpha, ctx.energy, ctx.time
        term = spec.terminal
        for p, arcs in spec.arcs.items():
            if p == 0:
                continue
            for q, opts in arcs:
                ch = [o for o in opts if o.m]
                if ch:
                    data = (min(sum(o.e) for o in ch), min(sum(o.e_nom) for o in ch), min(sum(o.t) for o in ch),
                            max(o.m for o in ch), 0.0, 0.0, min(o.e[o.m] for o in ch))
                    self._arc(J, "dd" if q != term else "de", p, q, data)
        if J < 1:
            return
        via: dict[tuple[int, int], list] = {}
        for k, k2 in mid:
            for k3, q in last:
                if k3 == k2 and (q in dels or q == term):
                    b = node[q] if q != term else end_node
                    c1, c2 = int(cn[k]), int(cn[k2])
                    e2 = (0.0, 0.0, 0.0) if b is None else (float(E[c2, b]), float(En[c2, b]), float(T[c2, b]))
                    via.setdefault((k, q), []).append((float(E[c1, c2]) + e2[0], float(En[c1, c2]) + e2[1],
                                                       float(T[c1, c2]) + e2[2], float(E[c1, c2]),
                                                       float(En[c1, c2])))
        for (k, q), vs in via.items():
            # d[4], d[5]: how much of the arc's (least) energy may be set aside before the charge
            # at k' — the least total minus the least last hop, so that what stays counted is a
            # lower bound on the real last hop (α-scaled, nominal); d[6]: the least last hop (α)
            tot_a, tot_n = min(v[0] for v in vs), min(v[1] for v in vs)
            last_a, last_n = min(v[0] - v[3] for v in vs), min(v[1] - v[4] for v in vs)
            data = (tot_a, tot_n, min(v[2] for v in vs), 1, tot_a - last_a, tot_n - last_n, last_a)
            self._arc(J, "cd" if q != term else "ce", k, q, data)

    def _tail_rows(self, r: int, cons, nom, groups: list[int], act) -> Any:
        """The tail's energy after a chained start (boundary J's charger → k' → …) is what the
        charges at k' and later add: ≤ (cap − b_min) per charger. Its charging time: n sessions
        that add E kWh in all take ≥ n·φ(E / n), φ(e) = T(b_min + e) − T(b_min) (T convex: a
        session is slowest from a higher level; Jensen), written with the tangents of T (one
        curve group; else the fastest rate)."""
        ctx, spec = self.ctx, self.spec
        cap, bmin = spec.cap, spec.bmin
        arcs = self.arcs[r]
        chained = [(x, d) for kd, _, _, x, d in arcs if kd in ("cd", "ce") and d[3]]
        n = sum(d[3] * x for *_, x, d in arcs if d[3])
        if chained:
            z = sum(x for x, _ in chained)
            self.add(cons - sum(d[4] * x for x, d in chained) <= (cap - bmin) * (n + 1 - z))
            if ctx.alpha != 1.0:
                self.add(nom - sum(d[5] * x for x, d in chained) <= (cap - bmin) * (n + 1 - z))
        need = nom - self.y_lvl[r] + bmin * act  # nominal kWh the tail's charges must add
        ct = self.var(0.0, None)
        if len(groups) == 1:
            pw = ctx.pwl(groups[0], cap, bmin)
            for sk, bk, tk in zip(pw.slopes, pw.b, pw.t):
                self.add(ct >= sk * (need + bmin * n) + (tk - sk * bk - pw.t[0]) * n)
        else:
            self.add(ct >= min(min(ctx.pwl(g, cap, bmin).slopes) for g in groups) * need)
        return ct

    def _arc(self, r: int, kind: str, a, b, data: tuple):
        x = self.binary()
        self.arcs[r].append((kind, a, b, x, data))
        return x

    def gsec_separator(self, tol: float = 1e-4):
        """A separator of the per-segment connectivity rows x^r(arcs into S) ≥ in^r(q), S ∋ q deliveries (q served
        in segment r is reached from that segment's origin, the start or a charger, by its own arcs); exact, by
        a min cut from the origin (chargers and the end merged into it) to q, each row once."""
        import networkx as nx

        seen: set = set()

        def ends(kd, a, b):
            return (a if kd[0] == "d" else 0), (b if kd[1] == "d" else 0)

        def separate() -> list:
            rows = []
            for r in range(self.J + 1):
                G = nx.DiGraph()
                ins: dict[int, float] = {}
                for kd, a, b, x, _ in self.arcs[r]:
                    v = value(x)
                    if v <= 1e-9:
                        continue
                    i, j = ends(kd, a, b)
                    if j:
                        ins[j] = ins.get(j, 0.0) + v
                    if i == j:
                        continue
                    if G.has_edge(i, j):
                        G[i][j]["capacity"] += v
                    else:
                        G.add_edge(i, j, capacity=v)
                if 0 not in G:
                    continue
                for q, need in ins.items():
                    if need <= 10 * tol or q not in G:
                        continue
                    f, (_, side) = nx.minimum_cut(G, 0, q)
                    if f >= need - tol:
                        continue
                    S = frozenset(side) - {0}
                    if (r, S, q) in seen:
                        continue
                    seen.add((r, S, q))
                    into_S = [x for kd, a, b, x, _ in self.arcs[r]
                              if ends(kd, a, b)[1] in S and ends(kd, a, b)[0] not in S]
                    into_q = [x for kd, a, b, x, _ in self.arcs[r] if ends(kd, a, b)[1] == q]
                    rows.append(sum(into_S) >= sum(into_q))
            return rows

        return separate

    # ------------------------------------------------------------------ solution
    def order(self) -> list[int]:
        """The delivery positions of the current solution, in visiting order."""
        succ: dict[tuple[str, Any], tuple[str, Any]] = {}
        for r in range(self.J + 1):
            for kd, a, b, x, _ in self.arcs[r]:
                if value(x) > 0.5:
                    src = ("s", 0) if kd[0] == "s" else (("c", r) if kd[0] == "c" else ("d", a))
                    dst = ("e", 0) if kd[1] == "e" else (("c", r + 1) if kd[1] == "c" else ("d", b))
                    succ[src] = dst
        out, cur, seen = [], ("s", 0), set()
        while cur in succ and cur not in seen:
            seen.add(cur)
            cur = succ[cur]
            if cur[0] == "d":
                out.append(cur[1])
        return out


def eligible(spec: TruckSpec, ctx: Ctx) -> bool:
    """The segment model covers flexible trucks with at least two deliveries that start away from
    a charger and may charge, with no blocked port windows (the port loop's re-plans keep the
    arc model)."""
    return (spec.flexible and not spec.empty and spec.start_charger < 0 and not spec.blocked
            and len(ctx.charger_nodes) > 0 and ctx.settings.K >= 1
            and sum(1 for s in spec.stops if s.kind == "delivery") >= 2)


def seg_cuts(seg: SegmentModel, time_cap: float) -> CutRounds:
    """Aggregated DFJ and per-segment connectivity rows, separated on the LP relaxation."""
    dfj, gsec = dfj_separator(seg.y_ofs), seg.gsec_separator()
    return cut_rounds(seg, lambda: dfj() + gsec(), time_cap)
