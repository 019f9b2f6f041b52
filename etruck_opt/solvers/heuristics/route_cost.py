"""The label DP: driving + charging hours of a fixed delivery order with optimal charging stops.

Per leg the route drives direct or through one or two chargers (as the MILP, screened by
dominance) and charges to levels of a battery grid; labels (exact level, cost) are Pareto-pruned
and bucketed on the grid. Every label is a real charging plan, so a feasible DP route is feasible
for the MILP (which may only do better).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ...instance import Instance
from ..core.fleet import FleetData
from ..core.options import Option, nondominated_singles

EPS_KWH = 1e-5  # as the MILP: arrival energies stay this much above b_min
INF = math.inf


def _charge_stage(cost: np.ndarray, arrive: np.ndarray, knots: tuple, t_target: np.ndarray, t_drive: float,
                  L: np.ndarray, floor_e: float, trace: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """One charger stop of the label DP: labels with costs `cost` arrive with energies `arrive`
    (sorted) after `t_drive` hours; charging to each target level L costs T(L) − T(arrive). Returns
    the best cost per target (INF when no label can reach it; t_target = T(L)) and, with `trace`,
    the label used."""
    b, t = knots
    vals = cost + (t_drive - np.interp(arrive, b, t))
    vals[arrive < floor_e] = INF
    pm = np.minimum.accumulate(vals)
    ix = np.searchsorted(arrive, L, side="right")
    W = np.concatenate(([INF], pm))[ix] + t_target
    if not trace:
        return W, None
    arg = np.maximum.accumulate(np.where(vals <= pm, np.arange(len(vals)), -1))
    return W, np.concatenate(([-1], arg))[ix]


class RouteCost:
    """Driving + charging hours of a fixed delivery order with optimal charging stops (up to the
    battery grid), for one battery type. `cost(...)` is inf when no plan keeps the battery above
    b_min (α-conservative, as the MILP) or meets the maximum duration."""

    def __init__(self, inst: Instance, cap: float, bmin: float, grid: int | None = None, K: int = 2,
                 respect_mask: bool = True, max_singles: int = 6, fleet: FleetData | None = None,
                 alternatives: int = 0, pairs: bool = False):
        self.inst = inst
        self.alpha = a = float(inst.decision.alpha)
        self.cap, self.bmin, self.K = float(cap), float(bmin), int(K)
        fleet = fleet or FleetData(inst)
        self.E = fleet.energy_alpha
        self.En = fleet.energy  # nominal (the options carry both)
        self.T = fleet.time
        self.Tl = self.T.tolist()
        self.cn = fleet.charger_nodes
        self.S = len(self.cn)
        self.group = fleet.curve_group
        self.unload = fleet.unload
        self.mce = (a * fleet.to_charger_kwh).tolist()
        self.G = int(grid or (160 if cap <= 100 else 200))
        self.levels = np.linspace(0.0, self.cap, self.G + 1)
        self.delta = self.cap / self.G
        self.knots = []
        for c in inst.chargers:
            tab = c.curve.table(self.cap)
            self.knots.append((np.asarray(tab.b, dtype=float), np.asarray(tab.t, dtype=float)))
        self.TL = [np.interp(self.levels, b, t) for b, t in self.knots]
        self.require = respect_mask and inst.decision.require_reachable_charger
        self.max_singles = max_singles
        self.alternatives = alternatives  # dominated single-charger detours kept too (for contended ports)
        self.pairs = pairs  # two-charger legs on every leg, not only where no single charger serves
        self._opts: dict[tuple[int, int], list[Option]] = {}
        self._cache: dict[tuple, float] = {}
        self._prefix: dict[tuple, tuple] = {}
        self.evaluations = 0

    # ------------------------------------------------------------------ options
    def options(self, u: int, v: int) -> list[Option]:
        """The ways to drive from node u to node v: direct, through one charger or through two
        (non-dominated, the fastest first), each as its chargers and per-hop energies and times."""
        key = (u, v)
        got = self._opts.get(key)
        if got is not None:
            return got
        E, T, cn = self.E, self.T, self.cn
        R = self.cap - self.bmin - EPS_KWH
        out: list[Option] = []
        if E[u, v] <= R and np.isfinite(T[u, v]):
            out.append(Option((), (float(E[u, v]),), (float(T[u, v]),), en=(float(self.En[u, v]),)))
        if self.K >= 1 and self.S:
            ok = (cn != u) & (cn != v)
            e1, e2 = E[u, cn], E[cn, v]
            ts = T[u, cn] + T[cn, v]
            good = np.flatnonzero(ok & (e1 <= R) & (e2 <= R) & np.isfinite(ts))
            grp = np.array(self.group)
            keep = nondominated_singles(good, grp, ts, e1, e2)
            keep.sort(key=lambda k: ts[k])
            extra = [int(k) for k in good[np.argsort(ts[good], kind="stable")] if int(k) not in keep]
            for k in keep[: self.max_singles] + extra[: self.alternatives]:
                c = int(cn[k])
                out.append(Option((k,), (float(e1[k]), float(e2[k])), (float(T[u, c]), float(T[c, v])),
                                  en=(float(self.En[u, c]), float(self.En[c, v]))))
            if self.K >= 2 and (self.S <= 6 or not out or self.pairs):
                first = np.flatnonzero(ok & (e1 <= R) & np.isfinite(T[u, cn]))
                last = np.flatnonzero(ok & (e2 <= R) & np.isfinite(T[cn, v]))
                pairs = []
                for k1 in first:
                    for k2 in last:
                        if k1 == k2:
                            continue
                        c1, c2 = int(cn[k1]), int(cn[k2])
                        if not (E[c1, c2] <= R and np.isfinite(T[c1, c2])):
                            continue
                        pt = float(T[u, c1] + T[c1, c2] + T[c2, v])
                        # dominated by one stop at a charger of the same curve (as in the MILP)
                        if E[c1, c2] >= 0 and grp[k1] == grp[k2] and any(
                                grp[k] == grp[k1] and ts[k] <= pt and e1[k] <= e1[k1] and e2[k] <= e2[k2]
                                for k in keep):
                            continue
                        pairs.append((pt, int(k1), int(k2)))
                pairs.sort()
                for _, k1, k2 in pairs[: 16 if self.S <= 6 else 6]:
                    c1, c2 = int(cn[k1]), int(cn[k2])
                    out.append(Option((k1, k2), (float(e1[k1]), float(E[c1, c2]), float(e2[k2])),
                                    (float(T[u, c1]), float(T[c1, c2]), float(T[c2, v])),
                                    en=(float(self.En[u, c1]), float(self.En[c1, c2]), float(self.En[c2, v]))))
        self._opts[key] = out
        return out

    def mask_lb(self, v: int, last: bool, end: int | None) -> float:
        """The simulator's reachable-charger rule as extra energy on arrival at delivery v."""
        if not self.require or (last and end is None):
            return 0.0
        lb = self.mce[v]
        if last:
            to_end = float(self.E[v, end] if self.E[v, end] >= 0 else 0.0)
            lb = min(lb, 0.0 if end == v else self.alpha * max(0.0, to_end))
        return max(0.0, lb) if lb < INF else 0.0

    # ------------------------------------------------------------------ the DP
    def clear(self) -> None:
        """Forget the memoised costs and prefix labels (a cost never depends on them)."""
        self._cache.clear()
        self._prefix.clear()

    def cost(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None,
             max_dur: float | None = None) -> float:
        """Driving + charging hours (inf if infeasible)."""
        key = (start, tuple(seq), end, b0, max_dur)
        c = self._cache.get(key)
        if c is None:
            c = self._run(start, list(seq), end, self.cap if b0 is None else b0, max_dur, False)[0]
            if len(self._cache) > 400000:
                self._cache.clear()
            self._cache[key] = c
        return c

    def charging_plan(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None,
                      max_dur: float | None = None) -> tuple[float, list[list[tuple[int, float]]]]:
        """(cost, per leg the charges [(charger index, target kWh), …]) of the best DP plan."""
        return self._run(start, list(seq), end, self.cap if b0 is None else b0, max_dur, True)

    def stops_of(self, start: int, seq: list[int], end: int | None) -> list[int]:
        """The route's nodes: start, the deliveries, and the end when it differs from the last."""
        stops = [start, *seq]
        if end is not None and end != stops[-1]:
            stops.append(end)
        return stops

    def _run(self, start: int, seq: list[int], end: int | None, b0: float, max_dur: float | None, trace: bool):
        self.evaluations += 1
        stops = self.stops_of(start, seq, end)
        if len(stops) == 1:
            return 0.0, []
        cap = self.cap
        floor_e = self.bmin + EPS_KWH
        L, TL, knots = self.levels, self.TL, self.knots
        Tl = self.Tl
        n_del = len(seq)
        limit = INF if max_dur is None else max_dur + 1e-9
        unload = self.unload
        # labels after a proper prefix of the deliveries do not depend on what follows: reuse them
        # (at the last delivery the reachable-charger rule asks less than it did inside a longer route)
        p0, lev, cost, done_service = 0, np.array([min(cap, b0)]), np.array([0.0]), 0.0
        base = (start, b0, max_dur)
        pc = self._prefix
        if not trace:
            for q in range(n_del - 1, 0, -1):
                got = pc.get((base, tuple(seq[:q])))
                if got is not None:
                    p0, (lev, cost, done_service) = q, got
                    break
        lb_left = sum(Tl[x][y] for x, y in zip(stops[p0:], stops[p0 + 1:]))
        clean = True  # labels not yet pruned by this route's own remainder (only those may be cached)
        service_left = sum(unload[v] for v in seq[p0:])
        hist = []
        for p in range(p0, len(stops) - 1):
            u, v = stops[p], stops[p + 1]
            is_del = p + 1 <= n_del
            lb_left -= Tl[u][v]
            req = floor_e + (self.mask_lb(v, p + 1 == n_del, end) if is_del else 0.0)
            if is_del:
                done_service += unload[v]
                service_left -= unload[v]
            own = limit - done_service  # no label may cost more than this (prefix-only bound)
            slack_t = own - lb_left - max(0.0, service_left)  # nor more than this, to finish in time
            c_lev, c_cost, c_info = [], [], []
            cmin = float(cost[0])
            for oi, o in enumerate(self.options(u, v)):
                m = len(o.chargers)
                if cmin + sum(o.t) > own:
                    continue
                if m == 0:
                    c_lev.append(np.minimum(cap, lev - o.e[0]))
                    c_cost.append(cost + o.t[0])
                    if trace:
                        c_info.append((oi, np.arange(len(lev)), None, None))
                    continue
                k = o.chargers[0]
                W, par1 = _charge_stage(cost, np.minimum(cap, lev - o.e[0]), knots[k], TL[k], o.t[0], L, floor_e, trace)
                if m == 2:
                    k2 = o.chargers[1]
                    W, j1 = _charge_stage(W, np.minimum(cap, L - o.e[1]), knots[k2], TL[k2], o.t[1], L, floor_e, trace)
                    if trace:
                        c_info.append((oi, np.where(j1 >= 0, par1[np.maximum(j1, 0)], -1), j1, np.arange(len(L))))
                elif trace:
                    c_info.append((oi, par1, np.arange(len(L)), None))
                c_lev.append(np.minimum(cap, L - o.e[m]))
                c_cost.append(W + o.t[m])
            if not c_lev:
                return INF, []
            nl = np.concatenate(c_lev) if len(c_lev) > 1 else c_lev[0]
            nc = np.concatenate(c_cost) if len(c_cost) > 1 else c_cost[0]
            sel = np.flatnonzero((nl >= req) & (nc <= own))
            if not len(sel):
                return INF, []
            nl, nc = nl[sel], nc[sel]
            # Pareto: sort by level descending (cost ascending on ties), keep strictly cheaper
            order = np.lexsort((nc, -nl))
            nl, nc = nl[order], nc[order]
            keep = np.empty(len(nc), dtype=bool)
            keep[0] = True
            if len(nc) > 1:
                keep[1:] = nc[1:] < np.minimum.accumulate(nc)[:-1] - 1e-12
            kept = np.flatnonzero(keep)
            # bucket on the grid: the cheapest (= lowest) label per bucket survives
            kb = np.floor(nl[kept] / self.delta + 1e-9).astype(np.int64)
            last = np.ones(len(kept), dtype=bool)
            last[:-1] = kb[:-1] != kb[1:]
            fin = kept[last][::-1]  # ascending level
            if trace:
                src = sel[order][fin]
                sizes = np.cumsum([0] + [len(x) for x in c_lev])
                rec = []
                for s_ in src:
                    g = int(np.searchsorted(sizes, s_, side="right") - 1)
                    r = int(s_ - sizes[g])
                    oi, par, j1, j2 = c_info[g]
                    rec.append((oi, int(par[r]), None if j1 is None else int(j1[r]),
                                None if j2 is None else int(j2[r])))
                hist.append((u, v, rec))
            lev, cost = nl[fin], nc[fin]
            if not trace and clean and is_del and p + 1 < n_del:
                if len(pc) > 6000:
                    pc.clear()
                pc[(base, tuple(seq[:p + 1]))] = (lev, cost, done_service)
            ok = cost <= slack_t
            if not ok.any():
                return INF, []
            if not ok.all():  # pruned by what this route still has to do: another route with this
                clean = False  # prefix may need these labels, so what follows is not cached
                if trace:
                    # keep indices aligned with hist: mark dropped labels as unusable
                    cost = np.where(ok, cost, INF)
                else:
                    lev, cost = lev[ok], cost[ok]
        best = int(np.argmin(cost))
        total = float(cost[best])
        if not trace:
            return total, []
        legs: list[list[tuple[int, float]]] = []
        i = best
        for u, v, rec in reversed(hist):
            oi, par, j1, j2 = rec[i]
            o = self.options(u, v)[oi]
            ch = []
            if len(o.chargers) >= 1:
                ch.append((o.chargers[0], float(L[j1])))
            if len(o.chargers) == 2:
                ch.append((o.chargers[1], float(L[j2])))
            legs.append(ch)
            i = par
        legs.reverse()
        return total, legs

    # ------------------------------------------------------------------ bounds
    @property
    def max_rate(self) -> float:
        """Fastest charging rate (kWh/h) of any charger for this battery."""
        r = getattr(self, "_max_rate", None)
        if r is None:
            r = 0.0
            for b, t in self.knots:
                db, dt = np.diff(b), np.diff(t)
                ok = dt > 0
                if ok.any():
                    r = max(r, float((db[ok] / dt[ok]).max()))
            self._max_rate = r = r or INF
        return r

    def lower_bound(self, start: int, seq: Sequence[int], end: int | None, b0: float | None = None) -> float:
        """Direct driving time plus the charging the direct energy needs at the fastest rate."""
        Tl = self.Tl
        El = self._El()
        u, t, e = start, 0.0, 0.0
        for v in seq:
            t += Tl[u][v]
            e += El[u][v]
            u = v
        if end is not None and end != u:
            t += Tl[u][end]
            e += El[u][end]
        b0 = self.cap if b0 is None else b0
        extra = e - (b0 - self.bmin)
        return t + (extra / self.max_rate if extra > 0 else 0.0)

    def _El(self) -> list[list[float]]:
        el = getattr(self, "_el", None)
        if el is None:
            self._el = el = np.where(np.isfinite(self.E), self.E, 1e12).tolist()
        return el
