"""Planners by name: `solve_instance(inst, method=...)` returns a `Plan` (etruck_opt.plan).

The registry maps each method name to a ``"module:function"`` string, as Gymnasium's env
registry does, so that looking a name up never imports a solver; the function is imported when
the method is first used. `register_method` adds a plug-in (a callable or such a string).
`solve_instance` refuses an instance a method cannot plan (a pool, for a plug-in with pools=False), stamps
the plan with the instance's fingerprint and never lets a plan that leaves deliveries unserved
claim `optimal` or `feasible`.
"""
from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable

from ..errors import InstanceError, SolverError

METHODS: dict[str, str | Callable[..., Any]] = {
    "milp": "etruck_opt.solvers.milp:plan_milp",
    "nn2opt": "etruck_opt.solvers.planners:plan_nn2opt",
    "nn2opt+": "etruck_opt.solvers.planners:plan_nn2opt_plus",
    "ortools": "etruck_opt.solvers.planners:plan_ortools",
    "construct": "etruck_opt.solvers.planners:plan_construct",
    "hgs": "etruck_opt.solvers.hgs:plan_hgs",
}
# methods that plan only deliveries assigned to trucks (no `deliveries_pool`)
NO_POOL: set[str] = set()


def register_method(name: str, fn: str | Callable[..., Any], pools: bool = True) -> None:
    """Add a planner: `fn(inst, **options) -> Plan`, or its ``"module:function"`` path;
    `pools=False` when it cannot plan a delivery pool (solve_instance then refuses such instances)."""
    METHODS[name] = fn
    if pools:
        NO_POOL.discard(name)
    else:
        NO_POOL.add(name)


def method_names() -> list[str]:
    """The registered method names, sorted."""
    return sorted(METHODS)


def pool_methods() -> list[str]:
    """The registered methods that plan a delivery pool, sorted."""
    return [m for m in method_names() if m not in NO_POOL]


def planner(method: str) -> Callable[..., Any]:
    """The planner function registered under `method` (imported on first use)."""
    fn = METHODS.get(method)
    if fn is None:
        raise SolverError(f"unknown {method!r} (known: {', '.join(method_names())})", "method", "--method")
    if isinstance(fn, str):
        module, _, name = fn.partition(":")
        fn = METHODS[method] = getattr(importlib.import_module(module), name)
    return fn


def check_method_fits(inst: Any, method: str, source: str | None = None) -> None:
    """Raise InstanceError (naming `source`, else the instance) when `method` cannot plan `inst`."""
    if inst.deliveries_pool and method in NO_POOL:
        n = len(inst.deliveries_pool)
        raise InstanceError(source or inst.name, "deliveries_pool",
                            f"{n} deliver{'ies are' if n != 1 else 'y is'} in the pool, which {method} does not "
                            f"plan (it plans deliveries assigned to trucks); methods that plan a pool: "
                            f"{', '.join(pool_methods())}")


def unserved(inst: Any, plan: Any) -> list[str]:
    """The deliveries (of the trucks and of the pool) no route of `plan` unloads."""
    done = {s.node for r in plan.routes for s in r.steps if s.kind == "unload"}
    wanted = [d for t in inst.trucks for d in t.deliveries] + list(inst.deliveries_pool)
    return [d for d in dict.fromkeys(wanted) if d not in done]


def solve_instance(inst: Any, method: str = "milp", *, mode: str | None = None, time_limit: float = 60.0,
                   mip_gap: float = 1e-4, threads: int = 1, seed: int = 0, verbose: bool = False,
                   port_capacity: bool = True, discrete: bool = False, max_chargers_per_leg: int = 2,
                   polish: bool = False, **extra: Any) -> Any:
    """Plan the instance with `method`; never raises on infeasibility (status 'infeasible').

    `polish`: then re-optimise the charge amounts of every route with cvxpy, routes fixed
    (`fixed_route.polish_charging`); the polished plan is kept only where it is no worse.
    """
    from ..plan import instance_fingerprint

    fn = planner(method)
    check_method_fits(inst, method)
    if polish and (discrete or inst.deliveries_pool):  # refused before any work is done
        from .fixed_route import POLISH_NEEDS

        raise SolverError(POLISH_NEEDS, "plan", "--polish")
    plan = fn(inst, mode=mode, time_limit=time_limit, mip_gap=mip_gap, threads=threads, seed=seed,
              verbose=verbose, port_capacity=port_capacity, discrete=discrete,
              max_chargers_per_leg=max_chargers_per_leg, **extra)
    if polish:
        from .fixed_route import polish_charging

        plan = polish_charging(inst, plan)
    if plan.status == "partial":  # only the deliveries of the trucks it leaves out may be unserved
        out = {t for t, _ in plan.unplanned}
        theirs = {d for t in inst.trucks if t.id in out for d in t.deliveries}
        stray = [d for d in unserved(inst, plan) if d not in theirs]
        if stray:
            why = f"the plan leaves {len(stray)} deliveries of planned trucks unserved ({', '.join(stray[:5])})"
            plan = dataclasses.replace(plan, status="infeasible", reason="; ".join(x for x in (why, plan.reason) if x))
    if plan.status in ("optimal", "feasible"):
        left = unserved(inst, plan)
        if left:  # a plan that does not serve every delivery has not earned its status
            more = "…" if len(left) > 5 else ""
            why = f"the plan leaves {len(left)} deliveries unserved ({', '.join(left[:5])}{more})"
            plan = dataclasses.replace(plan, status="infeasible", reason="; ".join(x for x in (why, plan.reason) if x))
    return dataclasses.replace(plan, instance_fingerprint=instance_fingerprint(inst))
