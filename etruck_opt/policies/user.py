"""Policies from a user's file, `path.py:Class` or `path.py:Class:k=v,k2=v2` (constructor keywords).

User code runs behind a guard: an exception or `sys.exit()` on import, in the constructor, in
`reset` or `act`, or an action that is not feasible, becomes one `InstanceError` line naming the
file, the class, the decision and the reason (exit 2 in the CLI), never a traceback. An action is
one of `decision.actions`, or a planner's continuous charge ("charge", hours) where the listed
charge actions are allowed.
"""
from __future__ import annotations

import importlib.util
import keyword
import math
import numbers
from pathlib import Path
from typing import Any

from ..errors import InstanceError
from .base import Decision


def parse_value(text: str) -> Any:
    """A parameter's value: an int, a float, true/false (any case) as a bool, else the text itself."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_kwargs(text: str, path: Any) -> dict[str, Any]:
    """'k=v,k2=v2' → keyword arguments (values by `parse_value`); a bare 'flag' is flag=True."""
    out: dict[str, Any] = {}
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        key, sep, value = (s.strip() for s in part.partition("="))
        if not key.isidentifier() or keyword.iskeyword(key):
            raise InstanceError(path, "policy", f"bad parameter {part!r}: want name=value, name a Python identifier")
        if sep and not value:
            raise InstanceError(path, "policy", f"parameter {key!r} has no value after '='")
        if key in out:
            raise InstanceError(path, "policy", f"parameter {key!r} given twice")
        out[key] = parse_value(value) if sep else True
    return out


def _one_line(text: Any) -> str:
    return " ".join(str(text).split())


def _reason(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"called sys.exit({_one_line(exc.code) if exc.code is not None else ''})"
    msg = _one_line(exc)
    return f"raised {type(exc).__name__}" + (f": {msg}" if msg else "")


def load_user_policy(path: Path, rest: str) -> UserPolicy:
    """The policy `rest` = 'Class[:k=v,...]' of the file `path`, built and guarded."""
    cls_name, _, params = rest.partition(":")
    cls_name = cls_name.strip()
    if not path.is_file():
        raise InstanceError(path, "policy", "file does not exist")
    if not cls_name:
        raise InstanceError(path, "policy", "give the class as path.py:ClassName (or path.py:ClassName:k=v,...)")
    kwargs = parse_kwargs(params, path)
    mod_spec = importlib.util.spec_from_file_location(f"etruck_user_policy_{path.stem}", path)
    if mod_spec is None or mod_spec.loader is None:
        raise InstanceError(path, "policy", "not a Python file")
    module = importlib.util.module_from_spec(mod_spec)
    try:
        mod_spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:  # user code: report, don't crash with a traceback
        raise InstanceError(path, "policy", f"could not import: {_reason(exc)}") from None
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise InstanceError(path, "policy", f"no class {cls_name!r} in the file")
    try:
        obj = cls(**kwargs)
    except (Exception, SystemExit) as exc:
        args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
        raise InstanceError(path, cls_name, f"{cls_name}({args}) {_reason(exc)}") from None
    if not (callable(getattr(obj, "act", None)) and callable(getattr(obj, "reset", None))):
        raise InstanceError(path, "policy", f"{cls_name} lacks act(decision) / reset(sim, seed)")
    return UserPolicy(obj, path, cls_name)


class UserPolicy:
    """A user's policy behind the guard; other attributes (`name`, `deviations`, …) are the user's."""

    def __init__(self, inner: Any, path: Path, cls_name: str):
        self.inner = inner
        self.path = path
        self.cls_name = cls_name
        self.name = getattr(inner, "name", cls_name)

    def reset(self, sim: Any, seed: int) -> None:
        try:
            self.inner.reset(sim, seed)
        except (Exception, SystemExit) as exc:
            raise InstanceError(self.path, f"{self.cls_name}.reset", f"{_reason(exc)} (scenario {seed})") from None

    def act(self, decision: Decision) -> int | tuple[str, float]:
        try:
            a = self.inner.act(decision)
        except (Exception, SystemExit) as exc:
            raise self._error(decision, _reason(exc)) from None
        if isinstance(a, tuple) and len(a) == 2 and a[0] == "charge":
            return self._charge(decision, a[1])
        if isinstance(a, bool) or not isinstance(a, numbers.Integral) or a not in decision.actions:
            raise self._error(decision, f"returned {_one_line(repr(a))[:80]}, not a feasible action "
                                        f"(feasible: {list(decision.actions)})")
        return int(a)

    def _charge(self, decision: Decision, hours: Any) -> tuple[str, float]:
        """A continuous charge ("charge", hours), as planners command: allowed where the listed
        charge actions are, for a finite positive duration."""
        sp = decision.sim.space
        ok = (isinstance(hours, numbers.Real) and not isinstance(hours, bool) and math.isfinite(hours)
              and hours > 0 and any(x >= sp.charge0 for x in decision.actions))
        if not ok:
            raise self._error(decision, f"returned ('charge', {_one_line(repr(hours))[:40]}): a charge must last a "
                                        "finite positive number of hours and is allowed only where the listed "
                                        f"charge actions are (feasible: {list(decision.actions)})")
        return ("charge", float(hours))

    def _error(self, decision: Decision, reason: str) -> InstanceError:
        sim = decision.sim
        i = decision.truck
        where = (f"decision {sim.steps + 1} of scenario {sim.seed}: truck {sim.instance.trucks[i].id} at "
                 f"{sim.instance.network.nodes[sim.node[i]]}, t = {sim.t:.2f} h")
        return InstanceError(self.path, f"{self.cls_name}.act", f"{reason} at {where}")

    def __getattr__(self, name: str) -> Any:
        inner = self.__dict__.get("inner")
        if inner is None:
            raise AttributeError(name)
        return getattr(inner, name)
