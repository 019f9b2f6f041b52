"""The set-partitioning master: segments as columns, solved as an LP by column generation.

Rows: each delivery once, one segment from the start, one into the end, flow conservation at
each charger. The pricing is a scan of the pool. Cuts: connectivity (a set of chargers the chain
never enters serves nothing; exact by min-cut) and subset rows on delivery triplets. Given an
incumbent, reduced-cost fixing removes every segment that cannot be in a better route.
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from ..cuts import quiet_highs
from .pool import Pool

CHUNK = 8  # bits per lookup table in the pricing


SRC_PER_ROUND = 30  # subset-row cuts added per round


ARTIFICIAL = 1e4  # cost of the artificial columns that keep the first LPs feasible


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
        """The reduced costs of every segment of the pool under the row duals `y` (cuts included)."""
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
        """The LP's segments with a positive value: ((src, snk, S), value)."""
        x = np.asarray(self.h.getSolution().col_value)
        off = self.n + 2
        return [(self.cols[j - off], float(x[j])) for j in np.flatnonzero(x > 1e-9) if j >= off]

    def sep_conn(self) -> list:
        """Connectivity cuts (`_Conn`) violated at the LP point: per delivery, a min cut between the start and
        the chargers whose segments serve it; only cuts not in the LP yet."""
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
        """The subset-row cuts on delivery triplets most violated at the LP point (SRC_PER_ROUND at most)."""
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
        """Add `cuts` as rows of the LP over its columns (nothing while it has none)."""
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
