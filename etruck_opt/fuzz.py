"""Seeded mutations of a valid instance file, for robustness checks: every mutant must be either
accepted or refused with one clear line (exit 2), never a traceback or a hang."""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

VALUES: tuple[Any, ...] = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, 1e300, 0, 0.0, -1, -1e-9, 2 ** 70,
                           "abc", "", True, False, None, [], {}, [[1, 2], [3]], {"a": 1}, 1e9)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        idx = range(len(node)) if len(node) <= 6 else sorted({0, 1, len(node) // 2, len(node) - 1})
        for i in idx:
            out += _paths(node[i], prefix + (i,))
    return out


def _set(root: Any, path: tuple, value: Any, delete: bool = False) -> Any:
    if not path:
        return value
    node = root
    for p in path[:-1]:
        node = node[p]
    if delete and isinstance(node, dict):
        node.pop(path[-1], None)
    elif delete and isinstance(node, list):
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return root


def mutate(data: Any, rng: random.Random) -> bytes:
    """One mutant of the JSON document `data`, as the bytes of a file."""
    doc = json.loads(json.dumps(data))
    kind = rng.random()
    if kind < 0.08:  # damage the text itself
        text = json.dumps(doc)
        how = rng.randrange(5)
        if how == 0:
            return text[: rng.randrange(len(text))].encode()
        if how == 1:
            return text.encode("utf-16")
        if how == 2:
            return text.replace('"', "'", 1).encode()
        if how == 3:
            return ("[" * 100_000 + "]" * 100_000).encode()
        return text.replace("T0", "T\xe9", 1).encode("latin-1")
    paths = [p for p in _paths(doc) if p]
    path = rng.choice(paths)
    if kind < 0.2:
        _set(doc, path, None, delete=True)
    elif kind < 0.3 and isinstance(_get(doc, path), list):
        lst = _get(doc, path)
        if lst:
            lst.append(lst[rng.randrange(len(lst))])
    else:
        _set(doc, path, rng.choice(VALUES))
    return json.dumps(doc, allow_nan=True).encode()


def _get(root: Any, path: tuple) -> Any:
    for p in path:
        root = root[p]
    return root


def base_document() -> dict:
    """A small valid instance (embedded 6-node network, two curve types, noise on) to mutate."""
    names = ["s", "a", "b", "c", "k1", "k2"]
    xs = [0.0, 3.0, 6.0, 9.0, 4.0, 7.0]
    time = [[0.1 * abs(u - v) for v in xs] for u in xs]
    energy = [[12.0 * abs(u - v) for v in xs] for u in xs]
    return {
        "format": "etruck-opt/instance", "version": 1, "name": "fuzz-base",
        "network": {"nodes": names, "travel_time_h": time, "energy_kwh": energy},
        "chargers": [
            {"node": "k1", "ports": 1, "curve": {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.9}},
            {"node": "k2", "ports": 2, "curve": {"type": "piecewise_linear",
                                                 "breakpoints": [[0, 0], [0.5, 60.0], [1.0, 90.0], [1.5, 100.0]]}}],
        "trucks": [
            {"id": "T0", "battery_kwh": 100.0, "min_energy_kwh": 5.0, "initial_energy_kwh": 90.0, "start": "s",
             "deliveries": ["a", "b"], "order": "sequential", "end": "s", "max_duration_h": 30.0},
            {"id": "T1", "battery_kwh": 100.0, "min_energy_kwh": 0.0, "initial_energy_kwh": 80.0, "start": "s",
             "deliveries": ["c", "b", "a"], "order": "flexible", "end": None, "max_duration_h": None}],
        "unloading_h": 0.2, "unloading_h_by_node": {"a": 0.3},
        "uncertainty": {"enabled": True,
                        "travel": {"cv": 0.15, "rush_multiplier": 2.0, "sigma_cap_h": 1.0, "clip": [0.85, 2.5],
                                   "rush_windows_h": [[7.0, 9.0], [17.0, 19.0]]},
                        "energy": {"traffic_coupling": 0.5, "noise_cv": 0.05, "clip": [0.9, 1.2]},
                        "unloading": {"enabled": True, "cv": 0.2, "business_multiplier": 1.5,
                                      "business_hours_h": [9.0, 17.0], "std_cap_h": 0.25, "clip": [0.75, 1.5],
                                      "floor_h": 0.1}},
        "decision": {"alpha": 1.2, "charge_durations_h": [0.5, 1.0, 2.0], "k_chg": 2, "detour_metric": "energy",
                     "require_reachable_charger": True, "reward": {"time": 1.0, "delivery": 500.0, "failure": -1000.0},
                     "max_time_h": 200.0, "max_steps": None}}


@dataclass
class FuzzReport:
    """What a fuzzing run saw: mutants tried, accepted, refused, and each defect (mutant, what)."""

    tried: int = 0
    accepted: int = 0
    refused: int = 0
    defects: list[tuple[int, str]] = field(default_factory=list)


class _Hang(BaseException):
    pass


def _on_alarm(*_: Any) -> None:
    raise _Hang()


def run_mutants(n: int, seed: int, folder: str | os.PathLike, per_mutant_s: int = 20,
                simulate: bool = True) -> FuzzReport:
    """Write `n` seeded mutants of `base_document()` into `folder` and run `etruck validate` (and, for
    the accepted ones, a one-scenario `etruck simulate`) on each, in this process. A defect is a
    traceback, an exit code other than 0/2, a refusal that is not exactly one line, or a hang."""
    from .cli import main

    rng = random.Random(seed)
    doc = base_document()
    report = FuzzReport()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    try:
        for i in range(n):
            path = Path(folder) / f"mutant{i}.json"
            path.write_bytes(mutate(doc, rng))
            report.tried += 1
            err = io.StringIO()
            signal.alarm(per_mutant_s)
            try:
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    rc = main(["validate", str(path)])
                    if rc == 0 and simulate:
                        rc = main(["simulate", str(path), "--policy", "heuristic+", "--scenarios", "1", "--json"])
                lines = err.getvalue().strip().splitlines()
                if rc == 0:
                    report.accepted += 1
                elif rc == 2 and len(lines) == 1:
                    report.refused += 1
                else:
                    report.defects.append((i, f"exit {rc}, {len(lines)} stderr lines: {err.getvalue()[:200]!r}"))
            except _Hang:
                report.defects.append((i, f"no answer within {per_mutant_s} s"))
            except BaseException as exc:  # noqa: BLE001 - every escape is the defect we look for
                report.defects.append((i, f"{type(exc).__name__}: {str(exc)[:200]}"))
            finally:
                signal.alarm(0)
    finally:
        signal.signal(signal.SIGALRM, old)
    return report
