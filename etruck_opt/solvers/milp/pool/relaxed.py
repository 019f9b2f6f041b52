"""Lower bounds on the best route of every subset of pooled deliveries: exhaustive labelling over
(deliveries served, last delivery) with a relaxed charging model.

A label is the least cost (driving + charging hours) of standing at a node with at least a battery
level; levels live on a grid and every true level is rounded *up* to it (free energy), and a charge
from a grid level L_i to L_j costs exactly T(L_j) − T(L_i) (T: the charger's time table). Labels of
different orders that reach the same state are merged (only the level and the cost matter for what
follows). Every arc is driven direct or through any 1 … K chargers (the labels on leaving each charger
are shared by every next stop: `Relaxation.at_chargers`); the reachable-charger rule and the ports are
dropped. Each step is a relaxation, so `subset_bounds` gives, per subset, a lower bound on the cost of
every route that serves exactly that subset, for every order and charging plan — valid when energies are
nominal (α = 1) and the vehicle starts full (nothing to charge at the start). The rounding can make a
route that misses a limit by a hair look feasible and cheap: `subset_bound` re-bounds one subset on a much
finer grid. With duals (`duals`), the same labelling prices columns for the column generation;
`walk_bound` and `entry_bound` bound routes and plans without labelling (for a column generation that
does not end in time).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ...core.fleet import FleetData

GRID = 800  # battery levels of the relaxation (rounding ≤ capacity / GRID per stop)
MAX_STATES = 2_000_000  # (subset, last) states kept in all: beyond this no bound is claimed
MAX_CELLS = 120_000_000  # label entries of one layer with its charger labels (memory): beyond, no bound
INF = math.inf
LEAST_CELLS = 4_000_000  # entries of one block of `Relaxation._least` (memory)


@dataclass
class SubsetBounds:
    """Per subset (bit mask over `dels`) the least relaxed route cost (hours, no service), all
    subsets with some relaxed route; `complete` says every subset was labelled (else those up to
    `size_done` deliveries)."""

    masks: np.ndarray
    cost: np.ndarray
    dels: list[int]
    complete: bool
    size_done: int
    states: int
    grid: int


class Relaxation:
    """The relaxed labelling of one vehicle type (capacity, floor, start, end, duration limit)."""

    def __init__(self, fleet: FleetData, cap: float, bmin: float, start: int, end: int | None, max_dur: float | None,
                 K: int, grid: int = GRID):
        self.fleet = fleet
        self.cap, self.bmin, self.start, self.end, self.K = float(cap), float(bmin), start, end, int(K)
        self.max_dur = INF if max_dur is None else float(max_dur)
        self.G = int(grid)
        self.delta = self.cap / self.G
        levels = np.linspace(0.0, self.cap, self.G + 1)
        self.jb = int(math.ceil(self.bmin / self.delta - 1e-9))  # the least grid level ≥ b_min
        self.TL = []
        for c in fleet.inst.chargers:
            tab = c.curve.table(self.cap)
            self.TL.append(np.interp(levels, np.asarray(tab.b, float), np.asarray(tab.t, float)))
        self.E, self.T = fleet.energy_alpha, fleet.time
        self.cn = [int(c) for c in fleet.charger_nodes]

    # ------------------------------------------------------------------ arcs
    def _ok(self, u: int, v: int) -> bool:
        return math.isfinite(self.T[u, v]) and math.isfinite(self.E[u, v]) and u != v

    @property
    def rate(self) -> float:
        """The fastest charging rate (kWh/h) of any charger's table for this battery."""
        r = 0.0
        for TL in self.TL:
            dt = np.diff(TL)
            ok = dt > 1e-12
            if ok.any():
                r = max(r, float((self.delta / dt[ok]).max()))
        return r if r > 0 else INF

    def _least(self, W: np.ndarray, us: list[int], vs: list[int | None]) -> np.ndarray:
        """The least sum of `W` (time or energy) from each of `us` to each of `vs`, direct or through one or
        two chargers (K permitting), each minimised on its own (0 to an open end or to itself), for all pairs
        at once; every leg an arc whose time and energy are both known. A way through a charger at u or v
        would pass it twice, which never beats the shorter way (W ≥ 0)."""
        u = np.asarray(us, dtype=np.int64)
        shut = np.array([v is None for v in vs])
        v = np.array([0 if x is None else x for x in vs], dtype=np.int64)
        Wf = np.where(np.isfinite(self.T) & np.isfinite(self.E), W, INF)  # a leg is an arc with both known
        np.fill_diagonal(Wf, INF)
        best = Wf[np.ix_(u, v)]
        cn = np.asarray(self.cn, dtype=np.int64)
        if self.K >= 1 and len(cn):
            out = Wf[np.ix_(cn, v)]
            between = Wf[np.ix_(cn, cn)].copy()
            np.fill_diagonal(between, INF)
            step = max(1, LEAST_CELLS // max(1, len(cn) * len(v)))  # rows at a time: bounded memory
            for r in range(0, len(u), step):
                into = Wf[np.ix_(u[r:r + step], cn)]
                rows = best[r:r + step]
                np.minimum(rows, (into[:, :, None] + out[None, :, :]).min(axis=1), out=rows)
                if self.K >= 2 and len(cn) > 1:
                    two = (into[:, :, None] + between[None, :, :]).min(axis=1)  # u → a → b, per b
                    np.minimum(rows, (two[:, :, None] + out[None, :, :]).min(axis=1), out=rows)
        best[u[:, None] == v[None, :]] = 0.0
        best[:, shut] = 0.0
        return best

    def e_min(self, u: int, v: int | None) -> float:
        """The least energy from u to v (see `_least`)."""
        return float(self._least(self.E, [u], [v])[0, 0])

    def t_min(self, u: int, v: int | None) -> float:
        """The least driving time from u to v (see `_least`)."""
        return float(self._least(self.T, [u], [v])[0, 0])

    def times(self, us: list[int], vs: list[int | None]) -> np.ndarray:
        """`t_min` for every pair of `us` × `vs`."""
        return self._least(self.T, us, vs)

    def energies(self, us: list[int], vs: list[int | None]) -> np.ndarray:
        """`e_min` for every pair of `us` × `vs`."""
        return self._least(self.E, us, vs)

    # ------------------------------------------------------------------ label steps
    def hop(self, F: np.ndarray, u: int, v: int) -> np.ndarray:
        """Labels after the trip u → v: F'[j] = the least cost with at least L_j on arrival, arrival
        levels rounded up to the grid and kept ≥ b_min (relaxed), the trip's time added."""
        if not self._ok(u, v):
            return np.full(F.shape, INF)
        G = self.G
        # arriving with at least L_j needs leaving with L_{j+s}: the energy in grid steps, rounded down
        s = int(math.floor(float(self.E[u, v]) / self.delta - 1.0 - 1e-9)) + 1
        out = np.empty(F.shape)
        if s >= 0:  # a shift of the labels by s levels (a slice: no gather)
            k = max(0, G + 1 - s)
            np.add(F[:, s:s + k], float(self.T[u, v]), out=out[:, :k])
            out[:, k:] = INF
        else:  # no energy (or less): the lowest levels all come from level 0
            r = min(-s, G + 1)
            np.add(F[:, :G + 1 - r], float(self.T[u, v]), out=out[:, r:])
            out[:, :r] = F[:, :1] + float(self.T[u, v])
        if self.jb > 0:
            out[:, :self.jb] = out[:, self.jb:self.jb + 1] if self.jb <= G else INF
        return out

    def charge(self, F: np.ndarray, k: int) -> np.ndarray:
        """Labels after an optional charge at charger k: from grid level L_i to L_j ≥ L_i at T(L_j) − T(L_i)."""
        TL = self.TL[k]
        W = np.minimum.accumulate(F - TL, axis=1) + TL
        return np.minimum.accumulate(W[:, ::-1], axis=1)[:, ::-1]

    def at_chargers(self, F: np.ndarray, u: int) -> dict[int, np.ndarray]:
        """Per charger k (not at u) the labels on leaving it after charging there, coming from u
        direct or (K = 2) through one other charger: what the leg u → v then needs is the last hop."""
        if self.K < 1:
            return {}
        cn = self.cn
        A = {k: self.charge(self.hop(F, u, c), k) for k, c in enumerate(cn) if c != u}
        if self.K < 2:
            return A
        C = {}
        for k2, c2 in enumerate(cn):
            if c2 == u:
                continue
            into = [self.hop(A[k1], cn[k1], c2) for k1 in A if k1 != k2]
            C[k2] = np.minimum(A[k2], self.charge(np.minimum.reduce(into), k2)) if into else A[k2]
        return C

    def arc(self, F: np.ndarray, u: int, v: int, C: dict[int, np.ndarray] | None = None,
            rows: np.ndarray | None = None) -> np.ndarray:
        """The least labels over every way from u to v (direct, through 1 … K chargers); `C`: the labels
        of `at_chargers(F_all, u)`, of which `rows` are F's."""
        if C is None:
            C, rows = self.at_chargers(F, u), None
        best = self.hop(F, u, v)
        for k, W in C.items():
            if self.cn[k] != v:
                np.minimum(best, self.hop(W if rows is None else W[rows], self.cn[k], v), out=best)
        return best

    def close(self, F: np.ndarray, last: int, C: dict[int, np.ndarray] | None = None) -> np.ndarray:
        """The least cost of each label's route ended after `last` (inf where it cannot)."""
        if self.end is None or self.end == last:
            return F[:, 0]
        return self.arc(F, last, self.end, C)[:, 0]


@dataclass
class Duals:
    """Pricing data: the LP's delivery duals `pi` and fleet dual `mu` (≤ 0), the reduced-cost threshold
    `thr` of the columns wanted, and `g[q, v, b]`: a lower bound on the reduced cost (driving − Σ π) of
    every way from delivery v to the end through at most q more deliveries within b time buckets."""

    pi: np.ndarray
    mu: float
    thr: float
    g: np.ndarray
    dt: float  # hours per time bucket (inf: no time dimension)
    ge: np.ndarray | None = None  # the same with every step also costing its least energy at `rate`
    rate: float = INF  # the fastest charging rate: charging what the battery lacks takes at least that long


BUCKETS = 400  # time buckets of the completion bound


def duals(rel: Relaxation, dels: list[int], unload: list[float], pi: np.ndarray, mu: float, thr: float) -> Duals:
    """The completion bound `Duals.g` by dynamic programming over walks (deliveries may repeat: a relaxation)
    of at most q steps, each step's time (driving + the next delivery's service) rounded down to buckets;
    `Duals.ge` the same with each step also costing its least energy / the fastest rate (what the battery
    holds is subtracted per label when pruning)."""
    n = len(dels)
    timed = math.isfinite(rel.max_dur)
    B = BUCKETS if timed else 0
    dt = rel.max_dur / BUCKETS if timed else INF
    same = np.equal.outer(dels, dels)
    t = np.where(same, INF, rel.times(dels, dels))
    svc = np.array([unload[d] for d in dels])
    to_end = rel.times(dels, [rel.end])[:, 0]
    rate = rel.rate
    e = np.where(same, INF, rel.energies(dels, dels))
    e_end = rel.energies(dels, [rel.end])[:, 0]

    def table(step: np.ndarray, last: np.ndarray) -> np.ndarray:
        g = np.full((n + 1, n, B + 1), INF)
        for v in range(n):
            if math.isfinite(to_end[v]) and math.isfinite(last[v]):
                first = int(math.floor(to_end[v] / dt)) if timed else 0
                g[0, v, first:] = last[v]
        for q in range(1, n + 1):
            g[q] = g[q - 1]
            for v in range(n):
                for w in range(n):
                    if not (math.isfinite(t[v, w]) and math.isfinite(step[v, w])):
                        continue
                    d = int(math.floor((t[v, w] + svc[w]) / dt)) if timed else 0
                    if d > B:
                        continue
                    np.minimum(g[q, v, d:], step[v, w] - pi[w] + g[q - 1, w, :B + 1 - d], out=g[q, v, d:])
        return g

    g = table(t, to_end)
    ge = table(t + e / rate, to_end + e_end / rate) if math.isfinite(rate) else None
    return Duals(np.asarray(pi, float), float(mu), float(thr), g, dt, ge, rate)


def entry_bound(rel: Relaxation, dels: list[int]) -> float:
    """A lower bound on every plan's driving + charging hours that needs no duals: each delivery is entered
    once, by at least its shortest way in, and some route then drives the shortest way to the end."""
    us = [rel.start, *dels]
    into = np.where(np.equal.outer(us, dels), INF, rel.times(us, dels)).min(axis=0)
    return float(into.sum() + rel.times(dels, [rel.end]).min())


def walk_bound(rel: Relaxation, dels: list[int], unload: list[float], b0: float, d: Duals) -> float:
    """A lower bound on every route's reduced cost (cost − Σ π − μ) from the completion bound `d.g` (walks
    from the first delivery, which relax routes), without labelling: a bound whether or not a pricing round
    completes. The energy version charges what the walk needs beyond the `b0` − b_min the battery holds."""
    n = len(dels)
    best = INF
    t0s = rel.times([rel.start], dels)[0]
    e0s = rel.energies([rel.start], dels)[0]
    for v, dv in enumerate(dels):
        t0 = float(t0s[v])
        if not math.isfinite(t0):
            continue
        b = 0
        if math.isfinite(d.dt):
            b = min(d.g.shape[2] - 1, math.ceil((rel.max_dur - t0 - unload[dv]) / d.dt - 1e-9))
            if b < 0:
                continue
        lb = t0 - d.pi[v] + d.g[n - 1, v, b]
        if d.ge is not None:
            e0 = float(e0s[v]) - max(0.0, b0 - rel.bmin)
            lb = max(lb, t0 + e0 / d.rate - d.pi[v] + d.ge[n - 1, v, b])
        best = min(best, lb)
    return best - d.mu


def subset_bounds(rel: Relaxation, dels: list[int], unload: list[float], b0: float, t_end: float,
                  dual: Duals | None = None, max_size: int | None = None, max_found: int | None = None,
                  beam: int | None = None, known: tuple[np.ndarray, np.ndarray] | None = None,
                  max_states: int = MAX_STATES) -> SubsetBounds:
    """Label every (subset, last delivery) state, layer by layer (number of deliveries), and close
    each into a route; stops at `t_end` or past `max_states` states (then `complete` is False).

    With `dual`, only the columns of reduced cost ≤ `dual.thr` are returned, and a state whose reduced
    cost plus the completion bound exceeds it is dropped (no such column passes through it); `max_found`
    stops after the first layer that brings that many (then `complete` is False). `max_size`: subsets up to
    that many deliveries only (`complete` then says those were all labelled). `beam`: each layer keeps only
    that many states, the least reduced cost first (a heuristic pricing: `complete` is then False when a
    layer was cut). `known`: (sorted masks, costs) of subsets with a better bound already (`subset_bound`):
    their columns cost the larger of the two."""
    n = len(dels)
    pi = dual.pi if dual is not None else np.zeros(n)
    mu = dual.mu if dual is not None else 0.0
    thr = dual.thr if dual is not None else INF
    G = rel.G
    F0 = np.full((1, G + 1), INF)
    j0 = min(G, int(math.ceil(min(b0, rel.cap) / rel.delta - 1e-9)))
    F0[0, :j0 + 1] = 0.0
    svc = np.array([unload[d] for d in dels])
    tend = rel.times(dels, [rel.end])[:, 0]
    levels = np.linspace(0.0, rel.cap, G + 1)[None, :]

    def buckets(least: np.ndarray, served: np.ndarray) -> np.ndarray:
        """The completion bound's time index of states of that least cost and service."""
        if not math.isfinite(dual.dt):
            return np.zeros(len(least), dtype=np.int64)
        b = np.clip(np.ceil((rel.max_dur - served - least) / dual.dt - 1e-9), 0, dual.g.shape[2] - 1)
        return np.where(np.isfinite(b), b, 0).astype(np.int64)

    def survives(F: np.ndarray, sets: np.ndarray, last: int, served: np.ndarray, paid: np.ndarray) -> np.ndarray:
        """The states whose least label survives the duration and the level-free part of the threshold (the
        others have no label that `prune` keeps: every label costs at least the least)."""
        least = F[:, 0]
        ok = least <= rel.max_dur + 1e-9 - served - tend[last]
        if dual is not None:
            q = n - np.bitwise_count(sets).astype(np.int64)
            ok &= least - paid - mu + dual.g[q, last, buckets(least, served)] <= thr + 1e-9
        return ok

    def prune(F: np.ndarray, sets: np.ndarray, last: int, served: np.ndarray, paid: np.ndarray) -> None:
        """Drop the labels of states (`sets` ending at `last`) past the duration or the threshold."""
        F[F > (rel.max_dur + 1e-9 - served - tend[last])[:, None]] = INF
        if dual is None:
            return
        q = n - np.bitwise_count(sets).astype(np.int64)
        b = buckets(F[:, 0], served)
        cb = dual.g[q, last, b][:, None]
        if dual.ge is not None:  # what the battery lacks for the least energy must be charged
            cb = np.maximum(cb, dual.ge[q, last, b][:, None] - np.maximum(0.0, levels - rel.bmin) / dual.rate)
        F[F - paid[:, None] - mu + cb > thr + 1e-9] = INF
        if dual.ge is not None:  # a label dropped at a low level may survive at its own: least cost ≥ each level
            F[:] = np.minimum.accumulate(F[:, ::-1], axis=1)[:, ::-1]

    masks_out, cost_out = [], []
    # layer 1: start → each delivery
    keys_m, keys_l, rows = [], [], []
    for j, d in enumerate(dels):
        F = rel.arc(F0, rel.start, d)
        prune(F, np.array([1 << j], dtype=np.int64), j, np.array([svc[j]]), np.array([pi[j]]))
        if np.isfinite(F[0, 0]):
            keys_m.append(1 << j)
            keys_l.append(j)
            rows.append(F[0])
    M = np.array(keys_m, dtype=np.int64)
    L = np.array(keys_l, dtype=np.int64)
    Fs = np.array(rows).reshape(len(rows), G + 1)
    states, size = len(M), 0
    complete = True
    found = 0
    while len(M):
        size += 1
        serv_of, paid = np.zeros(len(M)), np.zeros(len(M))
        for i in range(n):
            bit = (M >> i) & 1
            serv_of += bit * svc[i]
            paid += bit * pi[i]
        if len(M) * (G + 1) * (1 + len(rel.cn)) > MAX_CELLS:
            complete = False
            break
        # close every state of this layer
        mc, cc = [], []
        groups = {int(i): np.flatnonzero(L == i) for i in np.unique(L)}
        at = {i: rel.at_chargers(Fs[sel], dels[i]) for i, sel in groups.items()}
        for j, sel in groups.items():
            c = rel.close(Fs[sel], dels[j], at[j])
            if known is not None and len(known[0]):
                ix = np.minimum(np.searchsorted(known[0], M[sel]), len(known[0]) - 1)
                c = np.where(known[0][ix] == M[sel], np.maximum(c, known[1][ix]), c)
            ok = (c + serv_of[sel] <= rel.max_dur + 1e-9) & (c - paid[sel] - mu <= thr + 1e-9)
            mc.append(M[sel])
            cc.append(np.where(ok, c, INF))
        mc, cc = np.concatenate(mc), np.concatenate(cc)
        o = np.argsort(mc, kind="stable")
        mc, cc = mc[o], cc[o]
        f = np.flatnonzero(np.r_[True, mc[1:] != mc[:-1]])
        best = np.minimum.reduceat(cc, f)
        keep = np.isfinite(best)
        masks_out.append(mc[f][keep])
        cost_out.append(best[keep])
        found += int(keep.sum())
        if size == n or size == max_size:
            break
        if time.perf_counter() > t_end or (max_found is not None and found >= max_found):
            complete = False
            break
        # extend to the next layer, one last delivery j at a time (merged at once: bounded memory); the
        # labels of one subset are merged before pruning (its limits depend on the subset only)
        nM, nL, nF = [], [], []
        for j in range(n):
            got_m, got_f, got_s, got_p = [], [], [], []
            for i, sel in groups.items():
                if time.perf_counter() > t_end:
                    break
                free = ((M[sel] >> j) & 1) == 0
                sj = sel[free]
                if not len(sj):
                    continue
                F = rel.arc(Fs[sj], dels[i], dels[j], at[i], np.flatnonzero(free))
                sets = M[sj] | (1 << j)
                ok = survives(F, sets, j, serv_of[sj] + svc[j], paid[sj] + pi[j])
                if not ok.any():
                    continue
                got_f.append(F[ok])
                got_m.append(sets[ok])
                got_s.append(serv_of[sj][ok])
                got_p.append(paid[sj][ok])
            if time.perf_counter() > t_end:
                break
            if got_m:
                gm = np.concatenate(got_m)
                o = np.argsort(gm, kind="stable")
                gm = gm[o]
                f = np.flatnonzero(np.r_[True, gm[1:] != gm[:-1]])
                gf = np.minimum.reduceat(np.concatenate(got_f)[o], f, axis=0)
                gm = gm[f]
                prune(gf, gm, j, np.concatenate(got_s)[o][f] + svc[j], np.concatenate(got_p)[o][f] + pi[j])
                alive = np.isfinite(gf[:, 0])
                if alive.any():
                    nM.append(gm[alive])
                    nL.append(np.full(int(alive.sum()), j))
                    nF.append(gf[alive])
        if time.perf_counter() > t_end:
            complete = False
            break
        if not nM:
            break
        M, L, Fs = np.concatenate(nM), np.concatenate(nL), np.concatenate(nF)
        if beam is not None and len(M) > beam:
            paid_new = np.zeros(len(M))
            for i in range(n):
                paid_new += ((M >> i) & 1) * pi[i]
            cut = np.argsort(Fs[:, 0] - paid_new, kind="stable")[:beam]
            M, L, Fs = M[cut], L[cut], Fs[cut]
            complete = False
        states += len(M)
        if states > max_states:
            complete = False
            break
    masks = np.concatenate(masks_out) if masks_out else np.zeros(0, dtype=np.int64)
    cost = np.concatenate(cost_out) if cost_out else np.zeros(0)
    return SubsetBounds(masks, cost, dels, complete, size, states, G)


FINE_CELLS = 40_000_000  # label entries of a one-subset labelling (memory bound of `subset_bound`)
QUICK_CELLS = 2_000_000  # the same for the re-bounding inside the column generation (many, quick)
FINE_GRID = 20_000  # the finest grid of `subset_bound`


def subset_bound(rel: Relaxation, subset: list[int], unload: list[float], b0: float, t_end: float,
                 cells: int = FINE_CELLS) -> float | None:
    """A lower bound on the best route serving exactly `subset`, by the labelling over that subset alone on
    the finest grid its size allows within about `cells` label entries (the same relaxation as `rel`, a
    finer rounding); None past `t_end`."""
    k = len(subset)
    per = (2 ** k) * k * (2 + len(rel.cn))
    grid = int(min(FINE_GRID, max(rel.G, cells // max(1, per))))
    fine = Relaxation(rel.fleet, rel.cap, rel.bmin, rel.start, rel.end, None if not math.isfinite(rel.max_dur)
                      else rel.max_dur, rel.K, grid=grid)
    sb = subset_bounds(fine, subset, unload, b0, t_end)
    if not sb.complete:
        return None
    full = (1 << k) - 1
    hit = np.flatnonzero(sb.masks == full)
    return float(sb.cost[hit[0]]) if len(hit) else INF
