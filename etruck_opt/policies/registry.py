"""Policies by name (`heuristic`, `random`, …) or by path (`policies/x.py:Name[:k=v,...]`).

Each name maps to its factory, `factory(instance, arg, seed) -> Policy`, given as a
``"module:function"`` string that is imported on first use, so listing the names imports no
implementation (no torch, no pyomo). Plug-ins add theirs with `register_policy`.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Callable

from ..errors import InstanceError

POLICIES: dict[str, str | Callable[..., Any]] = {
    "heuristic": "etruck_opt.policies.heuristic:heuristic_policy",
    "heuristic+": "etruck_opt.policies.heuristic:conservative_heuristic_policy",
    "random": "etruck_opt.policies.random_feasible:random_policy",
    "nn2opt-tour": "etruck_opt.policies.tour:tour_policy",
    "milp": "etruck_opt.policies.planned:milp_policy",
    "milp-replan": "etruck_opt.policies.milp_replan:replan_policy",
    "dp-replan": "etruck_opt.policies.dp_replan:dp_replan_policy",
    "plan": "etruck_opt.policies.planned:plan_policy",
    "nn2opt": "etruck_opt.policies.planned:nn2opt_policy",
    "nn2opt+": "etruck_opt.policies.planned:nn2opt_plus_policy",
    "ortools": "etruck_opt.policies.planned:ortools_policy",
    "construct": "etruck_opt.policies.planned:construct_policy",
    "hgs": "etruck_opt.policies.planned:hgs_policy",
    "graphppo": "etruck_opt.learn.policies:graphppo_policy",
    "maskppo": "etruck_opt.learn.policies:maskppo_policy",
    "ppo": "etruck_opt.learn.policies:ppo_policy",
}


def register_policy(name: str, factory: str | Callable[..., Any]) -> None:
    """Add or replace a policy: `factory(instance, arg, seed) -> Policy`, or its ``"module:function"``
    path; `arg` is the text after 'name:' or None."""
    POLICIES[name] = factory


def policy_names() -> list[str]:
    """The registered policy names, sorted (imports none of them)."""
    return sorted(POLICIES)


def policy_factory(name: str) -> Callable[..., Any]:
    """The factory registered under `name`, imported on first use."""
    factory = POLICIES[name]
    if isinstance(factory, str):
        module, _, function = factory.partition(":")
        factory = POLICIES[name] = getattr(importlib.import_module(module), function)
    return factory


def load_policy(spec: str, instance: Any = None, seed: int = 0) -> Any:
    """Resolve a policy spec: a registered name (optionally 'name:ARG'), a saved plan 'file.json',
    or 'file.py:ClassName[:k=v,...]' (keyword arguments of the class, see `policies.user`)."""
    name, _, arg = spec.partition(":")
    if name in POLICIES:
        return policy_factory(name)(instance, arg or None, seed)
    if spec.endswith(".json") and "plan" in POLICIES:  # a saved plan: follow it
        return policy_factory("plan")(instance, spec, seed)
    if name.endswith(".py"):
        from .user import load_user_policy

        return load_user_policy(Path(name), arg)
    known = ", ".join(policy_names())
    raise InstanceError("--policy", "policy", f"unknown policy {spec!r} (known: {known}, or path.py:Class[:k=v,...])")

