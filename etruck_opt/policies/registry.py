"""Policies by name (`heuristic`, `random`, …) or by path (`policies/x.py:Name`).

Other packages' policies register here with `register_policy(name, factory)`, so the CLI and the
evaluation harness find every method without changes.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any, Callable

from ..errors import InstanceError

_FACTORIES: dict[str, Callable[..., Any]] = {}


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """factory(instance, arg, seed) -> Policy; `arg` is the text after 'name:' or None."""
    _FACTORIES[name] = factory


def _builtin() -> None:
    if _FACTORIES:
        return
    from .heuristic import FleetHeuristic
    from .random_feasible import RandomFeasible
    from .tour import TourHeuristic

    register_policy("heuristic", lambda inst, arg, seed: FleetHeuristic())
    register_policy("heuristic+", lambda inst, arg, seed: FleetHeuristic(conservative=True))
    register_policy("random", lambda inst, arg, seed: RandomFeasible(seed))
    register_policy("nn2opt-tour", lambda inst, arg, seed: TourHeuristic())
    from .. import extensions  # noqa: F401  (the MILP policies register themselves)
    from ..planner_policies import register as register_planners

    register_planners()
    from ..learn.policies import register_learned_policies  # torch is imported only when used

    register_learned_policies()


def policy_names() -> list[str]:
    _builtin()
    return sorted(_FACTORIES)


def load_policy(spec: str, instance: Any = None, seed: int = 0) -> Any:
    """Resolve a policy spec: a registered name (optionally 'name:ARG'), or 'file.py:ClassName'."""
    _builtin()
    name, _, arg = spec.partition(":")
    if name in _FACTORIES:
        return _FACTORIES[name](instance, arg or None, seed)
    if spec.endswith(".json") and "plan" in _FACTORIES:  # a saved plan: follow it
        return _FACTORIES["plan"](instance, spec, seed)
    if name.endswith(".py"):
        return _from_file(Path(name), arg, spec)
    raise InstanceError("--policy", "policy", f"unknown policy {spec!r} (known: {', '.join(policy_names())}, or path.py:Class)")


def _from_file(path: Path, cls_name: str, spec: str) -> Any:
    if not path.is_file():
        raise InstanceError(path, "policy", "file does not exist")
    if not cls_name:
        raise InstanceError(path, "policy", "give the class as path.py:ClassName")
    mod_spec = importlib.util.spec_from_file_location(f"etruck_user_policy_{path.stem}", path)
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)
    except Exception as exc:  # user code: report, don't crash with a traceback
        raise InstanceError(path, "policy", f"could not import: {type(exc).__name__}: {exc}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise InstanceError(path, "policy", f"no class {cls_name!r} in the file")
    obj = cls()
    if not (hasattr(obj, "act") and hasattr(obj, "reset")):
        raise InstanceError(path, "policy", f"{cls_name} lacks act(decision) / reset(sim, seed)")
    return obj
