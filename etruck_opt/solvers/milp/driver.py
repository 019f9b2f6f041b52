"""The MILP driver: plan every truck alone, make the fleet's port use feasible, build the plan."""
from __future__ import annotations

import time
from typing import Any

from ...errors import InstanceError, SolverError
from ...plan import Plan, TruckRoute
from ..core.result import SolveResult
from .actions import drop_idle_visit, fleet_replay, make_safe, plan_actions
from .budget import HINT_MAX_S, HINT_SHARE
from .context import Ctx
from .hints import order_hints
from .portfolio import diagnose, solve_truck
from .ports import PortCoupling
from .specs import flexible_spec, n_deliveries, sequential_spec, tour_k_min
from .types import FULL_DFJ, Settings, TruckSolution, TruckSpec


def solve_milp(inst: Any, settings: Settings, mode: str | None = None, method: str = "milp",
               specs: list[TruckSpec] | None = None) -> Plan:
    """Solve the fleet (each truck sequential or flexible per `mode` or its own order) into a Plan.

    Every truck is solved alone (their bounds add up to a valid fleet bound), then the port loop
    makes the stations' use feasible, then the routes become actions, made strictly safe, and are
    replayed nominally into the plan's steps.
    """
    t_start = time.perf_counter()
    deadline = t_start + settings.time_limit
    ctx = Ctx(inst, settings)
    base_info = (("alpha", ctx.alpha), ("discrete", settings.discrete), ("port_capacity", settings.port_capacity),
                 ("max_chargers_per_leg", settings.K))

    def done(status: str, reason: str = "", obj=None, bound=None, routes=(), info=()) -> Plan:
        gap = None
        if obj is not None and bound is not None:
            gap = max(0.0, (obj - bound) / max(1e-9, abs(obj)))
        return Plan(method=method, status=status, objective=obj, bound=bound, gap=gap,
                    runtime_s=time.perf_counter() - t_start, reason=reason, routes=tuple(routes),
                    instance=inst.name, info=tuple(sorted(dict(base_info + tuple(info)).items())))

    if specs is None:
        specs = []
        for i, truck in enumerate(inst.trucks):
            build = flexible_spec if (mode or truck.order) == "flexible" else sequential_spec
            spec, why = build(ctx, i)
            if spec is None:
                return done("infeasible", why)
            specs.append(spec)
    by_index = {s.index: s for s in specs}
    hints = None
    # an OR-Tools visiting order as MIP start for large flexible trucks that must charge
    if any(s.flexible and not s.empty and n_deliveries(s) > FULL_DFJ and tour_k_min(s) > 0 for s in specs):
        hints = order_hints(ctx, specs, min(HINT_MAX_S, HINT_SHARE * settings.time_limit))
    sols: dict[int, TruckSolution] = {}
    comp_res: dict[int, SolveResult] = {}
    n_solves = 0
    for spec in specs:
        if spec.empty:  # nothing to do: finishes where it starts
            sols[spec.index] = TruckSolution(spec.index, (), (), spec.t0, None)
            comp_res[spec.index] = SolveResult("optimal", spec.t0, spec.t0, 0.0)
            continue
        model, r = solve_truck(ctx, spec, settings, deadline - time.perf_counter(), hints)
        n_solves += 1
        if r.status == "infeasible":
            return done("infeasible", diagnose(ctx, spec, settings, deadline - time.perf_counter()))
        if r.status == "time_limit":
            return done("time_limit", f"no plan for truck {inst.trucks[spec.index].id} within the time limit")
        sols[spec.index] = model.extract()[0]
        comp_res[spec.index] = r
    dbs = [r.bound for r in comp_res.values()]
    decoupled_bound = sum(dbs) if all(b is not None for b in dbs) else None  # valid for the fleet
    ports = PortCoupling(ctx, settings, by_index, sols, comp_res, mode, deadline)
    if settings.port_capacity and len(specs) > 1:
        why = ports.run()
        if why:
            return done("infeasible", why)
    reason = ports.reason
    # ---- totals: the plan's objective, the better of the two valid bounds, the status earned
    obj = sum(sols[s.index].finish for s in specs)
    bounds = [r.bound for r in comp_res.values()]
    bound = sum(bounds) if all(b is not None for b in bounds) else None
    if bound is not None or decoupled_bound is not None:
        bound = min(obj, max(b for b in (bound, decoupled_bound) if b is not None))
    exact_all = all(r.status == "optimal" for r in comp_res.values()) and not ports.repaired and not reason
    gap_ok = bound is not None and obj - bound <= settings.mip_gap * max(1e-9, abs(obj)) + 1e-9
    status = "optimal" if (exact_all or gap_ok) and not reason else "feasible"
    # ---- plan: actions, made strictly safe, replayed nominally
    specs = [by_index[s.index] for s in specs]
    acts_by: dict[int, list] = {}
    for spec in specs:
        if spec.empty:
            acts_by[spec.index] = []
            continue
        acts = plan_actions(ctx, spec, sols[spec.index])
        why = make_safe(ctx, spec, acts, settings.discrete)
        if why:
            return done("infeasible", f"truck {inst.trucks[spec.index].id}: {why}")
        while drop_idle_visit(ctx, spec, acts):
            pass
        acts_by[spec.index] = acts
    steps = fleet_replay(ctx, specs, acts_by)
    routes = [TruckRoute(inst.trucks[s.index].id, tuple(steps[s.index])) for s in specs]
    pwl_err = max((ctx.pwl(g, t.battery_kwh, t.min_energy_kwh).error_kwh
                   for t in inst.trucks for g in range(len(ctx.group_curves))), default=0.0)
    info = (("solves", n_solves + ports.n_solves), ("port_rounds", ports.rounds), ("port_pairs", ports.n_pairs),
            ("port_repairs", ports.n_repairs), ("port_improved", ports.n_improved), ("pwl_error_kwh", pwl_err))
    return done(status, reason, obj, bound, routes, info)


def plan_milp(inst: Any, *, mode: str | None = None, time_limit: float = 60.0, mip_gap: float = 1e-4,
              threads: int = 1, seed: int = 0, verbose: bool = False, port_capacity: bool = True,
              discrete: bool = False, max_chargers_per_leg: int = 2, **extra: Any) -> Plan:
    """The routing–charging MILP (Pyomo + HiGHS) of the whole fleet, as a `Plan`; options are checked
    first (a bad one raises SolverError), infeasibility is a status, never an exception. An instance
    with a delivery pool is refused (InstanceError): the MILP plans the trucks' own deliveries only."""
    if inst.deliveries_pool:
        raise InstanceError(inst.name, "deliveries_pool", f"{len(inst.deliveries_pool)} deliveries are in the "
                            "pool, which milp does not plan (it plans deliveries assigned to trucks); methods that "
                            "plan a pool: construct, nn2opt, nn2opt+, ortools")
    if max_chargers_per_leg not in (0, 1, 2):
        raise SolverError(f"must be 0, 1 or 2 (got {max_chargers_per_leg})", "max_chargers_per_leg", "milp")
    if mode not in (None, "sequential", "flexible"):
        raise SolverError(f"must be 'sequential' or 'flexible' (got {mode!r})", "mode", "milp")
    if time_limit is None or time_limit <= 0:
        raise SolverError(f"must be > 0 (got {time_limit})", "time_limit", "milp")
    unknown = set(extra) - {"tol_frac", "respect_mask", "max_exact", "formulation"}
    if unknown:
        raise SolverError(f"unknown option(s): {', '.join(sorted(unknown))}", "options", "milp")
    if extra.get("formulation", "auto") not in ("auto", "agg", "disagg", "segments"):
        raise SolverError(f"must be auto, agg, disagg or segments (got {extra['formulation']!r})",
                          "formulation", "milp")
    settings = Settings(K=int(max_chargers_per_leg), discrete=bool(discrete), port_capacity=bool(port_capacity),
                        time_limit=float(time_limit), mip_gap=float(mip_gap), threads=int(threads), seed=int(seed),
                        verbose=bool(verbose), **extra)
    try:
        import pyomo.environ  # noqa: F401
        from pyomo.contrib.appsi.solvers import Highs
    except ImportError as exc:  # pragma: no cover - dependency problem
        raise SolverError(f"needs pyomo and highspy: {exc}", "dependencies", "milp") from None
    if not Highs().available():  # pragma: no cover
        raise SolverError("HiGHS is not available to pyomo (pip install highspy)", "dependencies", "milp")
    return solve_milp(inst, settings, mode=mode, method="milp")
