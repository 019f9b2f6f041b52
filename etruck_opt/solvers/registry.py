"""Planners by name: `solve_instance(inst, method=...)` returns a `Plan` (etruck_opt.plan).

The registry maps each method name to a ``"module:function"`` string, as Gymnasium's env
registry does, so that looking a name up never imports a solver; the function is imported when
the method is first used. `register_method` adds a plug-in (a callable or such a string).
"""
from __future__ import annotations

import importlib
from typing import Any, Callable

from ..errors import SolverError

METHODS: dict[str, str | Callable[..., Any]] = {
    "milp": "etruck_opt.solvers.milp:plan_milp",
    "nn2opt": "etruck_opt.solvers.planners:plan_nn2opt",
    "nn2opt+": "etruck_opt.solvers.planners:plan_nn2opt_plus",
    "ortools": "etruck_opt.solvers.planners:plan_ortools",
    "construct": "etruck_opt.solvers.planners:plan_construct",
}


def register_method(name: str, fn: str | Callable[..., Any]) -> None:
    """Add a planner: `fn(inst, **options) -> Plan`, or its ``"module:function"`` path."""
    METHODS[name] = fn


def method_names() -> list[str]:
    """The registered method names, sorted."""
    return sorted(METHODS)


def planner(method: str) -> Callable[..., Any]:
    """The planner function registered under `method` (imported on first use)."""
    fn = METHODS.get(method)
    if fn is None:
        raise SolverError(f"unknown method {method!r} (known: {', '.join(method_names())})")
    if isinstance(fn, str):
        module, _, name = fn.partition(":")
        fn = METHODS[method] = getattr(importlib.import_module(module), name)
    return fn


def solve_instance(inst: Any, method: str = "milp", *, mode: str | None = None, time_limit: float = 60.0,
                   mip_gap: float = 1e-4, threads: int = 1, seed: int = 0, verbose: bool = False,
                   port_capacity: bool = True, discrete: bool = False, max_chargers_per_leg: int = 2,
                   polish: bool = False, **extra: Any) -> Any:
    """Plan the instance with `method`; never raises on infeasibility (status 'infeasible').

    `polish`: then re-optimise the charge amounts of every route with cvxpy, routes fixed
    (`fixed_route.polish_charging`); the polished plan is kept only where it is no worse.
    """
    plan = planner(method)(inst, mode=mode, time_limit=time_limit, mip_gap=mip_gap, threads=threads, seed=seed,
                           verbose=verbose, port_capacity=port_capacity, discrete=discrete,
                           max_chargers_per_leg=max_chargers_per_leg, **extra)
    if polish:
        from .fixed_route import polish_charging

        plan = polish_charging(inst, plan)
    return plan
