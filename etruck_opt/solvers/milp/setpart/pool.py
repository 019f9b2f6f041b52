"""The segment pool of the set-partitioning bound, by dynamic programming over delivery subsets.

A route is cut at its charger stops into segments (start or charger → deliveries → charger or
end). For each (source, set, last delivery) the least driving time, the least α-energy and a
lower bound on the requirement are each minimised on their own, so every real ordering costs at
least as much; a state survives only if some ordering meets every arrival requirement. Charging
is telescoped per segment: with L_j the level on leaving segment j's source, E_j its nominal
energy and φ_j the curve PWL of the charger that starts it, the charging time
Σ_j φ_j(L_j) − φ_j(L_{j-1} − E_{j-1}) regroups so that segment j contributes
[source is a charger]·φ_src(L_j) − [sink is a charger]·φ_sink(L_j − E_j), which depends on its
own L_j only. Dropping the coupling L_j ≥ L_{j-1} − E_{j-1}, each segment takes
its best L_j in [b_min + req_j, cap] (the start's is b0): a relaxation, so its costs are bounds.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..context import Ctx
from ..types import TruckSpec

MAX_DELIVERIES = 40  # bit masks in int64; the DP is the limit long before


STATES_PER_S = 140_000  # the state cap grows with the bound's time: this many states per second


MAX_STATES = 3_000_000  # the least cap on DP states over all sources: beyond the cap no pool is built (None)


@dataclass
class Pool:
    """Segments: source (0 = start, 1 … nc = chargers), sink (1 … nc = chargers, nc + 1 = end),
    delivery bit mask (bit i = the i-th delivery stop in `dels`) and cost (hours)."""

    src: np.ndarray
    snk: np.ndarray
    S: np.ndarray
    cost: np.ndarray
    # each on its own a lower bound over the segment's orderings: driving hours, nominal energy
    # used, α-requirement on leaving the source (for the coupled bound of `chains`)
    t: np.ndarray
    en: np.ndarray
    rq: np.ndarray
    dels: list[int]
    nc: int
    const: float  # unloading hours and the start time: in every route
    states: int = 0

    def take(self, ix: np.ndarray) -> "Pool":
        """The pool of the segments at indices `ix`."""
        return Pool(self.src[ix], self.snk[ix], self.S[ix], self.cost[ix], self.t[ix], self.en[ix], self.rq[ix],
                    self.dels, self.nc, self.const, self.states)

    def __len__(self) -> int:
        return len(self.S)


def applicable(spec: TruckSpec, ctx: Ctx) -> bool:
    """Whether the bound applies: a flexible truck that starts away from a charger, may charge, has no
    blocked port windows, ends at a node and has 2 … MAX_DELIVERIES deliveries."""
    n = sum(1 for s in spec.stops if s.kind == "delivery")
    return (spec.flexible and not spec.empty and spec.start_charger < 0 and not spec.blocked
            and len(ctx.charger_nodes) > 0 and 2 <= n <= MAX_DELIVERIES and spec.stops[spec.terminal].kind == "end")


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


class Curves:
    """Each charger's curve PWL T(b) (the MILP's), evaluated clamped to [b_min, cap]."""

    def __init__(self, ctx: Ctx, spec: TruckSpec):
        self.pw = [ctx.pwl(ctx.curve_group[k], spec.cap, spec.bmin) for k in range(len(ctx.charger_nodes))]
        self.cap, self.bmin = spec.cap, spec.bmin

    def phi(self, k: int, x: np.ndarray) -> np.ndarray:
        """T(x) of charger k's curve, x clamped to [b_min, cap]."""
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
    Eh, En, Tt = ctx.energy_alpha, ctx.energy, ctx.time
    Ed = Eh[np.ix_(dn, dn)].copy()
    np.fill_diagonal(Ed, np.inf)
    Edn = En[np.ix_(dn, dn)]
    Td = Tt[np.ix_(dn, dn)]
    mask = np.array([stops[p].mask_lb for p in dels])
    mlast = np.array([stops[p].mask_lb if stops[p].mask_lb_last is None else stops[p].mask_lb_last for p in dels])
    start, end = stops[0].node, stops[spec.terminal].node
    need_end = stops[spec.terminal].mask_lb
    cn = [int(c) for c in ctx.charger_nodes]
    nc = len(cn)
    curves = Curves(ctx, spec)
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
