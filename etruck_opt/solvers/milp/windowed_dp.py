"""The label DP around port windows, in the model's time: the port loop's fast re-plan.

The port loop re-plans a truck around the windows in which the other trucks hold every port of a
station (`core.windows`). This DP charges a fixed delivery order there. A label carries the
α-level (safety, as the MILP), the nominal level (from which the simulator and the model time a
charge) and the elapsed hours, service included; a charge starts when the window rule lets it,
and lasts by the model's PWL, so `incumbent.as_solution` times the chosen plan as the DP did.
Labels are pruned on (α-level, hours) alone: once waits make time matter this is a heuristic,
and the MILP stays the fallback.
"""
from __future__ import annotations

import numpy as np

from ..core.windows import PortWindows, start_times
from ..heuristics.route_cost import EPS_KWH, RouteCost
from .context import Ctx
from .types import INF


class WindowedDP:
    """Charging plans of fixed delivery orders around port windows, for one battery type; the
    options of each leg are the label DP's plus its `alternatives` fastest dominated detours."""

    def __init__(self, ctx: Ctx, cap: float, bmin: float, K: int, respect_mask: bool, alternatives: int):
        self.rc = RouteCost(ctx.inst, cap, bmin, K=K, respect_mask=respect_mask, fleet=ctx,
                            alternatives=alternatives)
        self.L = self.rc.levels
        self.knots, self.TL = [], []
        for k in range(len(ctx.charger_nodes)):
            pwl = ctx.pwl(ctx.curve_group[k], cap, bmin)
            b, t = np.asarray(pwl.b, dtype=float), np.asarray(pwl.t, dtype=float)
            self.knots.append((b, t))
            self.TL.append(np.interp(self.L, b, t))

    def _charge(self, A: np.ndarray, lev: np.ndarray, nom: np.ndarray, k: int, floor_e: float,
                ports: PortWindows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Labels arriving at charger k at hours A with α-levels `lev` and nominal levels `nom`,
        charged to each grid level: per target the earliest end (INF if none), the label used
        (-1) and the nominal level after it (a target below the nominal arrival charges nothing)."""
        L = self.L
        usable = ((lev >= floor_e) & np.isfinite(A))[:, None] & (lev[:, None] <= L[None, :])
        b, t = self.knots[k]
        dur = np.maximum(0.0, self.TL[k][None, :] - np.interp(nom, b, t)[:, None])
        S = start_times(np.where(usable, A[:, None], 0.0), dur, ports.of(k), ports.wait_ok)
        F = np.where(usable & ~np.isnan(S), S + dur, INF)
        arg = np.argmin(F, axis=0)
        end = F[arg, np.arange(len(L))]
        arg = np.where(end < INF, arg, -1)
        return end, arg, np.maximum(L, nom[np.maximum(arg, 0)])

    def plan(self, start: int, seq: list[int], end: int | None, b0: float, max_h: float | None,
             ports: PortWindows) -> tuple[float, list[list[tuple[int, float]]]]:
        """(hours from the start to the finish, service and waits included, or INF; per leg the
        charges [(charger index, target kWh)]) of the best plan found; `max_h`: at most this long."""
        rc, L = self.rc, self.L
        cap, floor_e = rc.cap, rc.bmin + EPS_KWH
        stops = rc.stops_of(start, list(seq), end)
        if len(stops) == 1:
            return 0.0, []
        limit = INF if max_h is None else max_h + 1e-9
        lev, nom, cost = np.array([min(cap, b0)]), np.array([min(cap, b0)]), np.array([0.0])
        hist = []
        n_del = len(seq)
        for p in range(len(stops) - 1):
            u, v = stops[p], stops[p + 1]
            is_del = p + 1 <= n_del
            req = floor_e + (rc.mask_lb(v, p + 1 == n_del, end) if is_del else 0.0)
            service = float(rc.unload[v]) if is_del else 0.0
            parts = []  # per option: (α-levels, nominal levels, hours, option, parent, j1, j2)
            for oi, o in enumerate(rc.options(u, v)):
                a_lev, a_nom, t_at = lev, nom, cost
                parent, j1, j2 = np.arange(len(lev)), None, None
                for j, k in enumerate(o.chargers):
                    a_lev, a_nom = np.minimum(cap, a_lev - o.e[j]), np.minimum(cap, a_nom - o.e_nom[j])
                    done, arg, a_nom = self._charge(ports.t0 + t_at + o.t[j], a_lev, a_nom, k, floor_e, ports)
                    t_at, a_lev = done - ports.t0, L
                    if j == 0:
                        parent, j1 = np.where(arg >= 0, parent[np.maximum(arg, 0)], -1), np.arange(len(L))
                    else:
                        parent, j1, j2 = np.where(arg >= 0, parent[np.maximum(arg, 0)], -1), arg, np.arange(len(L))
                m = len(o.chargers)
                none = np.full(len(parent), -1)
                parts.append((np.minimum(cap, a_lev - o.e[m]), np.minimum(cap, a_nom - o.e_nom[m]),
                              t_at + o.t[m] + service, np.full(len(parent), oi), parent,
                              none if j1 is None else j1, none if j2 is None else j2))
            if not parts:  # no way to drive this leg
                return INF, []
            cols = [np.concatenate(c) for c in zip(*parts)]
            nl, nn, nc = cols[0], cols[1], cols[2]
            sel = np.flatnonzero((nl >= req) & np.isfinite(nc) & (nc <= limit) & (cols[4] >= 0))
            if not len(sel):
                return INF, []
            order = sel[np.lexsort((nc[sel], -nl[sel]))]  # level descending, hours ascending
            c_sorted = nc[order]
            keep = np.ones(len(order), dtype=bool)
            keep[1:] = c_sorted[1:] < np.minimum.accumulate(c_sorted)[:-1] - 1e-12
            kept = order[keep]
            kb = np.floor(nl[kept] / rc.delta + 1e-9).astype(np.int64)
            last = np.ones(len(kept), dtype=bool)
            last[:-1] = kb[:-1] != kb[1:]
            fin = kept[last][::-1]  # ascending level, the cheapest of each bucket
            hist.append((u, v, [c[fin] for c in cols[3:]]))
            lev, nom, cost = nl[fin], nn[fin], nc[fin]
        i = int(np.argmin(cost))
        total = float(cost[i])
        legs: list[list[tuple[int, float]]] = []
        for u, v, (oi, parent, j1, j2) in reversed(hist):
            o = rc.options(u, v)[int(oi[i])]
            ch = [(o.chargers[0], float(L[j1[i]]))] if len(o.chargers) >= 1 else []
            if len(o.chargers) == 2:
                ch.append((o.chargers[1], float(L[j2[i]])))
            legs.append(ch)
            i = int(parent[i])
        legs.reverse()
        return total, legs
