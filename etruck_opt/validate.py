"""Checks of instance and network files: structure against the shipped JSON Schema, then meaning
(nodes exist, batteries are consistent, every stop is reachable). Each failure is one
InstanceError naming file, field and reason."""
from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path
from typing import Any

from .errors import InstanceError

SCHEMA_PATH = Path(__file__).with_name("schema") / "instance.schema.json"
HOURS_OF_DAY = "must be [start, end] hours of day with 0 ≤ start ≤ end ≤ 24"


def check_schema(data: Any, source: Any, definition: str | None = None) -> None:
    """Validate against the shipped schema (or one of its $defs, e.g. 'network')."""
    import jsonschema

    if definition is None:
        schema = _schema()
    else:  # matrices are checked (faster, with their own messages) by network_from_json
        defs = dict(_schema()["$defs"])
        node = json.loads(json.dumps(defs[definition]))
        for key in ("travel_time_h", "energy_kwh", "distance_km"):
            if key in node.get("properties", {}):
                node["properties"][key] = {"type": "array"}
        defs[definition] = node
        schema = {"$defs": defs, "$ref": f"#/$defs/{definition}"}
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(data))
    if error is not None:
        field = _field(error.absolute_path)
        if definition is not None:
            field = definition if field == "(top level)" else f"{definition}.{field}"
        raise InstanceError(source, field, _reason(error)) from None


@cache
def _schema() -> dict:
    return json.loads(SCHEMA_PATH.read_text())


def _field(path: Any) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "(top level)"


def _reason(error: Any) -> str:
    msg = error.message
    if len(msg) > 160:
        msg = msg[:157] + "..."
    if error.validator == "oneOf" and list(error.absolute_path) == ["network"]:
        return "must be {\"path\": ...} or an embedded network with nodes, travel_time_h and energy_kwh"
    return msg


def check_semantics(inst: Any, source: Any) -> None:
    """Check what the schema cannot: node names, battery bounds, reachable stops, curves, noise ranges."""
    net = inst.network
    idx = net.index
    if not inst.trucks and not inst.deliveries_pool:
        raise InstanceError(source, "trucks", "no trucks and no pooled deliveries: there is nothing to plan")

    def node(name: str, field: str) -> int:
        if name not in idx:
            raise InstanceError(source, field, f"{name!r} is not a node of the network")
        return idx[name]

    seen: set[str] = set()
    for k, c in enumerate(inst.chargers):
        f = f"chargers[{k}]"
        node(c.node, f"{f}.node")
        if c.node in seen:
            raise InstanceError(source, f"{f}.node", f"a second charger at node {c.node!r}")
        seen.add(c.node)
        _check_curve(c.curve, source, f"{f}.curve")
    chargers = seen

    ids: set[str] = set()
    for k, t in enumerate(inst.trucks):
        f = f"trucks[{k}]"
        if t.id in ids:
            raise InstanceError(source, f"{f}.id", f"truck id {t.id!r} appears twice")
        ids.add(t.id)
        if not 0.0 <= t.min_energy_kwh < t.battery_kwh:
            raise InstanceError(source, f"{f}.min_energy_kwh", "must be ≥ 0 and below battery_kwh")
        if not t.min_energy_kwh <= t.initial_energy_kwh <= t.battery_kwh:
            raise InstanceError(source, f"{f}.initial_energy_kwh", "must lie between min_energy_kwh and battery_kwh")
        s = node(t.start, f"{f}.start")
        stops = [node(d, f"{f}.deliveries[{j}]") for j, d in enumerate(t.deliveries)]
        for j, d in enumerate(t.deliveries):
            if d in chargers:
                raise InstanceError(source, f"{f}.deliveries[{j}]", f"{d!r} is a charger, not a delivery point")
        if len(set(t.deliveries)) != len(t.deliveries):
            raise InstanceError(source, f"{f}.deliveries", "a delivery appears twice")
        e = node(t.end, f"{f}.end") if t.end is not None else None
        legs = _legs(t.order, s, stops, e)
        for u, v in legs:
            if math.isnan(net.time_h[u, v]):
                raise InstanceError(source, f"{f}.deliveries",
                                    f"no edge {net.nodes[u]!r} → {net.nodes[v]!r}: stop unreachable")
        for c in inst.chargers:
            if c.curve.kind == "piecewise_linear" and abs(c.curve.breakpoints[-1][1] - t.battery_kwh) > 1e-6:
                raise InstanceError(source, f"{f}.battery_kwh",
                                    f"{t.battery_kwh} differs from the last breakpoint level of the curve "
                                    f"at {c.node!r}")

    for k, (n, _) in enumerate(inst.unloading_h_by_node):
        node(n, f"unloading_h_by_node.{n}")
    for j, d in enumerate(inst.deliveries_pool):
        node(d, f"deliveries_pool[{j}]")

    dec = inst.decision
    hs = dec.charge_durations_h
    if list(hs) != sorted(set(hs)):
        raise InstanceError(source, "decision.charge_durations_h", "must be strictly increasing")
    u = inst.uncertainty
    for f, (a, b) in (("uncertainty.travel.clip", u.travel.clip), ("uncertainty.energy.clip", u.energy.clip),
                      ("uncertainty.unloading.clip", u.unloading.clip)):
        if not 0.0 <= a <= b:
            raise InstanceError(source, f, "must be [low, high] with 0 ≤ low ≤ high")
    for k, (a, b) in enumerate(u.travel.rush_windows_h):
        if not 0.0 <= a <= b <= 24.0:
            raise InstanceError(source, f"uncertainty.travel.rush_windows_h[{k}]", HOURS_OF_DAY)
    a, b = u.unloading.business_hours_h
    if not 0.0 <= a <= b <= 24.0:
        raise InstanceError(source, "uncertainty.unloading.business_hours_h", HOURS_OF_DAY)
    if not u.travel.clip[0] <= 1.0 <= u.travel.clip[1]:
        raise InstanceError(source, "uncertainty.travel.clip", "must contain 1 (the nominal time)")


def _legs(order: str, s: int, stops: list[int], e: int | None) -> list[tuple[int, int]]:
    if order == "sequential":
        seq = [s, *stops] + ([e] if e is not None else [])
        return [(a, b) for a, b in zip(seq, seq[1:]) if a != b]
    pts = [s, *stops]
    legs = [(a, b) for a in pts for b in stops if a != b]
    if e is not None:
        legs += [(a, e) for a in (stops or [s]) if a != e]
    return legs


def _check_curve(c: Any, source: Any, f: str) -> None:
    if c.kind == "cccv":
        if c.floor_kw > c.peak_kw:
            raise InstanceError(source, f"{f}.floor_kw", "must not exceed peak_kw")
        return
    if c.kind != "piecewise_linear":
        return
    pts = c.breakpoints
    if len(pts) < 2:
        raise InstanceError(source, f"{f}.breakpoints", "a piecewise_linear curve needs at least two breakpoints")
    if pts[0] != (0.0, 0.0):
        raise InstanceError(source, f"{f}.breakpoints", "must start at [0, 0] (empty battery at time 0)")
    slopes = []
    for (t0, b0), (t1, b1) in zip(pts, pts[1:]):
        if not (t1 > t0 and b1 > b0):
            raise InstanceError(source, f"{f}.breakpoints", "time and level must both increase strictly")
        slopes.append((b1 - b0) / (t1 - t0))
    if any(s1 > s0 * (1 + 1e-9) for s0, s1 in zip(slopes, slopes[1:])):
        raise InstanceError(source, f"{f}.breakpoints", "must be concave (charging rate may not increase)")
