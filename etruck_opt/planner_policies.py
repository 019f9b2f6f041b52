"""Every registered planner (nn2opt, nn2opt+, ortools, construct, …) as a policy: plan, then follow.

`--policy ortools` or `--policy ortools:time_limit=10` solves the scenario's instance with that
planner and executes the plan with PlanFollower (open loop). The MILP has its own factories in
etruck_opt.extensions (port-capacity switches, re-planning).
"""
from __future__ import annotations

from typing import Any

from .errors import InstanceError
from .policies.registry import _FACTORIES, register_policy

PLANNERS = ("nn2opt", "nn2opt+", "ortools", "construct")


def _factory(method: str):
    def make(instance: Any, arg: str | None, seed: int) -> Any:
        from .plan import PlanFollower
        from .solvers import solve_instance

        if instance is None:
            raise InstanceError("--policy", "policy", f"the {method} policy needs the instance to plan")
        time_limit = 10.0
        for part in (arg or "").split(","):
            key, _, value = part.partition("=")
            if not key:
                continue
            if key != "time_limit":
                raise InstanceError("--policy", "policy", f"unknown {method} option {key!r} (known: time_limit)")
            try:
                time_limit = float(value)
            except ValueError:
                raise InstanceError("--policy", "policy", f"time_limit={value!r} is not a number") from None
        follower = PlanFollower(solve_instance(instance, method, time_limit=time_limit, seed=seed))
        follower.name = method
        return follower

    return make


def register() -> None:
    for name in PLANNERS:
        if name not in _FACTORIES:
            register_policy(name, _factory(name))
