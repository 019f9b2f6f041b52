"""Column generation for the LP bound of the pool's set partitioning, with exact pricing.

Columns are delivery subsets with the relaxed cost of their best route (`relaxed`). Start: every
subset of one or two deliveries and the heuristic plan's routes. Each round solves the LP
(`master.solve_lp`) and prices by the relaxed labelling pruned with the duals (`relaxed.duals`), on a
beam of the least reduced-cost states per layer (cheap, no proof) until that finds nothing, then
exactly. A complete pricing round that finds no column of negative reduced cost proves the LP optimal over
every column, so its value is a lower bound; a complete round that does find some still gives the
Lagrangian bound LP + m · (least reduced cost). Once optimal, one more labelling collects every
column of reduced cost ≤ ub − LP: no plan better than ub uses any other (reduced-cost fixing).
Unfinished, the bound is the best of that Lagrangian bound, the same with the walk table's least reduced
cost (`relaxed.walk_bound`, every round) and the entry bound (`relaxed.entry_bound`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .master import LPResult, solve_lp
from .relaxed import INF, QUICK_CELLS, Relaxation, duals, entry_bound, subset_bound, subset_bounds, walk_bound

MAX_FOUND = 300  # columns a pricing round brings before it stops (not a proof then)
BIG = 1e4  # the cost of a column proven to have no route (hours)
BEAM = 3000  # states per layer of the heuristic pricing rounds (an exact round follows one that finds fewer
FEW = 20  # columns than FEW: the LP is close to its optimum, and a complete round proves it or gives a bound)


@dataclass
class Generated:
    """The outcome: columns (masks, relaxed costs), the last LP, the best valid bound found (None: none)
    and whether `masks` holds every column some plan of cost ≤ ub may use (`fixed`)."""

    masks: np.ndarray
    cost: np.ndarray
    lp: LPResult | None = None
    bound: float | None = None
    fixed: bool = False
    missing: list[int] = field(default_factory=list)  # deliveries in no column at all (the labelling complete)
    info: dict = field(default_factory=dict)


def _merge(masks: np.ndarray, cost: np.ndarray, m2: np.ndarray, c2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The union of two column sets, the cheaper cost per subset."""
    m = np.r_[masks, m2].astype(np.int64)
    c = np.r_[cost, c2].astype(float)
    o = np.lexsort((c, m))
    m, c = m[o], c[o]
    f = np.r_[True, m[1:] != m[:-1]] if len(m) else np.zeros(0, dtype=bool)
    return m[f], c[f]


def generate(rel: Relaxation, dels: list[int], unload: list[float], b0: float, m: int, ub: float,
             extra: tuple[np.ndarray, np.ndarray], t_end: float, threads: int = 1,
             t_fix: float | None = None) -> Generated:
    """Column generation (see the module docstring) until `t_end`, the reduced-cost fixing once the LP is
    optimal until `t_fix` (default `t_end`); `extra`: columns to start with (masks;
    their costs are replaced by their relaxed bounds: every cost in the master must be a lower bound)."""
    n = len(dels)
    info: dict = {}
    t0 = time.perf_counter()
    ext_m, ext_c = [], []
    for mk in extra[0]:
        c = subset_bound(rel, [d for i, d in enumerate(dels) if (int(mk) >> i) & 1], unload, b0, t_end, QUICK_CELLS)
        if c is not None and c < INF:
            ext_m.append(int(mk))
            ext_c.append(c)
    extra = (np.array(ext_m, dtype=np.int64), np.array(ext_c, dtype=float))
    sb = subset_bounds(rel, dels, unload, b0, t_end, max_size=2)
    served = int(np.bitwise_or.reduce(sb.masks)) if len(sb.masks) else 0
    missing = [dels[i] for i in range(n) if not (served >> i) & 1]
    if missing and sb.complete:  # a proof needs every route: a longer one may reach what short ones do not
        full = subset_bounds(rel, dels, unload, b0, t_end)
        served = int(np.bitwise_or.reduce(full.masks)) if len(full.masks) else 0
        missing = [dels[i] for i in range(n) if not (served >> i) & 1] if full.complete else []
        if not full.complete:
            info["unproven"] = "some deliveries have no route of one or two deliveries; the full labelling did not end"
    masks, cost = _merge(sb.masks, sb.cost, *extra)
    out = Generated(masks, cost, missing=missing if sb.complete else [], info=info)
    if missing or not sb.complete or "unproven" in info:
        return out
    lag, lag_from = entry_bound(rel, dels), "each delivery's shortest way in"
    rounds, converged, exact_next = 0, False, False
    lp = None
    info["initial_s"] = time.perf_counter() - t0
    lp_s = 0.0
    refined: dict[int, float] = {}

    def known() -> tuple[np.ndarray, np.ndarray]:
        ks = np.array(sorted(refined), dtype=np.int64)
        return ks, np.array([refined[int(k)] for k in ks], dtype=float)

    while time.perf_counter() < t_end:
        t1 = time.perf_counter()
        lp = solve_lp(masks, cost, n, m, t_end, threads)
        lp_s += time.perf_counter() - t1
        if lp is None:
            break
        rounds += 1
        # the LP's columns re-bounded on a fine grid (each cost stays a bound): a better LP, stronger duals
        raised = False
        for j in np.flatnonzero(lp.x > 1e-9):
            mk = int(masks[j])
            if mk in refined or time.perf_counter() > t_end:
                continue
            c = subset_bound(rel, [d for i, d in enumerate(dels) if (mk >> i) & 1], unload, b0, t_end, QUICK_CELLS)
            if c is None:
                break
            refined[mk] = max(c, float(cost[j]))
            if refined[mk] > cost[j] + 1e-9:
                cost[j] = min(refined[mk], BIG)
                raised = True
        if raised:
            continue
        d = duals(rel, dels, unload, lp.pi, lp.mu, -1e-7)
        walk = lp.value + m * min(0.0, walk_bound(rel, dels, unload, b0, d))
        if walk > lag:
            lag, lag_from = walk, "Lagrangian, walk relaxation"
        pr = subset_bounds(rel, dels, unload, b0, t_end, dual=d, max_found=MAX_FOUND, known=known(),
                           beam=None if exact_next else BEAM)
        # the beam found (almost) nothing, proving nothing: an exact round next
        exact_next = not pr.complete and len(pr.masks) < FEW
        if pr.complete:
            rc = pr.cost - np.array([lp.pi[[i for i in range(n) if (int(mk) >> i) & 1]].sum() for mk in pr.masks])
            rho = float((rc - lp.mu).min()) if len(pr.masks) else 0.0
            if lp.value + m * min(0.0, rho) > lag:
                lag, lag_from = lp.value + m * min(0.0, rho), "Lagrangian, complete pricing round"
            if not len(pr.masks):
                converged = True
                break
        masks, cost = _merge(masks, cost, pr.masks, pr.cost)
    info.update(cg_rounds=rounds, cg_converged=converged, cg_columns=len(masks), lp_s=lp_s)
    out.masks, out.cost, out.lp = masks, cost, lp
    if converged:
        out.bound = lp.value
        if math.isfinite(ub):  # every column that a plan of cost ≤ ub may use
            fin = subset_bounds(rel, dels, unload, b0, max(t_end, t_fix or t_end), known=known(),
                                dual=duals(rel, dels, unload, lp.pi, lp.mu, ub - lp.value + 1e-6))
            info["fixed_columns"] = len(fin.masks)
            if fin.complete:
                out.masks, out.cost = _merge(fin.masks, fin.cost, *extra)
                out.fixed = True
        info["bound_from"] = "LP, column generation converged"
    elif math.isfinite(lag):
        out.bound = lag
        info["bound_from"] = lag_from
    return out
