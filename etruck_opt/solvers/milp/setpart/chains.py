"""Chains of segments over a fixed set-partitioning pool (`pool`, after the `master`'s fixing).

A route of one flexible truck is a chain of segments: start → charger → … → end, covering every
delivery once. Over the pool left by reduced-cost fixing this module

* finds the relaxation's **exact optimum** by dynamic programming over states (deliveries
  served, where the chain stands): the segments' relaxed costs add up, so the state is enough.
  The states kept are those some chain reaches with reduced costs summing to at most the room
  (incumbent − LP bound): no chain better than the incumbent passes through any other;
* **enumerates every chain** whose relaxed cost is below a target, by depth-first search pruned
  with the exact cost-to-go;
* gives each chain a **coupled bound**: the relaxation lets every segment pick its own charge
  level, while a real route leaves charger j with L_j ≥ its arrival level L_{j-1} − E_j. With
  each segment's least driving time, least nominal energy E_j and least α-requirement (each a
  lower bound over the segment's orderings, and the charging time is non-decreasing in both),
  the least charging time of the chain is a separable piecewise-linear program over the chain
  constraints L_j ≥ L_{j-1} − E_j. Its optimum lies at a vertex, where each level is a knot or
  a bound of its own or of a level tied to it through the chain, shifted by the energies in
  between; a dynamic program over those candidates solves it exactly (`charge`);
* **solves one chain exactly** (`exact`): given each segment's Pareto-optimal orderings
  (`labels.segment_labels`), a branch and bound over the segments' labels with that
  coupled charging; unbranched segments stand at their least time, energy and requirement.

The least of the coupled or exact bounds over every chain below the target (or the target itself) is a
lower bound on every route.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

MAX_STATES = 3_000_000  # chain states: beyond this no chain bound is claimed
MAX_CHAINS = 20_000  # chains enumerated below a target: beyond this the enumeration gives up
PAIRS = 2_000_000  # (state, segment) pairs per vectorised block (bounds the memory of one step)


@dataclass
class Chains:
    """The chain states of a pool: sorted keys (mask · W + node) and the least relaxed cost from
    each state to the end (inf where none); `best` is the relaxation's optimum (master units)."""

    keys: np.ndarray
    ctg: np.ndarray
    best: float
    W: int
    full: int

    def cost_to_go(self, m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The least relaxed cost to the end from the states (deliveries served `m`, node `v`); inf if unknown."""
        k = m * self.W + v
        i = np.minimum(np.searchsorted(self.keys, k), len(self.keys) - 1)
        return np.where(self.keys[i] == k, self.ctg[i], np.inf)


def _pairs(m: np.ndarray, S: np.ndarray):
    """Indices (state, segment) of the disjoint pairs, in blocks of at most PAIRS."""
    step = max(1, PAIRS // max(1, len(S)))
    for a in range(0, len(m), step):
        ii, jj = np.nonzero((m[a:a + step, None] & S[None, :]) == 0)
        yield ii + a, jj


def build(pool, red: np.ndarray, room: float, t_end: float = math.inf) -> Chains | None:
    """The states reachable within `room` of reduced cost, with their exact cost-to-go: `best` is the
    relaxation's optimum when it is at most LP + `room` (every such chain passes only through these states),
    and LP + `room` bounds it otherwise. None past MAX_STATES states or `t_end`."""
    n, nc = len(pool.dels), pool.nc
    W, full, end = nc + 2, (1 << n) - 1, nc + 1
    use = red <= room + 1e-7
    by_src = [np.flatnonzero((pool.src == v) & use) for v in range(nc + 1)]
    # forward: the least reduced cost of reaching each state
    keys, rcs = np.array([0], dtype=np.int64), np.array([0.0])
    fm, fv, fr = np.array([0], dtype=np.int64), np.array([0]), np.array([0.0])
    while len(fm):
        nk, nr = [], []
        for v in np.unique(fv):
            g = by_src[v]
            g = g[pool.snk[g] != end]
            if not len(g):
                continue
            sel = fv == v
            sm, sr = fm[sel], fr[sel]
            for ii, jj in _pairs(sm, pool.S[g]):
                r = sr[ii] + red[g[jj]]
                ok = r <= room + 1e-7
                k = g[jj[ok]]
                nk.append((sm[ii[ok]] | pool.S[k]) * W + pool.snk[k])
                nr.append(r[ok])
        if not nk:
            break
        if time.perf_counter() > t_end:
            return None
        nk, nr = np.concatenate(nk), np.concatenate(nr)
        if not len(nk):
            break
        o = np.lexsort((nr, nk))
        nk, nr = nk[o], nr[o]
        f = np.r_[True, nk[1:] != nk[:-1]]
        nk, nr = nk[f], nr[f]
        i = np.minimum(np.searchsorted(keys, nk), len(keys) - 1)
        old = np.where(keys[i] == nk, rcs[i], np.inf)
        better = nr < old - 1e-9
        nk, nr = nk[better], nr[better]
        keys, rcs = np.r_[keys, nk], np.r_[rcs, nr]
        o = np.lexsort((rcs, keys))
        keys, rcs = keys[o], rcs[o]
        f = np.r_[True, keys[1:] != keys[:-1]]
        keys, rcs = keys[f], rcs[f]
        if len(keys) > MAX_STATES:
            return None
        fm, fv, fr = nk // W, nk % W, nr
    # backward: cost-to-go, by decreasing number of deliveries served
    ch = Chains(keys, np.full(len(keys), np.inf), math.inf, W, full)
    sm_all, sv_all = keys // W, keys % W
    pc = np.bitwise_count(sm_all)
    for P in range(n, -1, -1):
        at = np.flatnonzero(pc == P)
        for _ in range(nc + 2):  # segments that serve nothing keep P: relax until stable
            changed = False
            for v in np.unique(sv_all[at]):
                idx = at[sv_all[at] == v]
                g = by_src[v]
                if not len(g):
                    continue
                sm = sm_all[idx]
                best = ch.ctg[idx].copy()
                for ii, jj in _pairs(sm, pool.S[g]):
                    k = g[jj]
                    m2, w = sm[ii] | pool.S[k], pool.snk[k]
                    tail = np.where(w == end, np.where(m2 == full, 0.0, np.inf), ch.cost_to_go(m2, w))
                    np.minimum.at(best, ii, pool.cost[k] + tail)
                if (best < ch.ctg[idx] - 1e-12).any():
                    changed = True
                    ch.ctg[idx] = best
            if not changed or time.perf_counter() > t_end:
                break
        if time.perf_counter() > t_end:
            return None
    ch.best = float(ch.cost_to_go(np.array([0]), np.array([0]))[0])
    return ch


def below(pool, red: np.ndarray, room: float, ch: Chains, target: float,
          t_end: float = math.inf) -> list[tuple[float, list[int]]] | None:
    """Every chain of relaxed cost below `target` (master units; at most LP + the `room` of
    `ch`), as (cost, segment indices). None past MAX_CHAINS chains or `t_end`."""
    nc = pool.nc
    end = nc + 1
    use = red <= room + 1e-7
    by_src = [np.flatnonzero((pool.src == v) & use) for v in range(nc + 1)]
    out: list[tuple[float, list[int]]] = []
    stack = [(0, 0, 0.0, [])]
    while stack:
        m, v, c, path = stack.pop()
        g = by_src[v]
        g = g[(pool.S[g] & m) == 0]
        if not len(g):
            continue
        m2, w = m | pool.S[g], pool.snk[g]
        tail = np.where(w == end, np.where(m2 == ch.full, 0.0, np.inf), ch.cost_to_go(m2, w))
        c2 = c + pool.cost[g]
        for j in np.flatnonzero(c2 + tail < target):
            k = int(g[j])
            if w[j] == end:
                out.append((float(c2[j]), path + [k]))
            else:
                stack.append((int(m2[j]), int(w[j]), float(c2[j]), path + [k]))
        if len(out) > MAX_CHAINS or time.perf_counter() > t_end:
            return None
    out.sort(key=lambda x: x[0])
    return out


def coupled(pool, ks: list[int], curves, b0: float) -> float:
    """The coupled bound of the chain `ks` (module docstring), master units: its segments' least
    driving times plus the least charging time under L_j ≥ L_{j-1} − E_j."""
    ks = list(ks)
    chargers = [int(pool.snk[k]) - 1 for k in ks[:-1]]
    return float(pool.t[ks].sum()) + charge(pool.en[ks], pool.rq[ks], chargers, curves, b0)


def charge(E: np.ndarray, rq: np.ndarray, chargers: list[int], curves, b0: float) -> float:
    """The least charging time of a chain (segment j: nominal energy E[j], α-requirement rq[j], ended for
    j < J − 1 by charger `chargers[j]`), exactly: min Σ_j φ_j(L_j) − φ_j(L_{j-1} − E_{j-1}) over L_0 = b0,
    L_j ∈ [b_min + rq[j], cap], L_j ≥ L_{j-1} − E_{j-1} (module docstring)."""
    J = len(E)
    if J == 1:
        return 0.0
    cap, bmin = curves.cap, curves.bmin
    ch = chargers
    lo = [b0] + [bmin + float(r) for r in rq[1:]]  # L_j ≥ lo[j]; L_0 = b0
    cum = np.r_[0.0, np.cumsum(E)]  # levels tied through the chain differ by the energies between
    anchors = [np.array([b0])]
    for j in range(1, J):
        a = [lo[j], cap, *curves.pw[ch[j - 1]].b]
        if j < J - 1:
            a += [b + E[j] for b in curves.pw[ch[j]].b]
        anchors.append(np.array(a))
    prev_L, prev_V = np.array([b0]), np.array([0.0])
    for j in range(1, J):
        c = np.unique(np.concatenate([anchors[i] + cum[i] - cum[j] for i in range(J)]))
        L = c[(c >= lo[j] - 1e-9) & (c <= cap + 1e-9)]
        if not len(L):
            return math.inf
        k = ch[j - 1]
        arr = prev_L - E[j - 1]  # arrival at charger k from each previous level
        base = prev_V - curves.phi(k, arr)
        ok = arr[None, :] <= L[:, None] + 1e-9  # L_j ≥ arrival
        prev_L, prev_V = L, curves.phi(k, L) + np.where(ok, base[None, :], np.inf).min(axis=1)
    return float(prev_V.min())


def exact(labels: list[np.ndarray], chargers: list[int], curves, b0: float, cutoff: float,
          t_end: float = math.inf) -> tuple[float, list[int] | None] | None:
    """The least cost of a chain whose segment j takes one of its labels `labels[j]` (rows: hours, nominal
    energy, α-requirement), by branch and bound: (cost, each segment's label), (cutoff, None) if none is
    below `cutoff`, None past `t_end`."""
    # an unbranched segment stands at its least time, energy and requirement: the charging time is
    # non-decreasing in both, so that bounds every completion
    J = len(labels)
    lows = np.array([lab.min(axis=0) for lab in labels])
    best, arg = cutoff, None
    stack: list[list[int]] = [[]]
    while stack:
        if time.perf_counter() > t_end:
            return None
        pick = stack.pop()
        rows = np.array([labels[j][i] for j, i in enumerate(pick)] + list(lows[len(pick):]))
        v = float(rows[:, 0].sum()) + charge(rows[:, 1], rows[:, 2], chargers, curves, b0)
        if v >= best - 1e-12:
            continue
        if len(pick) == J:
            best, arg = v, pick
            continue
        j = len(pick)
        stack += [pick + [int(i)] for i in np.argsort(-labels[j][:, 0])]  # the fastest first
    return best, arg
