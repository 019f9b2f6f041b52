"""The MILP driver: plan every truck alone, make the fleet's port use feasible, build the plan."""
from __future__ import annotations

import time
from typing import Any

from ...errors import SolverError
from ...plan import Plan, TruckRoute
from ..core.deadline import Deadline
from ..core.result import SolveResult
from .actions import route_actions
from .budget import (
    DECOUPLED_MIN_SHARE,
    DECOUPLED_SHARE,
    FINISH_PER_TRUCK_S,
    FINISH_RESERVE_S,
    HINT_MAX_S,
    HINT_SHARE,
    INCUMBENT_SHARE,
    MIN_SOLVE_S,
    NO_INCUMBENT_WEIGHT,
    PORT_PER_TRUCK_S,
    TOUR_K_MAX_S,
    TOUR_K_SHARE,
)
from .context import Ctx
from .hints import order_hints
from .incumbent import Incumbent, Incumbents
from .late import replan_late, replay_in_time
from .portfolio import diagnose, solve_truck
from .ports import PortCoupling, station_conflicts
from .specs import flexible_spec, n_deliveries, sequential_spec, tour_k_min
from .types import FULL_DFJ, Settings, TruckSolution, TruckSpec, check_options


def solve_milp(inst: Any, settings: Settings, mode: str | None = None, method: str = "milp",
               specs: list[TruckSpec] | None = None) -> Plan:
    """Solve the fleet (each truck sequential or flexible per `mode` or its own order) into a Plan.

    Every truck first gets an incumbent (`incumbent`: the label DP's charging of a heuristic
    order), then the MILP alone for the trucks whose incumbent is not proven (their bounds add
    up to a valid fleet bound), each given a share of the time left; then the port loop makes
    the stations' use feasible; then the routes become actions, made strictly safe, and are
    replayed nominally into the plan's steps. A truck with neither a MILP route nor an
    incumbent is left out with its reason (status `partial`). The whole solve, model building
    included, ends within the time limit (plus a fraction of a second).
    """
    t_start = time.perf_counter()
    budget = Deadline(settings.time_limit)
    ctx = Ctx(inst, settings)
    base_info = (("alpha", ctx.alpha), ("discrete", settings.discrete), ("port_capacity", settings.port_capacity),
                 ("max_chargers_per_leg", settings.K))
    unplanned: dict[int, str] = {}

    def done(status: str, reason: str = "", obj=None, bound=None, routes=(), info=()) -> Plan:
        gap = None
        if obj is not None and bound is not None:
            gap = max(0.0, (obj - bound) / max(1e-9, abs(obj)))
        left_out = tuple((inst.trucks[i].id, why) for i, why in sorted(unplanned.items()))
        return Plan(method=method, status=status, objective=obj, bound=bound, gap=gap,
                    runtime_s=time.perf_counter() - t_start, reason=reason, routes=tuple(routes),
                    instance=inst.name, info=tuple(sorted(dict(base_info + tuple(info)).items())),
                    unplanned=left_out)

    if specs is None:
        specs = []
        for i, truck in enumerate(inst.trucks):
            build = flexible_spec if (mode or truck.order) == "flexible" else sequential_spec
            spec, why = build(ctx, i)
            if spec is None:
                unplanned[i] = why
            else:
                specs.append(spec)
    if not specs:
        return done("infeasible", _left_out_reason(inst, unplanned))
    work = budget.before(FINISH_RESERVE_S + FINISH_PER_TRUCK_S * len(specs))
    hints: dict[int, list] = {}
    # an OR-Tools visiting order as MIP start for large flexible trucks that must charge
    k_cap = min(TOUR_K_MAX_S, TOUR_K_SHARE * settings.time_limit)
    if any(s.flexible and not s.empty and n_deliveries(s) > FULL_DFJ and tour_k_min(s, k_cap) > 0 for s in specs):
        hints = order_hints(ctx, specs, min(HINT_MAX_S, HINT_SHARE * settings.time_limit, work.left()))
    incs = _incumbents(ctx, specs, mode, settings, work, hints)
    for i, inc in incs.items():  # the better of the hint's order and the truck's own, charged by the DP
        hints[i] = inc.sol.arcs()
    sols: dict[int, TruckSolution] = {}
    comp_res: dict[int, SolveResult] = {}
    n_solves = 0
    todo = []
    for spec in specs:
        inc = incs.get(spec.index)
        if spec.empty:  # nothing to do: finishes where it starts
            sols[spec.index] = TruckSolution(spec.index, (), (), spec.t0, None)
            comp_res[spec.index] = SolveResult("optimal", spec.t0, spec.t0, 0.0)
        elif inc is not None and inc.proven(settings.mip_gap):  # the incumbent meets its bound
            sols[spec.index] = inc.sol
            comp_res[spec.index] = SolveResult("optimal", inc.finish, inc.lower, 0.0, "incumbent")
        else:
            todo.append(spec)
    # trucks without a plan first, then those with most to gain
    todo.sort(key=lambda s: (s.index in incs, -_room(incs.get(s.index))))
    weights = [1.0 if s.index in incs else NO_INCUMBENT_WEIGHT for s in todo]
    # the trucks alone, then the ports with what is left ("decoupled first, ports as time allows")
    alone = work
    if settings.port_capacity and len(specs) > 1:  # the port loop's re-plans need time per truck
        need = PORT_PER_TRUCK_S * len(specs) / max(1e-9, work.left())
        alone = work.share(min(DECOUPLED_SHARE, max(DECOUPLED_MIN_SHARE, 1.0 - need)))
    for k, spec in enumerate(todo):
        inc = incs.get(spec.index)
        r = seconds = None
        if alone.left() >= MIN_SOLVE_S:
            seconds = alone.left() * weights[k] / sum(weights[k:])
            model, r = solve_truck(ctx, spec, settings, seconds, hints)
            n_solves += 1
        if r is not None and r.has_solution and (inc is None or r.objective <= inc.finish + 1e-9):
            sols[spec.index] = model.extract()[0]
            comp_res[spec.index] = _with_bound(r, r.objective, r.bound, inc and inc.lower, mip_gap=settings.mip_gap)
        elif inc is not None:
            sols[spec.index] = inc.sol
            comp_res[spec.index] = _with_bound(SolveResult("feasible", inc.finish, None, 0.0, "incumbent"), inc.finish,
                                               r.bound if r is not None else None, inc.lower, mip_gap=settings.mip_gap)
        elif r is not None and r.status == "infeasible":
            unplanned[spec.index] = diagnose(ctx, spec, settings, min(seconds, alone.left()))
        else:
            unplanned[spec.index] = f"truck {inst.trucks[spec.index].id}: no plan found within the time limit"
    # time left by the trucks that proved fast goes to those that did not, most room first; when no
    # station is over capacity the port loop needs no time, so this pass may use it all (keeping the
    # fleet queue-free)
    quiet = not (settings.port_capacity and station_conflicts(ctx, sols))
    second = work if quiet else alone
    again = sorted((s for s in todo if s.index in sols and comp_res[s.index].status != "optimal"),
                   key=lambda s: -(comp_res[s.index].objective - (comp_res[s.index].bound or 0.0)))
    for k, spec in enumerate(again):
        if second.left() < MIN_SOLVE_S:
            break
        old = comp_res[spec.index]
        model, r = solve_truck(ctx, spec, settings, second.left() / (len(again) - k),
                               {**hints, spec.index: sols[spec.index].arcs()})
        n_solves += 1
        new = model.extract()[0] if r.has_solution and r.objective < old.objective - 1e-9 else None
        if new is not None and quiet and settings.port_capacity and station_conflicts(ctx, {**sols, spec.index: new}):
            new = None  # it would need the port loop, which has no time left
        if new is not None:
            sols[spec.index] = new
            comp_res[spec.index] = _with_bound(r, r.objective, r.bound, old.bound, mip_gap=settings.mip_gap)
        else:
            comp_res[spec.index] = _with_bound(old, old.objective, r.bound, old.bound, mip_gap=settings.mip_gap)
    planned = [s for s in specs if s.index in sols]
    if not planned:
        proofs = all("within the time limit" not in w for w in unplanned.values())
        return done("infeasible" if proofs else "time_limit", _left_out_reason(inst, unplanned))
    by_index = {s.index: s for s in planned}
    dbs = [comp_res[s.index].bound for s in planned]
    decoupled_bound = sum(dbs) if all(b is not None for b in dbs) else None  # valid for the planned trucks
    ports = PortCoupling(ctx, settings, by_index, sols, comp_res, mode, work.end)
    if settings.port_capacity and len(planned) > 1:
        why = ports.run()
        if why:
            return done("infeasible", why)
    reason = "; ".join(x for x in (ports.reason, _left_out_reason(inst, unplanned)) if x)
    # ---- totals: the plan's objective, the better of the two valid bounds, the status earned
    obj = sum(sols[s.index].finish for s in planned)
    bounds = [r.bound for r in comp_res.values()]
    bound = sum(bounds) if all(b is not None for b in bounds) else None
    if bound is not None or decoupled_bound is not None:
        bound = min(obj, max(b for b in (bound, decoupled_bound) if b is not None))
    exact_all = all(r.status == "optimal" for r in comp_res.values()) and not ports.repaired and not reason
    gap_ok = bound is not None and obj - bound <= settings.mip_gap * max(1e-9, abs(obj)) + 1e-9
    status = "optimal" if (exact_all or gap_ok) and not reason else "feasible"
    # ---- plan: actions, made strictly safe, replayed nominally
    planned = [by_index[s.index] for s in planned]
    acts_by: dict[int, list] = {}
    dropped = False
    for spec in planned:
        acts, why = route_actions(ctx, spec, sols[spec.index], settings.discrete)
        if why:
            unplanned[spec.index] = f"truck {inst.trucks[spec.index].id}: {why}"
            dropped = True
            continue
        acts_by[spec.index] = acts
    planned = [s for s in planned if s.index in acts_by]
    finish = budget.before(FINISH_RESERVE_S)
    # late trucks offered back with their own plans, then re-planned around the others' replayed
    # port use (half the time left each, when the DP can re-plan them)
    steps, late = replay_in_time(ctx, planned, acts_by, finish.share(0.5) if ports.dp is not None else finish)
    if late and ports.dp is not None:
        steps = replan_late(ctx, planned, late, acts_by, steps, sols, ports.dp, settings.discrete, finish)
    if late:  # queues the port loop had no time to remove push these trucks past their limits
        unplanned.update(late)
        dropped = True
        planned = [s for s in planned if s.index not in late]
    if unplanned:
        if not planned:
            return done("infeasible", _left_out_reason(inst, unplanned))
        obj = sum(sols[s.index].finish for s in planned)
        if dropped:
            bound = None  # the bound above counted trucks that are now left out
        status = "partial"
        reason = "; ".join(x for x in (ports.reason, _left_out_reason(inst, unplanned)) if x)
    routes = [TruckRoute(inst.trucks[s.index].id, tuple(steps[s.index])) for s in planned]
    if settings.port_capacity and station_conflicts(ctx, {s.index: sols[s.index] for s in planned}):
        # the model's times leave out the queues the replay predicts: the objective must not
        obj = max(obj, sum(max(r.finish_h, s.t0) for r, s in zip(routes, planned)))
    pwl_err = max((ctx.pwl(g, t.battery_kwh, t.min_energy_kwh).error_kwh
                   for t in inst.trucks for g in range(len(ctx.group_curves))), default=0.0)
    n_inc = sum(1 for s in planned if getattr(comp_res.get(s.index), "termination", "") == "incumbent")
    info = (("solves", n_solves + ports.n_solves), ("port_rounds", ports.rounds), ("port_pairs", ports.n_pairs),
            ("port_repairs", ports.n_repairs), ("port_improved", ports.n_improved), ("pwl_error_kwh", pwl_err),
            ("incumbent_routes", n_inc), ("unplanned", len(unplanned)))
    return done(status, reason, obj, bound, routes, info)


def _with_bound(r: SolveResult, objective: float, *bounds: float | None, mip_gap: float) -> SolveResult:
    """`r` with the best of the valid `bounds` (never above `objective`), optimal when it proves the gap."""
    known = [b for b in bounds if b is not None]
    out = r.with_(objective=objective, bound=min(objective, max(known)) if known else None)
    return out.with_(status="optimal") if out.proven(mip_gap) else out


def _room(inc: Incumbent | None) -> float:
    """How much a truck's incumbent may improve (inf when its bound is unknown)."""
    if inc is None or inc.lower is None:
        return float("inf")
    return inc.finish - inc.lower


def _incumbents(ctx: Ctx, specs: list[TruckSpec], mode: str | None, settings: Settings, work: Deadline,
                hints: dict[int, list]) -> dict[int, Incumbent]:
    """Every truck's incumbent (flexible orders improved on the exact cost only within INCUMBENT_SHARE
    of the time); none with discrete charge durations."""
    out: dict[int, Incumbent] = {}
    if settings.discrete:  # the DP charges continuous amounts, not the action set's durations
        return out
    share = work.share(INCUMBENT_SHARE)
    builder = Incumbents(ctx, mode, settings.seed)
    todo = [s for s in specs if not s.empty]
    for k, spec in enumerate(todo):  # even past the deadline: a plan must come back
        hint = _hint_order(spec, hints.get(spec.index))
        inc = builder.of(spec, share.share(1.0 / (len(todo) - k)), hint)
        if inc is not None:
            out[spec.index] = inc
    return out


def _hint_order(spec: TruckSpec, arcs: list | None) -> list[int] | None:
    """The delivery order (nodes) of MIP-start arcs, or None."""
    if not arcs:
        return None
    nxt = dict(arcs)
    p, order, seen = 0, [], set()
    while p in nxt and p not in seen:
        seen.add(p)
        p = nxt[p]
        if spec.stops[p].kind == "delivery":
            order.append(spec.stops[p].node)
    return order if len(order) == n_deliveries(spec) else None


def _left_out_reason(inst: Any, unplanned: dict[int, str]) -> str:
    """One sentence naming the trucks left out of the plan and why (the first few)."""
    if not unplanned:
        return ""
    items = sorted(unplanned.items())
    more = f" (and {len(items) - 5} more)" if len(items) > 5 else ""
    return (f"{len(items)} of {len(inst.trucks)} truck(s) not planned: "
            + "; ".join(why for _, why in items[:5]) + more)


OPTIONS = {"tol_frac", "respect_mask", "max_exact", "formulation"}  # the extra options of the per-truck MILP


def plan_milp(inst: Any, *, mode: str | None = None, time_limit: float = 60.0, mip_gap: float = 1e-4,
              threads: int = 1, seed: int = 0, verbose: bool = False, port_capacity: bool = True,
              discrete: bool = False, max_chargers_per_leg: int = 2, **extra: Any) -> Plan:
    """The routing–charging MILP (Pyomo + HiGHS) of the whole fleet, as a `Plan`; options are checked
    first (a bad one raises SolverError), infeasibility is a status, never an exception. An instance
    with a delivery pool is planned by set partitioning over routes (`milp.pool.plan_pool_milp`)."""
    if inst.deliveries_pool:
        from .pool import plan_pool_milp

        return plan_pool_milp(inst, mode=mode, time_limit=time_limit, mip_gap=mip_gap, threads=threads, seed=seed,
                              verbose=verbose, port_capacity=port_capacity, discrete=discrete,
                              max_chargers_per_leg=max_chargers_per_leg, solve=solve_milp, **extra)
    check_options(mode, time_limit, max_chargers_per_leg, extra, OPTIONS)
    if extra.get("formulation", "auto") not in ("auto", "agg", "disagg", "segments"):
        raise SolverError(f"must be auto, agg, disagg or segments (got {extra['formulation']!r})",
                          "formulation", "milp")
    t_entry = time.perf_counter()
    try:
        import pyomo.environ  # noqa: F401
        from pyomo.contrib.appsi.solvers import Highs
    except ImportError as exc:  # pragma: no cover - dependency problem
        raise SolverError(f"needs pyomo and highspy: {exc}", "dependencies", "milp") from None
    if not Highs().available():  # pragma: no cover
        raise SolverError("HiGHS is not available to pyomo (pip install highspy)", "dependencies", "milp")
    left = max(0.05, float(time_limit) - (time.perf_counter() - t_entry))  # the first import is part of the time
    settings = Settings(K=int(max_chargers_per_leg), discrete=bool(discrete), port_capacity=bool(port_capacity),
                        time_limit=left, mip_gap=float(mip_gap), threads=int(threads), seed=int(seed),
                        verbose=bool(verbose), **extra)
    return solve_milp(inst, settings, mode=mode, method="milp")
