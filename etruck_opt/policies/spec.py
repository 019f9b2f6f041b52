"""The text of a policy spec after 'name:': comma-separated options such as 'time_limit=5,noports'."""
from __future__ import annotations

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
