"""Planners as policies: solve the instance with a planner, then follow the plan (open loop).

  milp          the MILP (port-aware by default); options as key=value pairs after 'milp:', e.g.
                'milp:port_capacity=0,time_limit=30', 'milp:noports' (= port_capacity=0),
                mode=flexible|sequential, discrete=1, k=1
  nn2opt, nn2opt+, ortools, construct, hgs
                that planner; 'ortools:time_limit=10'
  plan          follow a saved plan: 'plan:PATH.json' (or 'PATH.json')

Planners are reached only through `etruck_opt.solvers.solve_instance`. A saved plan is followed
only on the instance it was made for (its `instance_fingerprint`); `follow_saved_plan(...,
force=True)` (`etruck simulate --force`) follows it anyway, with a warning line. Plans written
before fingerprints existed are followed with a warning line.
"""
from __future__ import annotations

import dataclasses
import sys
from typing import Any

from ..errors import InstanceError, SolverError
from ..plan import Plan, PlanFollower, instance_fingerprint
from ..solvers import solve_instance
from ..solvers.heuristics.routes import assign_routes
from ..solvers.registry import pool_methods
from .spec import option_number, parse_options, truthy

PLANNER_TIME_LIMIT_S = 10.0


def milp_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Solve with the MILP, options from `arg`, and follow its plan; named 'milp' or 'milp-noports'."""
    if instance is None:
        raise InstanceError("--policy", "policy", "the milp policy needs the instance to plan")
    opts = parse_options(arg)
    port = not truthy(opts.pop("noports", "0")) and truthy(opts.pop("port_capacity", "1"))
    per_leg = option_number(opts, "max_chargers_per_leg", 2, integer=True, low=0, high=2)
    kw = dict(mode=opts.pop("mode", None),
              time_limit=option_number(opts, "time_limit", 60.0, low=0, strict_low=True),
              mip_gap=option_number(opts, "mip_gap", 1e-4, low=0),
              threads=option_number(opts, "threads", 1, integer=True, low=1),
              seed=option_number(opts, "seed", seed, integer=True, low=0, high=2 ** 63 - 1),
              verbose=truthy(opts.pop("verbose", "0")), port_capacity=port, discrete=truthy(opts.pop("discrete", "0")),
              max_chargers_per_leg=option_number(opts, "k", per_leg, integer=True, low=0, high=2))
    if opts:
        raise InstanceError("--policy", "policy", f"unknown milp option(s): {', '.join(sorted(opts))}")
    follower = PlanFollower(solve_instance(instance, "milp", **kw))
    follower.name = "milp" if port else "milp-noports"
    return follower


def plan_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Follow the plan saved at `arg` (a plan JSON file), if it was made for `instance`."""
    if not arg:
        raise InstanceError("--policy", "policy", "give the plan file as plan:PATH.json")
    return follow_saved_plan(arg, instance)


def saved_plan_path(spec: str) -> str | None:
    """The plan file a policy spec names ('plan:PATH' or 'PATH.json'), else None."""
    name, _, arg = spec.partition(":")
    if name == "plan":
        return arg or None
    return spec if spec.endswith(".json") else None


_WARNED: set[tuple[str, str]] = set()


def _warn_once(path: str, text: str) -> None:
    """One stderr line per plan file and reason in this process (evaluate builds a policy per row)."""
    if (path, text) not in _WARNED:
        _WARNED.add((path, text))
        sys.stderr.write(f"{path}: instance_fingerprint: {text}\n")


def follow_saved_plan(path: str, instance: Any, force: bool = False) -> PlanFollower:
    """A PlanFollower of the plan at `path`; refused (InstanceError) when the plan was made for
    another instance than `instance`, unless `force`."""
    plan = Plan.load(path)
    if instance is None:
        return PlanFollower(plan)
    if not plan.instance_fingerprint:
        _warn_once(path, "missing (a plan written before plans recorded their instance): "
                         "following it without checking that it was made for this instance")
        return PlanFollower(plan)
    here = instance_fingerprint(instance)
    if plan.instance_fingerprint != here:
        made_for = f"instance {plan.instance!r}" if plan.instance else "another instance"
        what = (f"the plan was made for {made_for} ({plan.instance_fingerprint[:19]}…), "
                f"not this one {instance.name!r} ({here[:19]}…)")
        if not force:
            raise InstanceError(path, "instance_fingerprint",
                                f"{what}: plan this instance with `etruck solve`, or pass --force to follow it anyway")
        _warn_once(path, f"{what}; following it anyway (--force)")
    return PlanFollower(plan)


def planner_time_limit(method: str, arg: str | None) -> float:
    """The only option of the heuristic planners, 'time_limit=SECONDS' (default 10)."""
    time_limit = PLANNER_TIME_LIMIT_S
    for part in (arg or "").split(","):
        key, _, value = part.partition("=")
        if not key:
            continue
        if key != "time_limit":
            raise InstanceError("--policy", "policy", f"unknown {method} option {key!r} (known: time_limit)")
        time_limit = option_number({key: value}, key, time_limit, low=0, strict_low=True)
    return time_limit


def follow_planner(method: str, instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Solve `instance` with the planner `method` and follow its plan; the policy is named `method`."""
    if instance is None:
        raise InstanceError("--policy", "policy", f"the {method} policy needs the instance to plan")
    time_limit = planner_time_limit(method, arg)
    follower = PlanFollower(solve_instance(instance, method, time_limit=time_limit, seed=seed))
    follower.name = method
    return follower


def nn2opt_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Plan with nearest neighbour + 2-opt, then follow."""
    return follow_planner("nn2opt", instance, arg, seed)


def nn2opt_plus_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Plan with nn2opt+ (nearest neighbour + 2-opt, improved on the exact route cost), then follow."""
    return follow_planner("nn2opt+", instance, arg, seed)


def ortools_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Plan with the OR-Tools routing solver, then follow."""
    return follow_planner("ortools", instance, arg, seed)


def construct_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Plan with the sweep / nearest-neighbour construction, then follow."""
    return follow_planner("construct", instance, arg, seed)


def hgs_policy(instance: Any, arg: str | None, seed: int) -> PlanFollower:
    """Plan with the hybrid genetic search on the exact route cost, then follow."""
    return follow_planner("hgs", instance, arg, seed)



def instance_to_run(inst: Any, policy: Any, spec: str) -> Any:
    """The instance the simulator runs for `policy`: an instance without a delivery pool as it is;
    with one, the policy's plan with its routes as trucks (`assign_routes`). A policy without a plan
    cannot serve pooled deliveries: refused, naming the methods that can. The trucks a partial plan
    leaves out (`Plan.unplanned`) are not run."""
    plan = getattr(policy, "plan", None)
    if plan is not None and plan.unplanned:  # a partial plan: the trucks it plans run, the others stay home
        left_out = {t for t, _ in plan.unplanned}
        inst = dataclasses.replace(inst, trucks=tuple(t for t in inst.trucks if t.id not in left_out))
        if not inst.trucks and not inst.deliveries_pool:
            raise InstanceError(spec, "plan", f"the plan ({plan.status}) has no route for any truck: {plan.reason}")
    if not inst.deliveries_pool:
        return inst
    if plan is None:
        raise InstanceError(spec, "policy", f"needs every delivery assigned to a truck; this instance has "
                                            f"{len(inst.deliveries_pool)} in its pool: use a planner that assigns "
                                            f"them ({', '.join(pool_methods())}) or a plan saved by one")
    if not plan.routes:
        raise InstanceError(spec, "plan", f"no routes for the pooled deliveries ({plan.status}: "
                                          f"{plan.reason or 'no reason given'})")
    try:
        return assign_routes(inst, plan)
    except SolverError as exc:
        raise InstanceError(spec, exc.field, exc.reason) from None
