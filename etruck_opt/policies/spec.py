"""The text of a policy spec after 'name:': comma-separated options such as 'time_limit=5,noports'."""
from __future__ import annotations

import math
from typing import Any


def parse_options(arg: str | None) -> dict[str, str]:
    """'a=1,b=x,flag' → {'a': '1', 'b': 'x', 'flag': 'true'}; dashes in keys become underscores."""
    options: dict[str, str] = {}
    for part in (arg or "").split(","):
        part = part.strip()
        if not part:
            continue
        key, sep, value = part.partition("=")
        options[key.strip().replace("-", "_")] = value.strip() if sep else "true"
    return options


def truthy(value: Any) -> bool:
    """Whether an option value reads as on: 1, true, yes or on (any case)."""
    return str(value).strip().lower() in ("1", "true", "yes", "on")


def option_number(options: dict[str, str], key: str, default: float, *, integer: bool = False,
                  low: float | None = None, high: float | None = None, strict_low: bool = False) -> float:
    """Pop `key` from `options` as a finite number within its bounds; a bad value is an InstanceError
    naming the option (`milp:time_limit=abc`, `nan`, out of range)."""
    from ..errors import InstanceError

    text = options.pop(key, None)
    if text is None:
        return default
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise InstanceError("--policy", key, f"{key}={text!r} is not {kind}") from None
    if not math.isfinite(value):
        raise InstanceError("--policy", key, f"{key}={text!r} is not a finite number")
    if low is not None and (value <= low if strict_low else value < low):
        raise InstanceError("--policy", key, f"{key}={text} must be {'>' if strict_low else '≥'} {low:g}")
    if high is not None and value > high:
        raise InstanceError("--policy", key, f"{key}={text} must be ≤ {high:g}")
    return value
