"""Policies contributed by the planners: registered by name in etruck_opt.policies.registry.

  milp          solve the instance with the MILP (port-aware by default), then follow the plan;
                arguments after 'milp:' as key=value pairs, e.g. 'milp:port_capacity=0,time_limit=30',
                'milp:noports' (= port_capacity=0), mode=flexible|sequential, discrete=1, k=1
  milp-replan   re-solve the active truck's model at each of its decisions (closed loop);
                'milp-replan:time_limit=5'
  plan          follow a saved plan: 'plan:PATH.json'

The registry imports this module while it registers its built-ins, so nothing heavy (pyomo,
cvxpy) is imported here: each factory imports its solver when it is called.
"""
from __future__ import annotations

from typing import Any

from .errors import InstanceError
from .policies.registry import register_policy


def _milp_factory(instance: Any, arg: str | None, seed: int) -> Any:
    from .plan import PlanFollower
    from .solvers import solve_instance
    from .solvers.replan import parse_options, truthy

    if instance is None:
        raise InstanceError("--policy", "policy", "the milp policy needs the instance to plan")
    opts = parse_options(arg)
    port = not truthy(opts.pop("noports", "0")) and truthy(opts.pop("port_capacity", "1"))
    kw = dict(mode=opts.pop("mode", None), time_limit=float(opts.pop("time_limit", 60.0)),
              mip_gap=float(opts.pop("mip_gap", 1e-4)), threads=int(opts.pop("threads", 1)),
              seed=int(opts.pop("seed", seed)), verbose=truthy(opts.pop("verbose", "0")), port_capacity=port,
              discrete=truthy(opts.pop("discrete", "0")),
              max_chargers_per_leg=int(opts.pop("k", opts.pop("max_chargers_per_leg", 2))))
    if opts:
        raise InstanceError("--policy", "policy", f"unknown milp option(s): {', '.join(sorted(opts))}")
    plan = solve_instance(instance, "milp", **kw)
    follower = PlanFollower(plan)
    follower.name = "milp" if port else "milp-noports"
    return follower


def _replan_factory(instance: Any, arg: str | None, seed: int) -> Any:
    from .solvers.replan import replan_policy

    return replan_policy(instance, arg, seed)


def _plan_factory(instance: Any, arg: str | None, seed: int) -> Any:
    from .plan import Plan, PlanFollower

    if not arg:
        raise InstanceError("--policy", "policy", "give the plan file as plan:PATH.json")
    return PlanFollower(Plan.load(arg))


register_policy("milp", _milp_factory)
register_policy("milp-replan", _replan_factory)
register_policy("plan", _plan_factory)
