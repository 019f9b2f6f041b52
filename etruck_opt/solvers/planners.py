"""The planners: nn2opt (the paper's 1T20S heuristic), nn2opt+, ortools, construct.

All return a `Plan` (etruck_opt.plan) whose `objective` is the plan's predicted driving +
charging + waiting + unloading hours (its `predicted_totals()["total_time_h"]`).

- ``nn2opt``: nearest-neighbour tour by travel time from the start, first-improvement 2-opt on
  start→…→end time (≤ 50 passes), and the paper's run-time charging rule (the `nn2opt-tour`
  policy) simulated with noise off; the simulated trajectory is the plan.
- ``nn2opt+``: the same tour, improved by 2-opt / or-opt on travel time and then on the exact
  route cost (driving + optimal charging, by the label DP of `heuristics.route_cost`), with the
  optimal charging stops of the final order from the sequential MILP.
- ``ortools``: the order layer (`heuristics.ortools_orders`: OR-Tools routing with charge copies
  started from the construction, then a local search / ruin-and-recreate on customer orders
  evaluated by the label DP), then the exact charging of every route by the sequential MILP.
- ``construct``: for deliveries not assigned to trucks (`Instance.deliveries_pool`), a sweep /
  nearest-neighbour construction (several sweep starts, routes kept while the label DP finds them
  feasible), charged by the sequential MILP.

Plans of pool instances name their routes after vehicles (V0, V1, …); `heuristics.assign_routes(inst,
plan)` turns them into trucks (sequential order, the plan's delivery order) so the simulator can run it.
This module needs both the heuristics and the MILP (`exact_charging`); the heuristics never import
the MILP.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

from ..errors import SolverError
from ..instance import Instance
from ..plan import Plan, Step, TruckRoute
from .heuristics.construct import construct_routes
from .heuristics.orders import charging_reserve_s, ortools_orders
from .heuristics.problem import Problem
from .heuristics.route_cost import INF
from .heuristics.routes import dp_truck_routes, routed_instance
from .heuristics.search import Search


def check_options(kw: dict) -> dict:
    """The planner options `kw`, checked (unknown names and bad values raise SolverError)."""
    known = {"mode", "time_limit", "mip_gap", "threads", "seed", "verbose", "port_capacity", "discrete",
             "max_chargers_per_leg", "n_starts", "ortools_share", "duration_tol_h"}
    bad = set(kw) - known
    if bad:
        raise SolverError(f"unknown option(s): {', '.join(sorted(bad))}", "options", "planner")
    K = kw.get("max_chargers_per_leg", 2)
    if K not in (0, 1, 2):
        raise SolverError(f"must be 0, 1 or 2 (got {K})", "max_chargers_per_leg", "planner")
    mode = kw.get("mode")
    if mode not in (None, "sequential", "flexible"):
        raise SolverError(f"must be 'sequential' or 'flexible' (got {mode!r})", "mode", "planner")
    tl = kw.get("time_limit", 60.0)
    if tl is None or tl <= 0:
        raise SolverError(f"must be > 0 (got {tl})", "time_limit", "planner")
    return kw


def make_plan(method: str, inst: Instance, status: str, routes: list[TruckRoute], t0: float, reason: str = "",
          info: dict | None = None, bound: float | None = None, unplanned: tuple = ()) -> Plan:
    """A `Plan` of `method` from its routes; objective = the routes' predicted total hours (none for
    a plan that is not feasible: its routes say what was tried, not what was achieved)."""
    p = Plan(method=method, status=status, routes=tuple(routes), instance=inst.name, reason=reason,
             runtime_s=time.perf_counter() - t0, info=tuple(sorted((info or {}).items())), unplanned=unplanned)
    if routes and status in ("optimal", "feasible", "partial"):
        obj = p.predicted_totals()["total_time_h"]
        gap = None
        if bound is not None:
            gap = max(0.0, (obj - bound) / max(1e-9, abs(obj)))
        p = dataclasses.replace(p, objective=obj, bound=bound, gap=gap)
    return p


def _ports_suffice(inst: Instance, routes: list[TruckRoute]) -> bool:
    """No station can be over capacity: each has at least as many ports as routes charging there."""
    users: dict[str, int] = {}
    for r in routes:
        for node in {s.node for s in r.steps if s.kind == "charge"}:
            users[node] = users.get(node, 0) + 1
    ports = {c.node: c.ports for c in inst.chargers}
    return all(n <= ports.get(node, 0) for node, n in users.items())


def exact_charging(inst: Instance, prob: Problem, routes: list[list[int]], time_limit: float, opts: dict,
                   method: str, t0: float, info: dict | None = None) -> Plan:
    """The routes' orders charged by the sequential MILP; the label DP's plan instead where the MILP
    has none or a worse one (the DP plan has no queueing model: used only where ports suffice)."""
    from .milp import plan_milp

    t_in = time.perf_counter()
    derived = routed_instance(inst, prob, routes)
    info = dict(info or {})
    dp_routes, dp_why = (None, "") if opts.get("discrete") else dp_truck_routes(prob, routes)
    time_limit -= time.perf_counter() - t_in
    milp = None
    if derived.trucks:
        milp = plan_milp(derived, mode="sequential", time_limit=max(0.05, time_limit),
                         mip_gap=opts.get("mip_gap", 1e-4), threads=opts.get("threads", 1),
                         seed=opts.get("seed", 0), port_capacity=opts.get("port_capacity", True),
                         discrete=opts.get("discrete", False),
                         max_chargers_per_leg=opts.get("max_chargers_per_leg", 2))
    milp_ok = milp is not None and milp.status in ("optimal", "feasible") and bool(milp.routes)
    if dp_routes is not None and (not opts.get("port_capacity", True) or _ports_suffice(inst, dp_routes)):
        dp_total = Plan("dp", "feasible", routes=tuple(dp_routes)).predicted_totals()["total_time_h"]
    else:
        dp_total = INF
    if milp_ok and milp.predicted_totals()["total_time_h"] <= dp_total + 1e-9:
        info["charging"] = "milp"
        return make_plan(method, inst, "feasible", list(milp.routes), t0, milp.reason, info)
    if dp_total < INF:
        info["charging"] = "dp"
        reason = "" if not milp_ok else "the sequential MILP's plan was worse (time limit)"
        if milp is not None and not milp_ok:
            reason = f"sequential MILP: {milp.status} ({milp.reason}); charged by the label DP"
        return make_plan(method, inst, "feasible", dp_routes, t0, reason, info)
    if milp_ok:
        info["charging"] = "milp"
        return make_plan(method, inst, "feasible", list(milp.routes), t0, milp.reason, info)
    if milp is not None and milp.status == "partial":  # the trucks it could plan, the others with their reasons
        info["charging"] = "milp"
        return make_plan(method, inst, "partial", list(milp.routes), t0, milp.reason, info, unplanned=milp.unplanned)
    why = milp.reason if milp is not None else "no feasible charging plan"
    if dp_routes is not None:
        dp_why = "the label DP's charging plan needs more ports than a station has"
    # a MILP that ran out of time proved nothing: the routes may well be chargeable
    status = "time_limit" if milp is not None and milp.status == "time_limit" else "infeasible"
    return make_plan(method, inst, status, [], t0, f"{dp_why or 'the routes'}; sequential MILP: {why}", info)


# ---------------------------------------------------------------------------------- nn2opt

def _simulate_tours(inst: Instance) -> tuple[list[TruckRoute], str]:
    """Run the paper's tour policy with noise off and record what happens as plan steps."""
    from ..plan import step_decision
    from ..policies.base import Decision
    from ..policies.tour import TourHeuristic
    from ..sim.engine import Simulator

    sim = Simulator(inst, trace=True, deterministic=True)
    pol = TourHeuristic()
    sim.reset(0)
    pol.reset(sim, 0)
    commands: dict[str, list[float]] = {t.id: [] for t in inst.trucks}
    sp = sim.space
    while not sim.done:
        a = pol.act(Decision(sim))
        if isinstance(a, int) and a >= sp.charge0:
            commands[inst.trucks[sim.active].id].append(sp.durations[a - sp.charge0])
        step_decision(sim, a)
    steps: dict[str, list[Step]] = {t.id: [] for t in inst.trucks}
    state: dict[str, dict] = {t.id: {"dep": 0.0, "arr": 0.0, "queue": None, "cs": 0.0, "k": 0} for t in inst.trucks}
    for t, tid, event, node, energy, *_ in sim.trace_rows:
        s = state[tid]
        if event == "depart":
            s["dep"] = t
        elif event == "arrive":
            steps[tid].append(Step("drive", node, t - s["dep"], energy, t))
            s["arr"] = t
            s["queue"] = None
        elif event == "queue":
            s["queue"] = t
        elif event == "charge_start":
            s["cs"] = t
            s["wait"] = (t - s["queue"]) if s["queue"] is not None else 0.0
        elif event == "charged":
            cmds = commands[tid]
            cmd = cmds[s["k"]] if s["k"] < len(cmds) else None
            s["k"] += 1
            steps[tid].append(Step("charge", node, t - s["cs"], energy, t, wait_h=s.get("wait", 0.0), command_h=cmd))
            s["queue"] = None
        elif event == "unloaded":
            steps[tid].append(Step("unload", node, t - s["arr"], energy, t))
    # a truck that finished late (max_duration_h) did not succeed either
    fails = [f"truck {m.truck}: {m.fail_reason or 'did not finish'}"
             for m in (sim.truck_metrics(i) for i in range(sim.n_trucks)) if not m.success]
    if sim.truncated:
        fails.append("the episode hit its time / step limit")
    return [TruckRoute(t.id, tuple(steps[t.id])) for t in inst.trucks], "; ".join(fails)


def plan_nn2opt(inst: Instance, **kw: Any) -> Plan:
    """The paper's 1T20S heuristic, as a plan (pool deliveries are first split by `construct`)."""
    kw = check_options(kw)
    t0 = time.perf_counter()
    mode = kw.get("mode")
    work = inst
    if inst.deliveries_pool:
        prob = Problem(inst, mode, K=kw.get("max_chargers_per_leg", 2))
        routes, _, bad = construct_routes(prob, kw.get("n_starts", 8))
        if bad:
            return make_plan("nn2opt", inst, "infeasible", [], t0, prob.unservable_reason(bad))
        if routes is None:
            return make_plan("nn2opt", inst, "infeasible", [], t0, "the construction found no routes for the pool")
        work = routed_instance(inst, prob, routes)
        # the pool's routes are tours to order (flexible), the trucks keep their own order
        pool_ids = {prob.units[k].veh.label for k in prob.pool_units}
        work = dataclasses.replace(work, trucks=tuple(
            dataclasses.replace(t, order="flexible") if t.id in pool_ids else
            dataclasses.replace(t, order=mode or inst.trucks[[x.id for x in inst.trucks].index(t.id)].order)
            for t in work.trucks))
    elif mode is not None:
        work = dataclasses.replace(inst, trucks=tuple(dataclasses.replace(t, order=mode) for t in inst.trucks))
    work = work.deterministic()
    routes, fails = _simulate_tours(work)
    status = "infeasible" if fails else "feasible"
    reason = f"the run-time rule does not complete the tour: {fails}" if fails else ""
    return make_plan("nn2opt", inst, status, routes, t0, reason, {"rule": "paper 1T20S run-time rule"})


# ---------------------------------------------------------------------------------- nn2opt+

@dataclass
class _Constructed:
    """The start of the pool planners: checked options, start time, time limit, problem, routes, cost."""

    kw: dict
    t0: float
    tl: float
    prob: Problem
    routes: list
    cost: float


def _constructed(method: str, inst: Instance, kw: dict, share: float, none_reason: str) -> "_Constructed | Plan":
    """The start of the pool planners: options, the problem, and a construction within `share` of
    the time limit; a Plan instead when some delivery cannot be served or nothing was found."""
    kw = check_options(kw)
    t0 = time.perf_counter()
    tl = float(kw.get("time_limit", 60.0))
    prob = Problem(inst, kw.get("mode"), K=kw.get("max_chargers_per_leg", 2))
    routes, cost, bad = construct_routes(prob, kw.get("n_starts", 8), deadline=t0 + share * tl)
    if bad:
        return make_plan(method, inst, "infeasible", [], t0, prob.unservable_reason(bad))
    if routes is None:
        return make_plan(method, inst, "infeasible", [], t0, none_reason)
    return _Constructed(kw, t0, tl, prob, routes, cost)


def plan_nn2opt_plus(inst: Instance, **kw: Any) -> Plan:
    """NN + 2-opt + or-opt on travel time, then 2-opt / or-opt on the exact route cost (label DP),
    then the optimal charging stops of that order (sequential MILP)."""
    st = _constructed("nn2opt+", inst, kw, 0.2, "the construction found no routes for the pool")
    if isinstance(st, Plan):
        return st
    kw, t0, tl, prob, routes = st.kw, st.t0, st.tl, st.prob, st.routes
    reserve = charging_reserve_s(prob, routes, tl)
    search = Search(prob, t0 + tl - reserve, kw.get("seed", 0))
    for k, u in enumerate(prob.units):
        if u.flexible and routes[k]:
            c = u.cost(routes[k])
            if c < INF:
                routes[k], _ = search.improve_route(k, routes[k], c)
    # a truck the label DP cannot charge is left to the MILP, which plans it or says why not (partial)
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, prob, routes, left, kw, "nn2opt+", t0, {"dp_cost_h": prob.total(routes)})


# ---------------------------------------------------------------------------------- ortools

def plan_ortools(inst: Instance, **kw: Any) -> Plan:
    """OR-Tools (charge copies) from the construction, then local search / ruin-and-recreate on the
    exact route cost (the order layer, `ortools_orders`), then exact charging (sequential MILP)."""
    kw = check_options(kw)
    found = ortools_orders(inst, time_limit=float(kw.get("time_limit", 60.0)), seed=int(kw.get("seed", 0)),
                           mode=kw.get("mode"), max_chargers_per_leg=kw.get("max_chargers_per_leg", 2),
                           n_starts=kw.get("n_starts", 8), ortools_share=float(kw.get("ortools_share", 0.3)),
                           duration_tol_h=kw.get("duration_tol_h"), verbose=bool(kw.get("verbose")))
    t0, info = found.t0, found.info
    if found.routes is None:
        return make_plan("ortools", inst, found.status, [], t0, found.reason, info)
    left = float(kw.get("time_limit", 60.0)) - (time.perf_counter() - t0)
    return exact_charging(inst, found.prob, found.routes, left, kw, "ortools", t0, info)


# ---------------------------------------------------------------------------------- construct

def plan_construct(inst: Instance, **kw: Any) -> Plan:
    """Sweep / nearest-neighbour construction of the pool (trucks: their order, NN + 2-opt when
    flexible), charged optimally for the routes found (sequential MILP)."""
    st = _constructed("construct", inst, kw, 0.5, "the construction found no routes (fleet too small?)")
    if isinstance(st, Plan):
        return st
    kw, t0, tl, prob, routes, cost = st.kw, st.t0, st.tl, st.prob, st.routes, st.cost
    left = tl - (time.perf_counter() - t0)
    return exact_charging(inst, prob, routes, left, kw, "construct", t0, {"dp_cost_h": cost})
