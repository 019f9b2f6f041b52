"""`plan_pool_milp`: assignment and routing of a delivery pool by set partitioning over routes.

1. A heuristic plan for a share of the time: the hybrid genetic search (`heuristics.hgs.hgs_orders`, the
   default) or the OR-Tools order layer (`heuristics.ortools_orders`, option ``heuristic=ortools``); its
   label-DP cost is the upper bound `ub` (driving + charging hours).
2. Columns are delivery subsets, each with a lower bound on its best route (`relaxed`: labelling with a
   relaxed charging model); the LP by column generation with exact pricing (`pricing.generate`), then
   reduced-cost fixing with `ub`: every column a plan better than the heuristic's may use.
3. The integer master over those columns (`master.IntegerMaster`, Pyomo + HiGHS): with the relaxed
   costs, the columns of each optimum re-bounded on a finer grid until the optimum uses only such
   columns — a lower bound (`_integer_bound`) —, then with lazy costing: the columns of each optimum
   get their real cost (best order by the label DP, `orders`) until one uses only costed columns
   (`_lazy_plan`).
4. Nothing proven in time: the time left goes to the hybrid genetic search (`heuristics.hgs.HGS`):
   the start's own search goes on with its population (`HGS.resume`), offered the best routes so far.
5. The best routes by the label DP charged exactly (`charging.charge_routes`: the sequential MILP, else
   the DP's plan), the heuristic's too when they differ; the better plan is kept, so the plan is never
   worse than the heuristic's.

The fleet row is capped by the most routes a plan better than `ub` can have (`_routes_at_most`). The
bound is claimed only when it is valid (`bound_is_valid`: energies nominal (α = 1), pool vehicles start
full, no pooled delivery at a charger, no truck of the instance's own): the LP's when the column
generation ends, else the best of the fallbacks of `pricing.generate` (`info["bound_from"]` names it);
else the plan has no bound and is `feasible`. `optimal` means the bound is within `mip_gap` of the plan's
objective; `infeasible`, that a delivery has no route even in the relaxation.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ....errors import SolverError
from ....plan import Plan
from ...core.deadline import Deadline
from ...heuristics.hgs import HGS, HGSParams, hgs_orders
from ...heuristics.orders import charging_reserve_s, ortools_orders
from ...heuristics.problem import Problem
from ...heuristics.route_cost import INF
from ...heuristics.vehicles import fleet_value
from ..types import Settings, check_options
from .charging import Charged, Solve, charge_routes
from .master import IntegerMaster
from .orders import best_order
from .pricing import generate
from .relaxed import Relaxation, subset_bound

HEURISTIC_SHARE = 0.25  # of the time limit for the heuristic plan (the order layer)
COLUMN_SHARE = 0.6  # of the time left for the column generation (up to PROOF_SIZE deliveries; COLUMN_SHARE_LARGE
COLUMN_SHARE_LARGE = 0.25  # beyond: a proof is less likely there, and the search gets what is left when none comes)
PROOF_SIZE = 20  # deliveries up to which exact pricing rounds take seconds, so a proof is likely within a minute
FIX_SHARE = 0.5  # of the time left after the column share that the reduced-cost fixing may still take
BOUND_SHARE = 0.5  # of the time left then for the integer bound (the rest: the lazy costing of the plan)
# battery grid of the relaxation: its work per state grows with grid × (chargers² + chargers + 1), so the
# grid is this work over that count, within GRID_RANGE (a larger budget up to SMALL deliveries)
GRID_WORK, GRID_WORK_SMALL, SMALL, GRID_RANGE = 4200, 12800, 12, (50, 800)
MAX_KEPT = 60_000  # columns of the integer master (beyond: the least reduced costs, no integer bound)
BIG = 1e4  # cost of a column whose subset has no feasible order (hours)
OPTIONS = {"tol_frac", "respect_mask", "max_exact", "formulation", "heuristic_share", "heuristic"}
HEURISTICS = {"hgs": hgs_orders, "ortools": ortools_orders}  # the start plan's order layer, by option value


def _check(mode, time_limit, max_chargers_per_leg, extra) -> None:
    """Options checked as `plan_milp` checks them (SolverError)."""
    check_options(mode, time_limit, max_chargers_per_leg, extra, OPTIONS)
    share = extra.get("heuristic_share", HEURISTIC_SHARE)
    if not 0.0 < float(share) < 1.0:
        raise SolverError(f"must be in (0, 1) (got {share})", "heuristic_share", "milp")
    h = extra.get("heuristic", "hgs")
    if h not in HEURISTICS:
        raise SolverError(f"must be one of {', '.join(sorted(HEURISTICS))} (got {h!r})", "heuristic", "milp")


def _grid(n: int, chargers: int) -> int:
    """The relaxation's battery grid for `n` deliveries and that many chargers (see GRID_WORK)."""
    work = GRID_WORK_SMALL if n <= SMALL else GRID_WORK
    return int(min(GRID_RANGE[1], max(GRID_RANGE[0], work // (chargers * chargers + chargers + 1))))


def _dp_total(prob: Problem, routes: list[list[int]]) -> float:
    """The label DP's driving + charging hours of the routes (exact units: the K asked for)."""
    return sum(u.cost(r) for u, r in zip(prob.exact_units, routes) if r)


def bound_is_valid(prob: Problem) -> str:
    """Why the relaxation is not a valid bound for this pool ("" when it is)."""
    inst = prob.inst
    v = prob.units[prob.pool_units[0]].veh
    if inst.trucks:
        return "the instance also has trucks with their own deliveries"
    if abs(float(inst.decision.alpha) - 1.0) > 1e-12:
        return f"energies are α-scaled (α = {inst.decision.alpha:g})"
    if v.initial_kwh < v.battery_kwh - 1e-9:
        return "pool vehicles do not start full"
    chargers = set(int(c) for c in prob.fleet.charger_nodes)
    if any(d in chargers for d in prob.pool):
        return "a pooled delivery is at a charger"
    return ""


def _routes_at_most(rel: Relaxation, dels: list[int], ub: float, m: int) -> int:
    """The most routes a plan of cost ≤ `ub` can have: every route drives at least the shortest way out to a
    delivery and the shortest way back, so k such routes cost at least k times that (`m` when nothing is
    known). Bounding the fleet row by it is valid for every plan the master looks for (better than `ub`)."""
    least = float(rel.times([rel.start], dels).min() + rel.times(dels, [rel.end]).min())
    if not (math.isfinite(ub) and least > 1e-9):
        return m
    return max(1, min(m, int(math.floor(ub / least + 1e-9))))


def _subset(dels: list[int], mask: int) -> list[int]:
    """The deliveries of a column (bit i: dels[i])."""
    return [d for i, d in enumerate(dels) if (mask >> i) & 1]


def _integer_bound(im: IntegerMaster, km: np.ndarray, kc: np.ndarray, rel: Relaxation, prob: Problem,
                   t_end: float, warm: bool) -> tuple[float | None, int]:
    """The integer master on the relaxed costs, each column of its optimum re-bounded on a finer grid
    (`subset_bound`) until the optimum uses only such columns: (the best bound found, columns re-bounded).
    Every cost stays a lower bound, so every optimum (and HiGHS's dual bound) on the way is a bound."""
    v = prob.units[prob.pool_units[0]].veh
    refined: set[int] = set()
    bound = None
    while time.perf_counter() < t_end:
        res = im.solve(t_end - time.perf_counter(), warm=warm)
        if res.bound is not None and res.status in ("optimal", "feasible"):
            bound = res.bound if bound is None else max(bound, res.bound)
        if res.status != "optimal":
            break
        todo = [j for j in im.chosen() if j not in refined]
        if not todo:
            break
        for j in todo:
            c = subset_bound(rel, _subset(prob.pool, int(km[j])), prob.fleet.unload, v.initial_kwh, t_end)
            if c is None:
                return bound, len(refined)
            refined.add(j)
            if c > kc[j]:
                kc[j] = c
                im.set_cost(j, c if c < INF else BIG)
    return bound, len(refined)


def _lazy_plan(im: IntegerMaster, km: np.ndarray, prob: Problem, costed: dict, ub: float, t_end: float,
               warm: bool) -> tuple[list[int] | None, int]:
    """Lazy costing: solve, give the optimum's columns their real cost (`best_order`, into `costed`), until
    an optimum uses only costed columns. Returns the best all-costed solution below `ub` (None if none) and
    the rounds."""
    k = prob.pool_units[0]
    best, best_total, rounds = None, ub, 0
    while time.perf_counter() < t_end:
        res = im.solve(t_end - time.perf_counter(), warm=warm or best is not None)
        if res.status not in ("optimal", "feasible"):
            break
        rounds += 1
        X = im.chosen()
        new = [j for j in X if j not in costed]
        for j in new:
            o = best_order(prob, k, _subset(prob.pool, int(km[j])), t_end)
            costed[j] = (o.cost, o.seq)
            im.set_cost(j, o.cost if o.cost < INF else BIG)
        if all(j in costed and costed[j][0] < INF for j in X):
            total = sum(costed[j][0] for j in X)
            if total < best_total - 1e-9:
                best, best_total = X, total
                im.start_from(X)
        if not new:  # the optimum's columns all have their real cost: nothing better among those kept
            break
    return best, rounds


def plan_pool_milp(inst: Any, *, mode: str | None = None, time_limit: float = 60.0, mip_gap: float = 1e-4,
                   threads: int = 1, seed: int = 0, verbose: bool = False, port_capacity: bool = True,
                   discrete: bool = False, max_chargers_per_leg: int = 2, solve: Solve, **extra: Any) -> Plan:
    """The pool of `inst` planned by set partitioning over routes (see the module docstring); `solve` is
    the sequential MILP (`milp.driver.solve_milp`) that charges the routes found."""
    _check(mode, time_limit, max_chargers_per_leg, extra)
    try:  # loaded before the clock starts, as `plan_milp` does
        import highspy  # noqa: F401
        import pyomo.environ  # noqa: F401
    except ImportError as exc:  # pragma: no cover - dependency problem
        raise SolverError(f"needs pyomo and highspy: {exc}", "dependencies", "milp") from None
    share = float(extra.pop("heuristic_share", HEURISTIC_SHARE))
    orders = HEURISTICS[extra.pop("heuristic", "hgs")]
    t0 = time.perf_counter()
    tl = float(time_limit)
    deadline = t0 + tl
    settings = Settings(K=int(max_chargers_per_leg), discrete=bool(discrete), port_capacity=bool(port_capacity),
                        time_limit=tl, mip_gap=float(mip_gap), threads=int(threads), seed=int(seed),
                        verbose=bool(verbose), **extra)
    info: dict[str, Any] = {}

    def done(status: str, reason: str = "", charged: Charged | None = None, bound: float | None = None) -> Plan:
        p = Plan(method="milp", status=status, reason=reason, instance=inst.name,
                 routes=tuple(charged.routes) if charged is not None and charged.routes else (),
                 runtime_s=time.perf_counter() - t0, info=tuple(sorted(info.items())))
        if p.routes and status in ("optimal", "feasible"):
            obj = p.predicted_totals()["total_time_h"]
            if bound is not None:
                bound = min(bound, obj)
            gap = None if bound is None else max(0.0, (obj - bound) / max(1e-9, abs(obj)))
            p = dataclasses.replace(p, objective=obj, bound=bound, gap=gap)
        return p

    found = orders(inst, time_limit=share * tl, seed=int(seed), mode=mode,
                   max_chargers_per_leg=int(max_chargers_per_leg), verbose=bool(verbose))
    prob = found.prob
    heur = found.routes if found.ok else None
    info.update({f"heuristic_{k}": v for k, v in found.info.items() if isinstance(v, (int, float, str))})
    why_invalid = bound_is_valid(prob)
    if inst.trucks:  # trucks with their own deliveries: the heuristic's plan, nothing proven
        if heur is None:
            return done(found.status, found.reason)
        ch = charge_routes(prob, heur, settings, deadline - time.perf_counter(), solve)
        info["charging"] = ch.how
        return done("feasible" if ch.routes else "time_limit", f"no bound: {why_invalid}" if ch.routes
                    else ch.reason, ch)
    ks = prob.pool_units
    unit = prob.exact_units[ks[0]]
    v = unit.veh
    dels = prob.pool
    n = len(dels)
    pos = {d: i for i, d in enumerate(dels)}
    ub = _dp_total(prob, heur) if heur is not None else INF
    info["heuristic_dp_h"] = ub

    # ---- columns by column generation (exact pricing), the LP bound, reduced-cost fixing
    one_charge = charging_reserve_s(prob, heur or [dels], tl)
    reserve = 2.0 * one_charge  # the plan found and the heuristic's may both be charged
    share_cols = COLUMN_SHARE if n <= PROOF_SIZE else COLUMN_SHARE_LARGE
    t_cols = time.perf_counter() + share_cols * max(0.0, deadline - reserve - time.perf_counter())
    heur_cols: list[tuple[int, list[int]]] = [(sum(1 << pos[d] for d in r), r) for r in heur or [] if r]
    extra_cols = (np.array([mk for mk, _ in heur_cols], dtype=np.int64),
                  np.array([unit.cost(r) for _, r in heur_cols], dtype=float))
    rel = Relaxation(prob.fleet, v.battery_kwh, v.min_energy_kwh, v.start, v.end, v.max_duration_h,
                     int(max_chargers_per_leg), grid=_grid(n, len(inst.chargers)))
    m_bound = _routes_at_most(rel, dels, ub, int(fleet_value(inst, "max_trucks") or n))
    m_primal = min(m_bound, len(ks))
    info["fleet_row"] = m_bound
    t_gen = time.perf_counter()
    info["heuristic_s"] = t_gen - t0
    t_fix = t_cols + FIX_SHARE * max(0.0, deadline - reserve - t_cols)
    gen = generate(rel, dels, prob.fleet.unload, v.initial_kwh, m_bound, ub, extra_cols, t_cols, int(threads), t_fix)
    info.update(gen.info, columns=len(gen.masks), grid=rel.G, columns_s=time.perf_counter() - t_gen)
    if gen.missing and not why_invalid:  # no route serves them, even relaxed: a proof
        return done("infeasible", prob.unservable_reason(gen.missing))
    valid = not why_invalid and gen.bound is not None
    bound = gen.bound if valid else None
    if gen.lp is not None:
        info["lp_h"] = gen.lp.value
    masks, lb = gen.masks, gen.cost
    keep = np.arange(len(masks))
    if len(keep) > MAX_KEPT:  # the least relaxed cost per delivery served first
        keep = np.argsort(lb / np.maximum(1, np.bitwise_count(masks)))[:MAX_KEPT]
        hm = np.isin(masks, extra_cols[0])
        keep = np.union1d(keep, np.flatnonzero(hm))
    int_bound_ok = valid and gen.fixed and len(keep) == len(masks)
    info["kept"] = len(keep)

    # ---- the integer master: the bound with relaxed costs, then lazy costing
    best_cols, costed = None, {}
    if len(keep) and time.perf_counter() < deadline - reserve:
        t_master = time.perf_counter()
        km, kc = masks[keep], lb[keep].copy()
        im = IntegerMaster(km, kc, n, m_bound, settings)
        col_of = {int(mk): j for j, mk in enumerate(km)}
        start = [col_of[mk] for mk, _ in heur_cols if mk in col_of]
        if start:
            im.start_from(start)
        if int_bound_ok:
            t_bound = time.perf_counter() + BOUND_SHARE * max(0.0, deadline - reserve - time.perf_counter())
            ib, n_ref = _integer_bound(im, km, kc, rel, prob, t_bound, bool(start))
            info["refined"] = n_ref
            if ib is not None:
                bound = max(bound if bound is not None else -INF, ib)
        for mk, r in heur_cols:  # the heuristic's columns at their real cost (their best order)
            if mk in col_of:
                o = best_order(prob, ks[0], list(r), deadline - reserve)
                costed[col_of[mk]] = (o.cost, o.seq) if o.cost < unit.cost(r) else (unit.cost(r), tuple(r))
                im.set_cost(col_of[mk], costed[col_of[mk]][0])
        im.set_fleet(m_primal)
        best_cols, rounds = _lazy_plan(im, km, prob, costed, ub, deadline - reserve, bool(start))
        info.update(lazy_rounds=rounds, costed=len(costed), master_s=time.perf_counter() - t_master)
    # ---- the routes, charged exactly (the heuristic's too, when they differ)
    cands = []
    if best_cols is not None:
        routes = [[] for _ in prob.units]
        for k, j in zip(ks, best_cols):
            routes[k] = list(costed[j][1])
        cands.append(routes)
    if heur is not None:
        cands.append(heur)
    if cands and not (valid and gen.fixed) and deadline - reserve - time.perf_counter() > 0.5:
        # nothing proven: the time left goes to the heuristic's search (on from where it stopped,
        # when it is the hgs), offered the best routes so far
        start_routes = [list(r) for r in cands[0]]
        go_on = Deadline(0.0, end=deadline - reserve)
        if isinstance(found.search, HGS):
            more = found.search.resume(go_on, start_routes if cands[0] is not heur else None).routes
        else:
            more = HGS(prob, HGSParams(), int(seed)).solve(go_on, start_routes).routes
        if more is not None and _dp_total(prob, more) < _dp_total(prob, start_routes) - 1e-9:
            cands.insert(0, more)
            info["search_more_h"] = _dp_total(prob, more)
    if not cands:
        return done("time_limit", found.reason or "no plan within the time limit")
    cands = [min(cands, key=lambda r: _dp_total(prob, r))]  # the best by the label DP, and the heuristic's
    if heur is not None and cands[0] is not heur:
        cands.append(heur)
    best: Charged | None = None
    for i, routes in enumerate(cands):
        left = deadline - time.perf_counter()
        if i and left < max(0.5, one_charge):
            break
        ch = charge_routes(prob, routes, settings, left / (len(cands) - i), solve)
        if ch.routes is not None and (best is None or ch.total < best.total - 1e-9):
            best = ch
            info["routes_from"] = "heuristic" if routes is heur else "set partitioning or search"
    if best is None:
        return done("time_limit", "no charging plan for the routes found within the time limit")
    info["charging"] = best.how
    service = sum(prob.fleet.unload[d] for d in dels)
    full_bound = bound + service if bound is not None and valid else None
    reason = "" if valid else f"no bound: {why_invalid or 'column generation did not prove its LP optimal in time'}"
    p = done("feasible", reason, best, full_bound)
    if p.gap is not None and p.gap <= float(mip_gap) + 1e-12:
        p = dataclasses.replace(p, status="optimal")
    return p
