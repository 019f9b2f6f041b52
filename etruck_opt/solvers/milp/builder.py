"""Pyomo model-building helpers and the HiGHS run, shared by the arc model and the segment model.

Charging time T(b), the hours from empty, is a PWL (`core.pwl`); T(N_in) at arrival must be exact
from below (the objective wants it large) and T(y) at the target from above (it wants it small):
with the incremental formulation a binary is needed only between concave runs (arrival) / convex
runs (target), plus the valid row T(y) − T(N_in) ≥ (fastest rate)·(y − N_in).
"""
from __future__ import annotations

import logging
import math
import sys
import time
from typing import Any

import numpy as np

from ..core.pwl import PWL
from ..core.result import SolveResult


def stderr_logger() -> logging.Logger:
    """The logger that streams HiGHS output to stderr (`verbose`)."""
    log = logging.getLogger("etruck_opt.highs")
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(message)s"))
        log.addHandler(h)
        log.propagate = False
    log.setLevel(logging.INFO)
    return log


def value(x: Any) -> float:
    """The value of a Pyomo expression or number (0.0 when unset)."""
    import pyomo.environ as pe

    if isinstance(x, (int, float)):
        return float(x)
    v = pe.value(x, exception=False)
    return float(v) if v is not None else 0.0


class LoadRate:
    """Seconds per constraint row that handing a model to HiGHS takes on this machine, learnt from
    the models loaded so far in this process (a cautious prior until the first one)."""

    def __init__(self, prior_s: float = 2e-4):
        self.per_row = prior_s
        self.seen = 0

    def seconds(self, rows: int) -> float:
        """The expected load time of a model with `rows` rows."""
        return rows * self.per_row

    def observe(self, rows: int, seconds: float) -> None:
        """Learn from one load (models under 500 rows say little: mostly fixed overhead)."""
        if rows < 500:
            return
        rate = seconds / rows
        self.per_row = rate if self.seen == 0 else 0.7 * self.per_row + 0.3 * rate
        self.seen += 1


LOAD_RATE = LoadRate()


class Builder:
    """Pyomo model-building helpers and the HiGHS run, shared by the arc and the segment model:
    needs `self.m` (v: VarList, y: binary VarList, c: ConstraintList) and `self.settings`."""

    def var(self, lb: float | None = 0.0, ub: float | None = None):
        """A new continuous variable with bounds [lb, ub]."""
        v = self.m.v.add()
        v.setlb(lb)
        v.setub(ub)
        return v

    def binary(self):
        """A new binary variable."""
        return self.m.y.add()

    def add(self, expr) -> None:
        """Add a constraint (a constant False becomes an infeasible row, a constant True nothing)."""
        if isinstance(expr, (bool, np.bool_)):  # a constraint between constants
            if not expr:
                self.m.c.add(self.var(1.0, 1.0) <= 0.0)
            return
        self.m.c.add(expr)

    def pwl_time(self, b, use, pwl: PWL, kind: str):
        """T(b) as a linear expression; kind 'upper' (exact from below where the objective wants
        it large: b_in) or 'lower' (from above, objective wants it small: b_out). b = β0·use + Σδ."""
        w = pwl.widths
        s = pwl.slopes
        deltas = [self.var(0.0, wk) for wk in w]
        self.add(b == pwl.b[0] * use + sum(deltas))
        runs = pwl.runs("concave" if kind == "upper" else "convex")
        prev_y = None
        for r, run in enumerate(runs):
            if r == 0:
                for k in run:
                    self.add(deltas[k] <= w[k] * use)
                continue
            y = self.binary()
            self.add(y <= (use if prev_y is None else prev_y))
            full_prev = sum(w[k] for k in runs[r - 1])
            self.add(sum(deltas[k] for k in runs[r - 1]) >= full_prev * y)
            for k in run:
                self.add(deltas[k] <= w[k] * y)
            prev_y = y
        return pwl.t[0] * use + sum(sk * d for sk, d in zip(s, deltas))

    def charge_slot(self, use, pw: PWL, cap: float, lo: float) -> tuple[Any, Any, Any, Any]:
        """One charge at a curve group chosen with weight `use`: arrival level n ∈ [lo, cap] and
        target y ≥ n (both 0 when unused), T(n) exact from below and T(y) from above, and the
        valid row T(y) − T(n) ≥ (fastest rate)·(y − n) that keeps the LP from booking negative
        time. Returns (n, y, T(n), T(y))."""
        n_in, y = self.var(0.0, cap), self.var(0.0, cap)
        self.add(n_in <= cap * use)
        self.add(n_in >= lo * use)
        self.add(y >= n_in)
        self.add(y <= cap * use)
        t_in = self.pwl_time(n_in, use, pw, "upper")
        t_out = self.pwl_time(y, use, pw, "lower")
        self.add(t_out - t_in >= min(pw.slopes) * (y - n_in))
        return n_in, y, t_in, t_out

    def epigraph(self, y, use, pwl: PWL):
        """τ ≥ T(y) for a convex T (one convex run): the perspective of its pieces, no binaries."""
        tau = self.var(0.0, None)
        for sk, bk, tk in zip(pwl.slopes, pwl.b, pwl.t):
            self.add(tau >= sk * y + (tk - sk * bk) * use)
        return tau

    def run(self, time_limit: float, warm: bool, fix_to_values: bool = False,
            cutoff: float | None = None) -> SolveResult:
        """One HiGHS run; `cutoff`: only solutions below it are of interest (HiGHS prunes on it;
        'infeasible' then means none below it)."""
        from pyomo.contrib.appsi.solvers import Highs

        st = self.settings
        solver = getattr(self, "_solver", None)
        if solver is None:
            solver = self._solver = Highs()
            solver.config.mip_gap = st.mip_gap
            solver.config.load_solution = False
            solver.config.stream_solver = False
            if st.verbose:
                solver.config.solver_output_logger = stderr_logger()
                solver.config.log_level = logging.INFO
            solver.highs_options = {"threads": int(st.threads), "random_seed": int(st.seed),
                                    "mip_feasibility_tolerance": 1e-8, "primal_feasibility_tolerance": 1e-8}
        t0 = time.perf_counter()
        t_end = t0 + max(0.05, float(time_limit))
        if not getattr(self, "_loaded", False):  # handing the model to HiGHS is part of the time limit
            rows = len(self.m.c)
            if LOAD_RATE.seconds(rows) > float(time_limit):
                return SolveResult("time_limit", None, None, 0.0, "no time to load the model")
            solver.set_instance(self.m)
            self._loaded = True
            LOAD_RATE.observe(rows, time.perf_counter() - t0)
        solver.config.time_limit = max(0.02, t_end - time.perf_counter())
        solver.config.warmstart = bool(warm)
        solver.highs_options["objective_bound"] = float(cutoff) if cutoff is not None else math.inf
        res = solver.solve(self.m)
        runtime = time.perf_counter() - t0
        tc = str(res.termination_condition).rsplit(".", 1)[-1]
        obj = res.best_feasible_objective
        bound = res.best_objective_bound
        has = obj is not None and math.isfinite(obj)
        if has:
            res.solution_loader.load_vars()
        if tc == "optimal":
            status = "optimal"
        elif tc in ("infeasible", "infeasibleOrUnbounded"):
            status = "infeasible"
        elif has:
            status = "feasible"
        else:
            status = "time_limit"
        if bound is None or not math.isfinite(bound):
            bound = obj if status == "optimal" else None
        return SolveResult(status, obj if has else None, bound, runtime, tc)
