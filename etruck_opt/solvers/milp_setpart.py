"""A set-partitioning lower bound for one flexible truck (issue #3), for the instances where the
arc and segment models leave a gap (California 1T20S: 13–27 % at 30 s on four of ten seeds).

A route is cut at its charger stops into *segments*: start or charger → some deliveries →
charger or end. A route is a chain of segments that covers every delivery once. This module
bounds the best route from below by a relaxation that decouples the segments:

* **Charging telescoped per segment.** With L_j the level on leaving the j-th segment's source
  and A_j = L_{j-1} − E_{j-1} the nominal level on arrival at its charger (E nominal energy: the
  MILP charges from the nominal level, its α-levels only guard the reserves), the charging time is
  Σ_j φ_c(L_j) − φ_c(A_j) (φ_c the charger's curve PWL of the MILP). Regrouped, segment j
  contributes [source is a charger]·φ_src(L_j) − [sink is a charger]·φ_sink(L_j − E_j), which
  depends on its own L_j only. Dropping the coupling A_j ≤ L_j, each segment takes its best
  L_j in [b_min + req_j, cap] (req_j: its energy requirement, masks and reserves included); the
  start's level is b0.
* **A segment pool by dynamic programming** over delivery subsets from each source: for each
  (source, set, last delivery) the least driving time, the least α-energy and a lower bound on
  the requirement, each minimised on its own (so every real ordering costs at least as much).
  Exact feasibility is kept where it matters: a state survives only if some ordering meets every
  arrival requirement (the least energy is the best for every extension).
* **Master**: columns = segments; each delivery once, one segment from the start, one into the
  end, flow conservation at each charger. Its LP is solved by column generation (the pricing is
  a scan of the pool), with connectivity cuts (a set of chargers the chain never enters serves
  nothing; exact by min-cut) and subset-row cuts on triplets of deliveries. Given an incumbent,
  reduced-cost fixing removes every segment that cannot be in a better route.
* **Chains** (`milp_chains`): over the fixed pool, the relaxation's exact optimum by dynamic
  programming over (deliveries served, place) states; then every chain below the target
  (incumbent × (1 − gap)), least bound first, is solved exactly over its segments' Pareto
  orderings (`segment_labels`) with the charge levels coupled again, and its best route is
  re-solved in the arc model (a new incumbent when better). The bound is the least over the
  chains below the target (or the target). Segments with more than MAX_LABEL_DELIVERIES
  deliveries fall back to the arc model held to the chain (`structure`).

Measured on California 1T20S (`benchmarks/milp_scale.py --parts 1`, 30 s, where `milp_classes`
runs it first): all ten seeds within 1 %. The four hard seeds (0, 2, 3, 5; 13–27 % gap at 30 s
without it) are proven in 9–29 s, e.g. seed 0: 1.0 M segments from 2.6 M DP states in 3 s, LP
49.03 h after 18 rounds in about 10 s more, 59 k chain states, relaxed optimum 50.48 h, one chain
below the target, solved exactly, its route 51.337 h (the incumbent had 55.06 h), bound 50.82 h.
Seeds 1, 8 and 9 have more than MAX_STATES states (seed 9: 29.8 M): the DP gives up in about 1 s.
With more time the cap grows (STATES_PER_S per second of the bound's time): at 90 s, seeds 15
(5.1 M states) and 25 (4.1 M), which get no pool at 30 s, are proven in 36 s and 17.5 s, and
their plans are 12.8 % and 7.8 % shorter than the ones found in 30 s.
Applies to flexible trucks that start away from a charger, end at a node, and
have at most MAX_DELIVERIES deliveries; others get None.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import milp_chains
from .milp_common import Ctx, TruckSpec
from .milp_cuts import quiet_highs

MAX_DELIVERIES = 40  # bit masks in int64; the DP is the limit long before
STATES_PER_S = 140_000  # with more time the cap grows: this many states per second of the bound's time
MAX_STATES = 3_000_000  # DP states over all sources (at least): beyond the cap no pool is built (None);
# 1T20S: 2.0–2.7 M on seeds 0, 2, 3, 5; seeds 1, 8, 9 have far more (9: 29.8 M) and are left to
# the charge classes
CHUNK = 8  # bits per lookup table in the pricing
SRC_PER_ROUND = 30  # subset-row cuts added per round
ARTIFICIAL = 1e4
ROOM0 = 0.03  # the chains' first room over the LP, as a share of the incumbent
MAX_LABEL_DELIVERIES = 12  # segments ordered exactly (Pareto labels) up to this many deliveries
MAX_EVAL = 30  # chains solved exactly (or tried as routes) per bound


@dataclass
class Pool:
    """Segments: source (0 = start, 1 … nc = chargers), sink (1 … nc = chargers, nc + 1 = end),
    delivery bit mask (bit i = the i-th delivery stop in `dels`) and cost (hours)."""

    src: np.ndarray
    snk: np.ndarray
    S: np.ndarray
    cost: np.ndarray
    # each on its own a lower bound over the segment's orderings: driving hours, nominal energy
    # used, α-requirement on leaving the source (for the coupled bound of `milp_chains`)
    t: np.ndarray
    en: np.ndarray
    rq: np.ndarray
    dels: list[int]
    nc: int
    const: float  # unloading hours and the start time: in every route
    states: int = 0

    def take(self, ix: np.ndarray) -> "Pool":
        return Pool(self.src[ix], self.snk[ix], self.S[ix], self.cost[ix], self.t[ix], self.en[ix], self.rq[ix],
                    self.dels, self.nc, self.const, self.states)

    def __len__(self) -> int:
        return len(self.S)


def applicable(spec: TruckSpec, ctx: Ctx) -> bool:
    n = sum(1 for s in spec.stops if s.kind == "delivery")
    return (spec.flexible and not spec.empty and spec.start_charger < 0 and not spec.blocked and len(ctx.cn) > 0
            and 2 <= n <= MAX_DELIVERIES and spec.stops[spec.terminal].kind == "end")


def _dp(E: np.ndarray, En: np.ndarray, T: np.ndarray, e0: np.ndarray, en0: np.ndarray, t0: np.ndarray,
        mask: np.ndarray, budget: float, room: int, t_end: float):
    """States (S, last, least time, least α-energy, least nominal energy, requirement bound before
    `last`) of paths from one source through the deliveries S ending at `last`, each with some
    ordering that meets every earlier arrival requirement (`last`'s own is checked by the caller:
    it depends on what follows). None past `room` states or `t_end`."""
    n = len(e0)
    j = np.arange(n)
    ok = np.isfinite(e0) & np.isfinite(t0) & (e0 <= budget)
    S = np.left_shift(1, j[ok]).astype(np.int64)
    L, cT, cE, cN = j[ok], t0[ok], e0[ok], en0[ok]
    rq = np.full(len(S), -np.inf)
    out = [(S, L, cT, cE, cN, rq)]
    dedup = 1.0
    total = len(S)
    while len(S):
        rq_ext = np.maximum(rq, cE + mask[L])  # `last` is followed by another delivery
        alive = rq_ext <= budget
        S, L, cT, cE, cN, rq_ext = S[alive], L[alive], cT[alive], cE[alive], cN[alive], rq_ext[alive]
        if not len(S):
            break
        parts = []  # the extensions by each next delivery jj: distinct S within each
        for jj in range(n):
            e = cE + E[L, jj]
            sel = np.flatnonzero((((S >> jj) & 1) == 0) & (e <= budget))
            if len(sel):
                parts.append((jj, sel, e[sel]))
        cand = sum(len(sel) for _, sel, _ in parts)
        if not cand or total + cand * dedup > room:  # the new layer would pass the cap (last layer's dedup)
            if cand:
                return None
            break
        layer = []
        for jj, sel, e in parts:
            nS = S[sel] | (1 << jj)
            o = np.argsort(nS, kind="stable")
            nS = nS[o]
            first = np.flatnonzero(np.r_[True, nS[1:] != nS[:-1]])
            vals = (cT[sel] + T[L[sel], jj], e, cN[sel] + En[L[sel], jj], rq_ext[sel])
            layer.append((nS[first], np.full(len(first), jj), *(np.minimum.reduceat(v[o], first) for v in vals)))
        S, L, cT, cE, cN, rq = (np.concatenate(x) for x in zip(*layer))
        dedup = len(S) / cand  # distinct states per extension
        total += len(S)
        if total > room or time.perf_counter() > t_end:
            return None
        out.append((S, L, cT, cE, cN, rq))
    return [np.concatenate(a) for a in zip(*out)]


class _Curves:
    """Each charger's curve PWL T(b) (the MILP's), evaluated clamped to [b_min, cap]."""

    def __init__(self, ctx: Ctx, spec: TruckSpec):
        self.pw = [ctx.pwl(ctx.group[k], spec.cap, spec.bmin) for k in range(len(ctx.cn))]
        self.cap, self.bmin = spec.cap, spec.bmin

    def phi(self, k: int, x: np.ndarray) -> np.ndarray:
        p = self.pw[k]
        return np.interp(np.clip(x, self.bmin, self.cap), p.b, p.t)

    def middle(self, a: int, k: int, lo: np.ndarray, E: np.ndarray) -> np.ndarray:
        """min over L ∈ [lo, cap] of φ_a(L) − φ_k(L − E): a PWL in L, least at an end or a knot."""
        cap = self.cap
        cands = [lo, np.full_like(lo, cap)]
        cands += [np.full_like(lo, b) for b in self.pw[a].b]
        cands += [b + E for b in self.pw[k].b]
        best = np.full_like(lo, np.inf)
        for L in cands:
            L = np.clip(L, lo, cap)
            best = np.minimum(best, self.phi(a, L) - self.phi(k, L - E))
        return best


def segment_pool(ctx: Ctx, spec: TruckSpec, t_end: float = math.inf, max_states: int | None = None) -> Pool | None:
    """Every segment of the relaxation (see the module docstring), the least cost per (source,
    deliveries, sink). None beyond `max_states` (default MAX_STATES) states in all or past `t_end`."""
    cap = MAX_STATES if max_states is None else max_states
    stops = spec.stops
    dels = [p for p, s in enumerate(stops) if s.kind == "delivery"]
    dn = np.array([stops[p].node for p in dels])
    Eh, En, Tt = ctx.ehat, ctx.e, ctx.tau
    Ed = Eh[np.ix_(dn, dn)].copy()
    np.fill_diagonal(Ed, np.inf)
    Edn = En[np.ix_(dn, dn)]
    Td = Tt[np.ix_(dn, dn)]
    mask = np.array([stops[p].mask_lb for p in dels])
    mlast = np.array([stops[p].mask_lb if stops[p].mask_lb_last is None else stops[p].mask_lb_last for p in dels])
    start, end = stops[0].node, stops[spec.terminal].node
    need_end = stops[spec.terminal].mask_lb
    cn = [int(c) for c in ctx.cn]
    nc = len(cn)
    curves = _Curves(ctx, spec)
    srcs, sinks = [start] + cn, cn + [end]
    blocks = []
    n_states = 0

    def g_of(i: int, kk: int, E: np.ndarray, req: np.ndarray) -> np.ndarray:
        """The segment's share of the charging time (see the module docstring): E its nominal
        energy (the charging time runs from the nominal arrival level), req its α-requirement."""
        to_end = kk == nc
        if i == 0:
            return np.zeros_like(E) if to_end else -curves.phi(kk, spec.b0 - E)
        lo = spec.bmin + req
        return curves.phi(i - 1, lo) if to_end else curves.middle(i - 1, kk, lo, E)

    for i, u in enumerate(srcs):
        budget = (spec.b0 if i == 0 else spec.cap) - spec.bmin
        st = _dp(Ed, Edn, Td, Eh[u, dn], En[u, dn], Tt[u, dn], mask, budget, cap - n_states, t_end)
        if st is None:
            return None
        S, L, cT, cE, cN, rq = st
        n_states += len(S)
        o = np.lexsort((cE, L))  # by last delivery, then energy: a sink's candidates are prefixes
        S, L, cT, cE, cN, rq = S[o], L[o], cT[o], cE[o], cN[o], rq[o]
        starts = np.searchsorted(L, np.arange(len(dn) + 1))
        for kk, v in enumerate(sinks):
            to_end = kk == nc
            need = need_end if to_end else 0.0
            thr = budget - Eh[dn, v] - need  # E + need ≤ budget
            ix = np.concatenate([np.arange(a, a + np.searchsorted(cE[a:b], t, side="right"))
                                 for a, b, t in zip(starts[:-1], starts[1:], thr)])
            if len(ix):
                Lx, cEx = L[ix], cE[ix]
                E = cEx + Eh[dn[Lx], v]
                EN = cN[ix] + En[dn[Lx], v]
                req = np.maximum(np.maximum(rq[ix], cEx + (mlast if to_end else mask)[Lx]), E + need)
                ok = (req <= budget) & np.isfinite(E) & np.isfinite(Tt[dn[Lx], v])
                if ok.any():
                    ix, EN, req = ix[ok], EN[ok], req[ok]
                    tt = cT[ix] + Tt[dn[L[ix]], v]
                    c = tt + g_of(i, kk, EN, req)
                    s_ = S[ix]
                    o = np.argsort(s_)
                    s_ = s_[o]
                    f = np.flatnonzero(np.r_[True, s_[1:] != s_[:-1]])
                    lows = [np.minimum.reduceat(a[o], f) for a in (c, tt, EN, req)]
                    blocks.append((np.full(len(f), i), np.full(len(f), kk + 1), s_[f], *lows))
            e_uv = float(Eh[u, v])
            if v != u and not (i == 0 and to_end) and np.isfinite(e_uv) and np.isfinite(Tt[u, v]) and \
                    e_uv + need <= budget:  # straight from source to sink (a double charge)
                E1, r1 = np.array([float(En[u, v])]), np.array([e_uv + need])
                blocks.append((np.array([i]), np.array([kk + 1]), np.zeros(1, dtype=np.int64),
                               Tt[u, v] + g_of(i, kk, E1, r1), np.array([float(Tt[u, v])]), E1, r1))
    if not blocks:
        return None
    src, snk, S, cost, t, en, rq = (np.concatenate(a) for a in zip(*blocks))
    const = spec.t0 + sum(stops[p].unload for p in dels)
    return Pool(src.astype(np.int64), snk.astype(np.int64), S.astype(np.int64), cost.astype(float),
                t.astype(float), en.astype(float), rq.astype(float), dels, nc, const, n_states)


# ---------------------------------------------------------------------------------- cuts
@dataclass(frozen=True)
class _Conn:
    """A set Z of chargers (bit mask over 1 … nc) and a delivery i: the flow of segments into Z
    is at least the share of i served by segments leaving Z (i is served once, so if any such
    segment is used the chain must enter Z)."""

    Z: int
    i: int
    nc: int
    lo: float = 0.0
    up: float = math.inf

    def coef(self, src, snk, S):
        ina = (src >= 1) & (((self.Z >> src) & 1) == 1)
        inb = (snk >= 1) & (snk <= self.nc) & (((self.Z >> snk) & 1) == 1)
        return (~ina & inb).astype(float) - (ina & (((S >> self.i) & 1) == 1)).astype(float)


@dataclass(frozen=True)
class _SubsetRow:
    """Three deliveries T: at most one segment serves two or more of them."""

    T: int
    lo: float = -math.inf
    up: float = 1.0

    def coef(self, src, snk, S):
        return np.bitwise_count(S & self.T) >= 2


def _coef_base(n: int, nc: int, src: int, snk: int, S: int) -> tuple[list[int], list[float]]:
    rows = [i for i in range(n) if (S >> i) & 1]
    vals = [1.0] * len(rows)
    if src == 0:
        rows.append(n)
        vals.append(1.0)
    if snk == nc + 1:
        rows.append(n + 1)
        vals.append(1.0)
    if src != snk:
        if 1 <= snk <= nc:
            rows.append(n + 1 + snk)
            vals.append(1.0)
        if src >= 1:
            rows.append(n + 1 + src)
            vals.append(-1.0)
    return rows, vals


class Master:
    """The set-partitioning master over a pool: LP by column generation with cuts, and
    reduced-cost fixing."""

    def __init__(self, pool: Pool):
        self.pool = pool
        self.n, self.nc = len(pool.dels), pool.nc
        self.nbase = self.n + 2 + self.nc
        self.cuts: list = []
        self.h = h = quiet_highs()
        rhs = np.r_[np.ones(self.n + 2), np.zeros(self.nc)]
        for r in range(self.nbase):
            h.addRow(float(rhs[r]), float(rhs[r]), 0, np.array([], dtype=np.int32), np.array([]))
        for r in range(self.n + 2):  # artificials keep the first LPs feasible
            h.addCol(ARTIFICIAL, 0.0, math.inf, 1, np.array([r], dtype=np.int32), np.array([1.0]))
        self.cols: list[tuple[int, int, int]] = []  # the LP's columns: (src, snk, S)
        self.in_lp = np.zeros(len(pool), dtype=bool)
        self._chunks: list[np.ndarray] | None = None  # the pool's delivery bits, CHUNK at a time

    # ------------------------------------------------------------------ columns
    def _add(self, ix: np.ndarray) -> None:
        p = self.pool
        src, snk, S = p.src[ix], p.snk[ix], p.S[ix]
        C = np.array([cut.coef(src, snk, S) for cut in self.cuts], dtype=float).reshape(len(self.cuts), len(ix))
        for j, k in enumerate(ix):
            key = (int(p.src[k]), int(p.snk[k]), int(p.S[k]))
            rows, vals = _coef_base(self.n, self.nc, *key)
            on = np.flatnonzero(C[:, j])
            rows += (self.nbase + on).tolist()
            vals += C[on, j].tolist()
            self.h.addCol(float(p.cost[k]), 0.0, math.inf, len(rows), np.array(rows, dtype=np.int32),
                          np.array(vals))
            self.cols.append(key)
        self.in_lp[ix] = True

    def reduced(self, y: np.ndarray) -> np.ndarray:
        p, n, nc = self.pool, self.n, self.nc
        red = p.cost.copy()
        bits = (np.arange(1 << CHUNK)[:, None] >> np.arange(CHUNK)) & 1
        if self._chunks is None:  # reset by `fix`
            self._chunks = [((p.S >> q) & ((1 << CHUNK) - 1)).astype(np.intp) for q in range(0, n, CHUNK)]
        for q, ix in zip(range(0, n, CHUNK), self._chunks):
            pi = np.zeros(CHUNK)
            pi[:min(CHUNK, n - q)] = y[q:min(n, q + CHUNK)]
            red -= (bits @ pi)[ix]
        ych = np.r_[0.0, y[n + 2:self.nbase], 0.0]
        red -= np.where(p.src == 0, y[n], 0.0) + np.where(p.snk == nc + 1, y[n + 1], 0.0)
        red -= np.where(p.src == p.snk, 0.0, ych[p.snk] - ych[p.src])
        for r, cut in enumerate(self.cuts):
            s = y[self.nbase + r]
            if abs(s) > 1e-12:
                red -= s * cut.coef(p.src, p.snk, p.S)
        return red

    def solve_lp(self, t_end: float, batch: int = 300) -> tuple[float | None, np.ndarray | None]:
        """Column generation to a fully priced LP (None on time out). Returns (LP value, reduced
        costs of the pool)."""
        import highspy

        while True:
            self.h.setOptionValue("time_limit", float(max(0.05, t_end - time.perf_counter())))
            self.h.run()
            if self.h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
                return None, None
            y = np.asarray(self.h.getSolution().row_dual)
            red = self.reduced(y)
            red_new = np.where(self.in_lp, np.inf, red)
            neg = int((red_new < -1e-7).sum())
            if not neg:
                return float(self.h.getInfo().objective_function_value), red
            if time.perf_counter() >= t_end:
                return None, None
            k = min(batch, neg)
            self._add(np.argpartition(red_new, k - 1)[:k])

    def fix(self, red: np.ndarray, room: float) -> np.ndarray:
        """Reduced-cost fixing: keep the segments that can be in a solution within `room` of the LP
        (valid for the fully priced LP whose reduced costs `red` are). Returns `red` of those kept."""
        keep = np.flatnonzero((red <= room + 1e-7) | self.in_lp)
        self.pool = self.pool.take(keep)
        self.in_lp = self.in_lp[keep]
        self._chunks = None
        return red[keep]

    # ------------------------------------------------------------------ cuts
    def support(self) -> list[tuple[tuple[int, int, int], float]]:
        x = np.asarray(self.h.getSolution().col_value)
        off = self.n + 2
        return [(self.cols[j - off], float(x[j])) for j in np.flatnonzero(x > 1e-9) if j >= off]

    def sep_conn(self) -> list:
        import networkx as nx

        n, nc = self.n, self.nc
        G = nx.DiGraph()
        cover: dict[tuple[int, int], float] = {}
        for (a, b, S), v in self.support():
            if 1 <= b <= nc and a != b:
                G.add_edge(a, b, capacity=(G[a][b]["capacity"] if G.has_edge(a, b) else 0.0) + v)
            if a >= 1:
                for i in range(n):
                    if (S >> i) & 1:
                        cover[(i, a)] = cover.get((i, a), 0.0) + v
        have = set(self.cuts)
        out = []
        for i in range(n):
            H = G.copy()
            H.add_node(0)
            tot = 0.0
            for (ii, a), v in cover.items():
                if ii == i:
                    H.add_edge(a, "T", capacity=v)
                    tot += v
            if tot < 1e-6:
                continue
            f, (_, side) = nx.minimum_cut(H, 0, "T")
            if f < tot - 1e-5:
                Z = sum(1 << a for a in side if a != "T")
                cut = _Conn(Z, i, nc)
                if Z and cut not in have:
                    out.append(cut)
                    have.add(cut)
        return out

    def sep_subset_rows(self) -> list:
        sup = self.support()
        if not sup:
            return []
        Ss = np.array([S for (_, _, S), _ in sup], dtype=np.int64)
        xs = np.array([v for _, v in sup])
        have = set(self.cuts)
        found = []
        for a, b, c in itertools.combinations(range(self.n), 3):
            T = (1 << a) | (1 << b) | (1 << c)
            lhs = xs[np.bitwise_count(Ss & T) >= 2].sum()
            if lhs > 1.0 + 1e-4 and _SubsetRow(T) not in have:
                found.append((lhs, T))
        found.sort(reverse=True)
        return [_SubsetRow(T) for _, T in found[:SRC_PER_ROUND]]

    def add_cuts(self, cuts: list) -> None:
        if not self.cols:
            return
        a = np.array([c[0] for c in self.cols])
        b = np.array([c[1] for c in self.cols])
        S = np.array([c[2] for c in self.cols], dtype=np.int64)
        off = self.n + 2
        for cut in cuts:
            self.cuts.append(cut)
            v = cut.coef(a, b, S).astype(float)
            nz = np.flatnonzero(v)
            self.h.addRow(cut.lo, cut.up, len(nz), (off + nz).astype(np.int32), v[nz])


@dataclass
class Result:
    bound: float | None  # a lower bound on the truck's objective (None: nothing proven)
    value: float | None = None  # the objective of the best route `structure` returned, if better than the incumbent
    info: dict = field(default_factory=dict)


def setpart_bound(ctx: Ctx, spec: TruckSpec, ub: float | None, time_cap: float, gap: float = 0.01,
                  structure=None) -> Result:
    """A lower bound on the best route of `spec` (module docstring). With an incumbent `ub` the
    pool is fixed by reduced costs and its chains are searched; it stops once the bound is within
    `gap` of `ub`. `structure(allowed)` solves the arc model held to some arc options (stop p →
    {(stop q, chargers)}: a chain's, or one route's) and returns (its bound, its objective if
    better than the incumbent); without it no route is re-solved and the incumbent stays. The
    bound is never above the incumbent (the last, if improved: `Result.value`)."""
    t0 = time.perf_counter()
    t_end = t0 + time_cap
    info: dict = {}
    if not applicable(spec, ctx):
        return Result(None, info={"skipped": "not applicable"})
    pool = segment_pool(ctx, spec, t_end, max(MAX_STATES, int(STATES_PER_S * time_cap)))
    info["pool_s"] = time.perf_counter() - t0
    if pool is None:
        return Result(None, info={"skipped": "pool too large", **info})
    info["segments"], info["states"] = len(pool), pool.states
    M = Master(pool)
    const = pool.const
    lb = -math.inf
    rounds = 0
    red = None

    def done() -> bool:
        return ub is not None and lb >= ub * (1 - gap) - 1e-9

    last_lp = None
    while time.perf_counter() < t_end and not done():
        lp, red_lp = M.solve_lp(t_end)
        if lp is None:  # out of time: the last fully priced LP stands
            break
        red = red_lp
        lb, last_lp = max(lb, lp + const), lp + const
        rounds += 1
        if ub is not None:
            red = M.fix(red, ub - (lp + const))
        if done():
            break
        cuts = M.sep_conn()
        if not cuts:
            cuts = M.sep_subset_rows()
        if not cuts:
            break
        M.add_cuts(cuts)
    info.update(lp_rounds=rounds, cuts=len(M.cuts), lp_bound=lb, lp_s=time.perf_counter() - t0)
    bound = lb if np.isfinite(lb) else None
    res = Result(bound, info=info)
    if done() or red is None or ub is None or time.perf_counter() >= t_end:
        return _cap(res, ub)

    # the fixed pool's chains (`milp_chains`): the relaxation's optimum within a room over the LP
    # that doubles up to the incumbent's, then every chain below the target with its coupled bound;
    # the chains that undercut the target, least bound first, are solved exactly (`structure`: the
    # arc model held to the chain, when a segment is too long to order exactly)
    red = M.fix(red, ub - last_lp)
    info["pool_fixed"] = len(M.pool)
    curves = _Curves(ctx, spec)
    exact: dict[tuple[int, ...], float] = {}  # chains solved: their bounds
    labels: dict[tuple[int, int, int], tuple | None] = {}  # segments' Pareto orderings
    room = min(ub - last_lp, ROOM0 * abs(ub))
    while not done() and time.perf_counter() < t_end:
        full_room = ub - last_lp
        room = min(room, full_room)
        ch = milp_chains.build(M.pool, red, room, t_end)
        if ch is None:
            info["chains"] = f"too many states within {room:.3g} h, or out of time"
            break
        info.update(chain_room=room, chain_states=len(ch.keys))
        reach = last_lp + room  # every chain of relaxed cost up to here is in ch
        if ch.best + const > reach + 1e-9:  # no chain within the room: the room is a bound
            lb = max(lb, min(reach, ub))
            room *= 2
            continue
        lb = max(lb, ch.best + const)
        info["relaxed_opt"] = ch.best + const
        while not done() and time.perf_counter() < t_end:
            target = min(ub * (1 - gap), reach)
            cs = milp_chains.below(M.pool, red, room, ch, target - const, t_end)
            if cs is None:
                info["chains"] = "too many below the target"
                break
            lbs = [max(c + const, milp_chains.coupled(M.pool, ks, curves, spec.b0) + const,
                       exact.get(tuple(ks), -math.inf)) for c, ks in cs]
            info.update(chains_below=len(cs))
            todo = [i for i in np.argsort(lbs) if lbs[i] < target and tuple(cs[i][1]) not in exact]
            if not todo or len(exact) >= MAX_EVAL:
                lb = max(lb, min([target] + lbs))
                break
            ks = cs[todo[0]][1]
            segs = [(int(M.pool.src[k]), int(M.pool.snk[k]), int(M.pool.S[k])) for k in ks]
            labs = [labels.setdefault(sg, segment_labels(ctx, spec, M.pool, sg)) for sg in segs]
            b, val = None, None
            if all(lab is not None for lab in labs):  # the chain solved exactly over its orderings
                if any(not len(lab[1]) for lab in labs):
                    b = ub
                else:
                    r = milp_chains.exact([lab[0] for lab in labs], [sg[1] - 1 for sg in segs[:-1]], curves,
                                          spec.b0, ub - const, t_end)
                    if r is None:
                        break
                    b = r[0] + const
                    orders = None if r[1] is None else [lab[1][i] for lab, i in zip(labs, r[1])]
                    if orders is not None and structure is not None:  # its route, chargers and all
                        val = structure(_allowed(spec, M.pool, segs, orders))[1]
            elif structure is not None:
                b, val = structure(_allowed(spec, M.pool, segs))
            exact[tuple(ks)] = b if b is not None else -math.inf
            if val is not None and val < ub - 1e-9:
                ub = val
                res.value = val
        if info.get("chains") or len(exact) >= MAX_EVAL or reach >= ub * (1 - gap) - 1e-9:
            break
        room *= 2  # chains beyond the room may still undercut the target
    info.update(evaluated=len(exact), chains_s=time.perf_counter() - t0)
    res.bound = lb
    return _cap(res, ub)


def segment_labels(ctx: Ctx, spec: TruckSpec, pool: Pool, seg: tuple[int, int, int]
                   ) -> tuple[np.ndarray, list[tuple[int, ...]]] | None:
    """The Pareto-optimal orderings of one segment (src, snk, S): rows (driving hours, nominal
    energy, α-requirement on leaving the source, the masks and the end's reserve included, as in
    `segment_pool` but of one ordering each) and the orderings (delivery stop indices). None when
    it has more than MAX_LABEL_DELIVERIES deliveries."""
    a, b, S = seg
    stops, nc = spec.stops, pool.nc
    members = [pool.dels[i] for i in range(len(pool.dels)) if (S >> i) & 1]
    if len(members) > MAX_LABEL_DELIVERIES:
        return None
    u = stops[0].node if a == 0 else int(ctx.cn[a - 1])
    to_end = b == nc + 1
    v = stops[spec.terminal].node if to_end else int(ctx.cn[b - 1])
    budget = (spec.b0 if a == 0 else spec.cap) - spec.bmin
    need = stops[spec.terminal].mask_lb if to_end else 0.0
    Eh, En, Tt = ctx.ehat, ctx.e, ctx.tau
    if not members:
        return np.array([[Tt[u, v], En[u, v], Eh[u, v] + need]]), [()]
    dn = [stops[p].node for p in members]
    mask = [stops[p].mask_lb for p in members]
    mend = [stops[p].mask_lb if stops[p].mask_lb_last is None else stops[p].mask_lb_last for p in members]
    m, full = len(members), (1 << len(members)) - 1
    level: dict[tuple[int, int], list] = {}
    for k, d in enumerate(dn):  # label: (time, α-energy, nominal energy, requirement so far, order)
        if Eh[u, d] <= budget and np.isfinite(Tt[u, d]):
            level[(1 << k, k)] = [(float(Tt[u, d]), float(Eh[u, d]), float(En[u, d]), -math.inf, (k,))]
    final = []
    while level:
        nxt: dict[tuple[int, int], list] = {}
        for (Sm, last), labs in level.items():
            for t, cE, cN, rq, order in labs:
                if Sm == full:
                    E = cE + Eh[dn[last], v]
                    req = max(rq, cE + (mend if to_end else mask)[last], E + need)
                    if req <= budget and np.isfinite(E) and np.isfinite(Tt[dn[last], v]):
                        final.append((t + float(Tt[dn[last], v]), cN + float(En[dn[last], v]), req, order))
                    continue
                rq2 = max(rq, cE + mask[last])
                if rq2 > budget:
                    continue
                for j in range(m):
                    e2 = cE + Eh[dn[last], dn[j]]
                    if (Sm >> j) & 1 or e2 > budget:
                        continue
                    nxt.setdefault((Sm | 1 << j, j), []).append(
                        (t + float(Tt[dn[last], dn[j]]), float(e2), cN + float(En[dn[last], dn[j]]), rq2, order + (j,)))
        level = {key: _pareto(labs, 4) for key, labs in nxt.items()}
    final = _pareto(final, 3)
    if not final:
        return np.zeros((0, 3)), []
    return np.array([f[:3] for f in final]), [tuple(members[k] for k in f[3]) for f in final]


def _pareto(labs: list, dims: int) -> list:
    """The labels not dominated in their first `dims` entries (all ≤, one <; ties keep the first)."""
    labs = sorted(labs, key=lambda x: x[:dims])
    out: list = []
    for x in labs:
        if not any(all(y[d] <= x[d] for d in range(dims)) for y in out):
            out.append(x)
    return out


def _allowed(spec: TruckSpec, pool: Pool, segs: list[tuple[int, int, int]],
             orders: list[tuple[int, ...]] | None = None) -> dict[int, set]:
    """The arc options (stop p → {(stop q, chargers)}) of the routes that follow the chain `segs`:
    each segment's deliveries in any order (or in `orders`, one per segment), joined through the
    chargers between them."""
    out: dict[int, set] = {}
    prev, pending = [0], ()

    def link(A, B, chs: tuple) -> None:
        for p in A:
            out.setdefault(p, set()).update((q, chs) for q in B if q != p)

    for j, (a, b, S) in enumerate(segs):
        members = list(orders[j]) if orders is not None else \
            [pool.dels[i] for i in range(len(pool.dels)) if (S >> i) & 1]
        if members:
            if orders is None:
                link(prev, members, pending)
                link(members, members, ())
                prev = members
            else:
                link(prev, members[:1], pending)
                for x, y in zip(members, members[1:]):
                    link([x], [y], ())
                prev = members[-1:]
            pending = ()
        if b <= pool.nc:
            pending = pending + (b - 1,)
    link(prev, [spec.terminal], pending)
    return out


def _cap(res: Result, ub: float | None) -> Result:
    if res.bound is not None and ub is not None:
        res.bound = min(res.bound, ub)
    return res
