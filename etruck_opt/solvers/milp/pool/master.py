"""The set-partitioning master over routes of pooled deliveries: columns are delivery subsets.

Rows: every delivery exactly once, at most `m` routes. The LP is solved by column generation
over a column pool (highspy directly: many cheap re-solves), pricing = a scan of the whole pool,
so the LP is the pool's LP optimum; its duals give every column's reduced cost (for reduced-cost
fixing). The integer master (Pyomo + HiGHS) is built over the columns kept, with mutable costs so
that the lazy costing of `driver` can re-solve it warm.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..builder import Builder
from ..cuts import quiet_highs
from ..types import Settings

ARTIFICIAL = 1e4  # cost of the artificial columns that keep the first LPs feasible (hours)
BATCH = 300  # columns added per pricing round


@dataclass
class LPResult:
    """The LP optimum over a column pool and every column's reduced cost under its duals."""

    value: float
    red: np.ndarray
    pi: np.ndarray  # the delivery rows' duals
    mu: float  # the fleet row's dual (≤ 0)
    x: np.ndarray  # every column's value in the optimum
    rounds: int
    columns: int


def bit_matrix(masks: np.ndarray, n: int) -> np.ndarray:
    """The columns' delivery incidence (len(masks) × n, 0/1)."""
    return ((masks[:, None] >> np.arange(n)[None, :]) & 1).astype(float)


def solve_lp(masks: np.ndarray, cost: np.ndarray, n: int, m: int, t_end: float, threads: int = 1) -> LPResult | None:
    """The LP over every column (bit mask `masks`, cost `cost`) with each delivery once and at most `m`
    routes, by column generation from the cheapest column of each delivery; None past `t_end` or when
    some delivery is in no column (the artificials stay in the optimum). `threads` as the MILP's (HiGHS keeps
    one thread scheduler per process)."""
    h = quiet_highs()
    h.setOptionValue("threads", int(threads))
    inf = math.inf
    for _ in range(n):
        h.addRow(1.0, 1.0, 0, np.array([], dtype=np.int32), np.array([]))
    h.addRow(-inf, float(m), 0, np.array([], dtype=np.int32), np.array([]))
    for r in range(n):
        h.addCol(ARTIFICIAL, 0.0, inf, 1, np.array([r], dtype=np.int32), np.array([1.0]))
    B = bit_matrix(masks, n)
    in_lp = np.zeros(len(masks), dtype=bool)

    added: list[int] = []

    def add(ix: np.ndarray) -> None:
        added.extend(int(j) for j in ix)
        for j in ix:
            rows = np.r_[np.flatnonzero(B[j]), n].astype(np.int32)
            h.addCol(float(cost[j]), 0.0, inf, len(rows), rows, np.ones(len(rows)))
        in_lp[ix] = True

    first = [int(np.flatnonzero(B[:, i] > 0)[np.argmin(cost[B[:, i] > 0])]) for i in range(n) if B[:, i].any()]
    add(np.unique(np.array(first, dtype=int)))
    rounds = 0
    while True:
        h.setOptionValue("time_limit", float(max(0.05, t_end - time.perf_counter())))
        h.run()
        if h.getModelStatus().name != "kOptimal":
            return None
        rounds += 1
        y = np.asarray(h.getSolution().row_dual)
        red = cost - B @ y[:n] - y[n]
        neg = np.flatnonzero((red < -1e-9) & ~in_lp)
        if not len(neg):
            x = np.asarray(h.getSolution().col_value)
            if x[:n].max(initial=0.0) > 1e-7:  # an artificial in the optimum: no partition exists
                return None
            value = float(h.getInfo().objective_function_value)
            xs = np.zeros(len(masks))
            xs[np.array(added, dtype=int)] = x[n:n + len(added)]
            return LPResult(value, red, y[:n].copy(), float(min(0.0, y[n])), xs, rounds, int(in_lp.sum()))
        if time.perf_counter() > t_end:
            return None
        add(neg[np.argsort(red[neg])[:BATCH]])


class IntegerMaster(Builder):
    """min Σ c_S x_S: every delivery once, at most `m` routes, x binary (Pyomo + HiGHS via `Builder.run`)."""

    def __init__(self, masks: np.ndarray, cost: np.ndarray, n: int, m: int, settings: Settings):
        import pyomo.environ as pe

        self.settings = settings
        self.masks = masks
        J = range(len(masks))
        self.m = M = pe.ConcreteModel()
        M.x = pe.Var(J, domain=pe.Binary)
        M.c = pe.Param(J, initialize={j: float(cost[j]) for j in J}, mutable=True)
        B = bit_matrix(masks, n)
        by_del = [np.flatnonzero(B[:, i]).tolist() for i in range(n)]
        M.once = pe.Constraint(range(n), rule=lambda _, i: sum(M.x[j] for j in by_del[i]) == 1)
        M.m = pe.Param(initialize=float(m), mutable=True)
        M.fleet = pe.Constraint(expr=sum(M.x[j] for j in J) <= M.m)
        M.obj = pe.Objective(expr=sum(M.c[j] * M.x[j] for j in J), sense=pe.minimize)

    def set_cost(self, j: int, c: float) -> None:
        """Change column j's cost (the next solve sees it)."""
        self.m.c[j] = float(c)

    def set_fleet(self, m: int) -> None:
        """Change the most routes allowed."""
        self.m.m = float(m)

    def start_from(self, chosen: list[int]) -> None:
        """A MIP start: the columns `chosen` at 1, every other at 0."""
        on = set(chosen)
        for j in self.m.x:
            self.m.x[j].set_value(1.0 if j in on else 0.0)

    def chosen(self) -> list[int]:
        """The columns at 1 in the loaded solution."""
        return [j for j in self.m.x if (self.m.x[j].value or 0.0) > 0.5]

    def solve(self, time_limit: float, warm: bool):
        """One HiGHS run (`Builder.run`): a SolveResult."""
        return self.run(time_limit, warm)
