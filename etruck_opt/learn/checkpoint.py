"""Policy checkpoints: one torch file (tensors and plain data only) plus a JSON card beside it.

`load_checkpoint` uses `torch.load(weights_only=True)`, so a checkpoint can never run code. A file
that is missing, truncated or not ours, or that was trained for another observation layout, gives
an `InstanceError` naming the file, the field and the reason (the CLI prints it as one line).
"""
from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import torch

from ..errors import InstanceError
from ..util import atomic_write_bytes, atomic_write_text

FORMAT = "etruck-opt/policy-checkpoint"
VERSION = 1
METHODS = ("graphppo", "ppo", "maskppo")


def card_path(path: str | os.PathLike) -> Path:
    """The JSON card beside a checkpoint: models/x.pt → models/x.json."""
    return Path(path).with_suffix(".json")


def save_checkpoint(path: str | os.PathLike, payload: dict, card: dict | None = None) -> None:
    """Write `payload` (method, layout, state dicts, training state) atomically; the card beside it."""
    if payload.get("method") not in METHODS:
        raise ValueError(f"payload method must be one of {METHODS}")
    data = {"format": FORMAT, "version": VERSION, **payload}
    buf = io.BytesIO()
    torch.save(data, buf)
    atomic_write_bytes(path, buf.getvalue())
    if card is not None:
        atomic_write_text(card_path(path), json.dumps(card, indent=2, default=_jsonable) + "\n")


def load_checkpoint(path: str | os.PathLike, method: str | None = None, layout: dict | None = None) -> dict:
    """Read and check a checkpoint. `method`: the method it must hold; `layout`: the observation
    layout the caller will feed it (compared entry by entry)."""
    p = Path(path)
    if not p.is_file():
        raise InstanceError(p, "checkpoint", "file does not exist")
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # truncated, not a torch file, or holding objects other than data
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InstanceError(p, "checkpoint", f"corrupted or not a policy checkpoint ({reason[:160]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InstanceError(p, "checkpoint", f"not an etruck-opt policy checkpoint (no format {FORMAT!r})")
    if data.get("version") != VERSION:
        raise InstanceError(p, "version", f"checkpoint version {data.get('version')!r}, this code reads {VERSION}")
    for key in ("method", "layout", "model"):
        if key not in data:
            raise InstanceError(p, key, "missing from the checkpoint")
    if method is not None and data["method"] != method:
        raise InstanceError(p, "method", f"holds a {data['method']} policy, not {method}")
    if layout is not None:
        check_layout(p, data["layout"], layout)
    return data


def check_layout(path: Any, have: dict, want: dict) -> None:
    """InstanceError if the checkpoint's observation layout differs from the one in use."""
    for key in sorted(set(have) | set(want)):
        if have.get(key) != want.get(key):
            raise InstanceError(path, f"layout.{key}", f"the checkpoint was trained for {have.get(key)!r}, "
                                                       f"this observation has {want.get(key)!r} (incompatible layout)")


def read_card(path: str | os.PathLike) -> dict | None:
    """The card of a checkpoint, or None if absent or unreadable."""
    try:
        return json.loads(card_path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def load_state(module: torch.nn.Module, state: dict, path: Any) -> None:
    """load_state_dict with a user error (not a traceback) when the shapes do not fit."""
    try:
        module.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InstanceError(path, "model", f"weights do not fit the network ({first[:160]})") from None


def _jsonable(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    if isinstance(x, (set, tuple)):
        return list(x)
    return str(x)
