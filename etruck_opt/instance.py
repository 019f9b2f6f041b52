"""Instance and its parts (frozen dataclasses); JSON load / save with clear errors.

The JSON format is documented in docs/instance-format.md and its JSON Schema ships as
etruck_opt/schema/instance.schema.json. Structure (the schema) and meaning (nodes that exist,
battery bounds, reachable stops) are checked by etruck_opt.validate, the matrices by etruck_opt.network.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from .charging import ChargingCurve
from .network import Network, load_network_ref, network_from_json, synthetic
from .uncertainty import EnergyNoise, TravelNoise, Uncertainty, UnloadingNoise
from .util import atomic_write_text, read_json
from .validate import check_schema, check_semantics

FORMAT = "etruck-opt/instance"


@dataclass(frozen=True)
class Charger:
    """A charging station: its node, number of ports and charging curve."""

    node: str
    ports: int
    curve: ChargingCurve
    name: str = ""


@dataclass(frozen=True)
class Truck:
    """One truck: battery (kWh), start, deliveries in `order` (sequential or flexible), optional end and
    duration limit."""

    id: str
    battery_kwh: float
    min_energy_kwh: float
    initial_energy_kwh: float
    start: str
    deliveries: tuple[str, ...]
    order: str = "sequential"
    end: str | None = None
    max_duration_h: float | None = None


@dataclass(frozen=True)
class RewardWeights:
    """Reward per hour of time, per delivery and per failed truck."""

    time: float = 1.0
    delivery: float = 500.0
    failure: float = -1000.0


@dataclass(frozen=True)
class DecisionSettings:
    """The decision process: safety factor α, charge durations offered, chargers offered, reward, limits."""

    alpha: float = 1.2
    charge_durations_h: tuple[float, ...] = tuple(float(h) for h in range(1, 13))
    k_chg: int = 5
    detour_metric: str = "energy"
    require_reachable_charger: bool = True
    reward: RewardWeights = field(default_factory=RewardWeights)
    max_time_h: float = 200.0
    max_steps: int | None = None


@dataclass(frozen=True)
class Instance:
    """Everything known before the day starts. Immutable; use `dataclasses.replace` to vary."""

    name: str
    network: Network
    chargers: tuple[Charger, ...]
    trucks: tuple[Truck, ...]
    unloading_h: float = 0.2
    unloading_h_by_node: tuple[tuple[str, float], ...] = ()
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    decision: DecisionSettings = field(default_factory=DecisionSettings)
    network_path: str | None = None  # absolute path (or "synthetic:SEED") when referenced, not embedded
    deliveries_pool: tuple[str, ...] = ()
    fleet: tuple[tuple[str, Any], ...] = ()

    @cached_property
    def charger_index(self) -> dict[str, int]:
        """Charger node name → index in `chargers`."""
        return {c.node: k for k, c in enumerate(self.chargers)}

    def unloading_time_h(self, node: str) -> float:
        """Unloading time at `node` (its own value, else the default)."""
        return dict(self.unloading_h_by_node).get(node, self.unloading_h)

    @property
    def max_stops(self) -> int:
        """The most deliveries of any truck."""
        return max((len(t.deliveries) for t in self.trucks), default=0)

    @property
    def max_steps(self) -> int:
        """The decision-step limit of an episode (the setting, else 7.5 per truck and stop)."""
        if self.decision.max_steps is not None:
            return self.decision.max_steps
        return int(math.ceil(len(self.trucks) * max(self.max_stops, 1) * 7.5))

    def deterministic(self) -> "Instance":
        """The same instance with noise switched off."""
        return dataclasses.replace(self, uncertainty=dataclasses.replace(self.uncertainty, enabled=False))


# ---------------------------------------------------------------- JSON -> Instance

def load_instance(path: str | os.PathLike) -> Instance:
    """Read, validate and build an instance; raises InstanceError naming file, field and reason."""
    return instance_from_json(read_json(path), Path(path))


def instance_from_json(data: Any, source: str | os.PathLike = "<instance>") -> Instance:
    """Validate and build an instance from its JSON object; errors name `source`."""
    source = Path(source)
    check_schema(data, source)
    net_json = data["network"]
    network_path: str | None
    if "synthetic" in net_json:
        network = synthetic(int(net_json["synthetic"].get("seed", 0)))
        network_path = f"synthetic:{int(net_json['synthetic'].get('seed', 0))}"
    elif "path" in net_json:
        ref = Path(net_json["path"])
        if not ref.is_absolute():
            ref = source.resolve().parent / ref
        network = load_network_ref(ref, source)
        network_path = str(ref.resolve())
    else:
        network = network_from_json(net_json, source, "network")
        network_path = None
    unc = data.get("uncertainty", {})
    dec = data.get("decision", {})
    inst = Instance(
        name=data.get("name", source.stem),
        network=network,
        chargers=tuple(_charger(c) for c in data["chargers"]),
        trucks=tuple(_truck(t) for t in data["trucks"]),
        unloading_h=float(data.get("unloading_h", 0.2)),
        unloading_h_by_node=tuple((str(k), float(v)) for k, v in data.get("unloading_h_by_node", {}).items()),
        uncertainty=Uncertainty(
            enabled=unc.get("enabled", True),
            travel=_sub(TravelNoise, unc.get("travel", {})),
            energy=_sub(EnergyNoise, unc.get("energy", {})),
            unloading=_sub(UnloadingNoise, unc.get("unloading", {})),
        ),
        decision=_decision(dec),
        network_path=network_path,
        deliveries_pool=tuple(data.get("deliveries_pool", ())),
        fleet=tuple(sorted(data.get("fleet", {}).items())),
    )
    check_semantics(inst, source)
    return inst


def _tuplify(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_tuplify(x) for x in v)
    return v


def _sub(cls: type, d: dict) -> Any:
    return cls(**{k: _tuplify(v) for k, v in d.items()})


def _curve(c: dict) -> ChargingCurve:
    kind = c["type"]
    if kind == "cccv":
        return ChargingCurve("cccv", peak_kw=float(c.get("peak_kw", 50.0)), floor_kw=float(c.get("floor_kw", 25.0)),
                             efficiency=float(c.get("efficiency", 0.85)))
    if kind == "linear":
        return ChargingCurve("linear", power_kw=float(c.get("power_kw", 50.0)),
                             efficiency=float(c.get("efficiency", 1.0)))
    breakpoints = tuple((float(t), float(b)) for t, b in c.get("breakpoints", []))
    return ChargingCurve("piecewise_linear", breakpoints=breakpoints)


def _charger(c: dict) -> Charger:
    return Charger(node=c["node"], ports=int(c["ports"]), curve=_curve(c["curve"]), name=c.get("name", ""))


def _truck(t: dict) -> Truck:
    cap = float(t["battery_kwh"])
    return Truck(
        id=t["id"], battery_kwh=cap,
        min_energy_kwh=float(t.get("min_energy_kwh", 0.05 * cap)),
        initial_energy_kwh=float(t.get("initial_energy_kwh", cap)),
        start=t["start"], deliveries=tuple(t["deliveries"]), order=t.get("order", "sequential"),
        end=t.get("end"), max_duration_h=t.get("max_duration_h"),
    )


def _decision(d: dict) -> DecisionSettings:
    kw = {k: _tuplify(v) for k, v in d.items() if k != "reward"}
    for key in ("k_chg", "max_steps"):  # JSON Schema's "integer" admits 2.0
        if kw.get(key) is not None:
            kw[key] = int(kw[key])
    if "charge_durations_h" in kw:
        kw["charge_durations_h"] = tuple(float(h) for h in kw["charge_durations_h"])
    return DecisionSettings(reward=_sub(RewardWeights, d.get("reward", {})), **kw)


# ---------------------------------------------------------------- Instance -> JSON

def instance_to_json(inst: Instance, out_dir: str | os.PathLike | None = None) -> dict:
    """The JSON object of an instance; a referenced network stays a path relative to out_dir."""
    if inst.network_path is not None and inst.network_path.startswith("synthetic:"):
        network: dict = {"synthetic": {"seed": int(inst.network_path.split(":")[1])}}
    elif inst.network_path is not None:
        ref = inst.network_path
        if out_dir is not None:
            ref = os.path.relpath(inst.network_path, Path(out_dir).resolve())
        network = {"path": ref}
    else:
        network = inst.network.to_json()
    d = inst.decision
    return {
        "format": FORMAT, "version": 1, "name": inst.name, "network": network,
        "chargers": [{"node": c.node, "ports": c.ports, "curve": c.curve.to_json(),
                      **({"name": c.name} if c.name else {})} for c in inst.chargers],
        "trucks": [{"id": t.id, "battery_kwh": t.battery_kwh, "min_energy_kwh": t.min_energy_kwh,
                    "initial_energy_kwh": t.initial_energy_kwh, "start": t.start, "deliveries": list(t.deliveries),
                    "order": t.order, "end": t.end, "max_duration_h": t.max_duration_h} for t in inst.trucks],
        "unloading_h": inst.unloading_h,
        "unloading_h_by_node": dict(inst.unloading_h_by_node),
        "uncertainty": _plain(dataclasses.asdict(inst.uncertainty)),
        "decision": _plain(dataclasses.asdict(d)),
        **({"deliveries_pool": list(inst.deliveries_pool)} if inst.deliveries_pool else {}),
        **({"fleet": dict(inst.fleet)} if inst.fleet else {}),
    }


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def save_instance(inst: Instance, path: str | os.PathLike) -> None:
    """Write the instance as JSON atomically (temp file + rename)."""
    path = Path(path)
    atomic_write_text(path, json.dumps(instance_to_json(inst, path.parent), indent=1) + "\n")
