"""Build an instance in Python, in the manner of PyVRP's `Model`: add depots, customers, chargers,
trucks and edges (or coordinates), then `data()` gives the validated `Instance` and `solve()` plans it.

Without explicit edges, distances are great-circle km × `road_factor` between (lat, lon) points and
times are distance ÷ `speed_kmh`; energy is kWh/km × km. The instance format holds one energy matrix
for every truck, so all trucks (and the pool's fleet) must share one kWh/km; explicit `energy_kwh`
on an edge overrides it (hills).
"""
from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from .charging import ChargingCurve
from .errors import InstanceError, SolverError
from .instance import FORMAT, DecisionSettings, Instance, instance_from_json
from .uncertainty import Uncertainty

if TYPE_CHECKING:
    import pandas as pd

    from .plan import Plan

EARTH_RADIUS_KM = 6371.0088  # mean Earth radius (IUGG)
KINDS = ("depot", "customer", "charger")
DEFAULT_MIN_SOC = 0.05


@dataclass(frozen=True)
class Node:
    """A place of the model: its id, kind (depot, customer, charger) and optional (lat, lon) in degrees."""

    id: str
    kind: str
    lat: float | None = None
    lon: float | None = None
    service_h: float | None = None  # customers: unloading time (None = the model's unloading_h)
    ports: int = 0  # chargers
    curve: ChargingCurve | dict | None = None  # chargers: a curve or its JSON object
    name: str = ""


@dataclass(frozen=True)
class TruckSpec:
    """A truck as added: battery, kWh/km, its deliveries (in order when sequential), start, end, limits."""

    id: str
    battery_kwh: float
    kwh_per_km: float | None
    deliveries: tuple[str, ...]
    order: str
    start: str | None
    end: str | None
    min_energy_kwh: float
    initial_energy_kwh: float
    max_duration_h: float | None


@dataclass(frozen=True)
class FleetSpec:
    """The vehicles that serve the delivery pool (customers no truck was given): one type, up to
    `max_trucks` of them (None = as many as the planner needs)."""

    battery_kwh: float
    kwh_per_km: float | None
    max_trucks: int | None
    start: str | None
    end: str | None
    min_energy_kwh: float
    initial_energy_kwh: float
    max_duration_h: float | None


def great_circle_km(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Pairwise great-circle distances (km, haversine) between points given in degrees."""
    p, q = np.radians(np.asarray(lat, float)), np.radians(np.asarray(lon, float))
    dp = p[:, None] - p[None, :]
    dq = q[:, None] - q[None, :]
    a = np.sin(dp / 2) ** 2 + np.cos(p)[:, None] * np.cos(p)[None, :] * np.sin(dq / 2) ** 2
    return 2.0 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def cccv_curve(power_kw: float, efficiency: float = 0.85) -> ChargingCurve:
    """The paper's CCCV shape scaled to a charger of `power_kw`: peak = power, floor = power / 2."""
    return ChargingCurve("cccv", peak_kw=float(power_kw), floor_kw=float(power_kw) / 2.0, efficiency=float(efficiency))


class Model:
    """An instance under construction; `data()` returns the validated `Instance`, `solve()` a `Result`.

    Nodes, trucks and edges are named by their ids (every `add_*` returns the id). Errors are
    `InstanceError`s naming the model, the field and the reason.
    """

    def __init__(self, name: str = "model", *, speed_kmh: float = 60.0, road_factor: float = 1.3,
                 unloading_h: float = 0.2, uncertainty: bool | Uncertainty = True,
                 decision: DecisionSettings | None = None):
        self.name = str(name)
        self.source = f"Model({self.name!r})"
        self.speed_kmh = self._positive(speed_kmh, "speed_kmh")
        self.road_factor = self._number(road_factor, "road_factor")
        if self.road_factor < 1.0:
            raise InstanceError(self.source, "road_factor",
                                f"must be ≥ 1 (road km per great-circle km), got {road_factor}")
        self.unloading_h = self._nonneg(unloading_h, "unloading_h")
        if not isinstance(uncertainty, Uncertainty):
            uncertainty = Uncertainty(enabled=bool(uncertainty))
        self.uncertainty = uncertainty
        self.decision = decision or DecisionSettings()
        self.nodes: dict[str, Node] = {}
        self.trucks: dict[str, TruckSpec] = {}
        self.fleet: FleetSpec | None = None
        self.edges: dict[tuple[str, str], dict[str, float]] = {}
        self.matrices: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ checks of single values
    def _number(self, v: Any, field: str) -> float:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise InstanceError(self.source, field, f"must be a finite number, got {v!r}")
        return float(v)

    def _positive(self, v: Any, field: str) -> float:
        x = self._number(v, field)
        if x <= 0:
            raise InstanceError(self.source, field, f"must be > 0, got {v!r}")
        return x

    def _nonneg(self, v: Any, field: str) -> float:
        x = self._number(v, field)
        if x < 0:
            raise InstanceError(self.source, field, f"must be ≥ 0, got {v!r}")
        return x

    def _soc(self, v: Any, field: str) -> float:
        x = self._nonneg(v, field)
        if x > 1.0:
            raise InstanceError(self.source, field, f"must be a fraction in [0, 1], got {v!r}")
        return x

    # ------------------------------------------------------------------ nodes
    def _add_node(self, node: Node) -> str:
        f = f"nodes[{node.id!r}]"
        if not isinstance(node.id, str) or not node.id:
            raise InstanceError(self.source, "nodes", f"a node id must be a non-empty string, got {node.id!r}")
        if node.id in self.nodes:
            raise InstanceError(self.source, f"{f}.id", f"a second node named {node.id!r}")
        if (node.lat is None) != (node.lon is None):
            raise InstanceError(self.source, f"{f}.lat", "give both lat and lon, or neither")
        if node.lat is not None:
            lat, lon = self._number(node.lat, f"{f}.lat"), self._number(node.lon, f"{f}.lon")
            if not -90.0 <= lat <= 90.0:
                raise InstanceError(self.source, f"{f}.lat", f"must be degrees in [-90, 90], got {node.lat!r}")
            if not -180.0 <= lon <= 180.0:
                raise InstanceError(self.source, f"{f}.lon", f"must be degrees in [-180, 180], got {node.lon!r}")
            node = dataclasses.replace(node, lat=lat, lon=lon)
        self.nodes[node.id] = node
        return node.id

    def add_depot(self, id: str, lat: float | None = None, lon: float | None = None) -> str:
        """A depot (where trucks start by default)."""
        return self._add_node(Node(id, "depot", lat, lon))

    def add_customer(self, id: str, lat: float | None = None, lon: float | None = None, *,
                     service_h: float | None = None) -> str:
        """A delivery point; `service_h` its unloading time (default: the model's `unloading_h`)."""
        if service_h is not None:
            service_h = self._nonneg(service_h, f"nodes[{id!r}].service_h")
        return self._add_node(Node(id, "customer", lat, lon, service_h=service_h))

    def add_charger(self, id: str, lat: float | None = None, lon: float | None = None, *, ports: int = 1,
                    power_kw: float | None = None, curve: ChargingCurve | dict | None = None, name: str = "") -> str:
        """A charging station with `ports` ports; its curve is `curve` (a ChargingCurve or its JSON
        object) or the paper's CCCV shape at `power_kw` (`cccv_curve`)."""
        f = f"nodes[{id!r}]"
        if isinstance(ports, bool) or not isinstance(ports, numbers.Integral) or ports < 1:
            raise InstanceError(self.source, f"{f}.ports", f"must be an integer ≥ 1, got {ports!r}")
        if (curve is None) == (power_kw is None):
            raise InstanceError(self.source, f"{f}.curve", "give either power_kw or curve")
        if curve is None:
            curve = cccv_curve(self._positive(power_kw, f"{f}.power_kw"))
        elif isinstance(curve, dict):
            curve = json.loads(json.dumps(curve))  # checked with the instance (schema and semantics)
        elif not isinstance(curve, ChargingCurve):
            raise InstanceError(self.source, f"{f}.curve", "must be a ChargingCurve or its JSON object")
        return self._add_node(Node(id, "charger", lat, lon, ports=int(ports), curve=curve, name=str(name)))

    # ------------------------------------------------------------------ vehicles
    def _energies(self, field: str, battery_kwh: float, min_soc: float | None, initial_soc: float | None,
                  min_energy_kwh: float | None, initial_energy_kwh: float | None) -> tuple[float, float]:
        if min_soc is not None and min_energy_kwh is not None:
            raise InstanceError(self.source, f"{field}.min_soc", "give min_soc or min_energy_kwh, not both")
        if initial_soc is not None and initial_energy_kwh is not None:
            raise InstanceError(self.source, f"{field}.initial_soc", "give initial_soc or initial_energy_kwh, not both")
        if min_energy_kwh is not None:
            bmin = self._nonneg(min_energy_kwh, f"{field}.min_energy_kwh")
        else:
            bmin = battery_kwh * (DEFAULT_MIN_SOC if min_soc is None else self._soc(min_soc, f"{field}.min_soc"))
        if initial_energy_kwh is not None:
            b0 = self._nonneg(initial_energy_kwh, f"{field}.initial_energy_kwh")
        else:
            b0 = battery_kwh * (1.0 if initial_soc is None else self._soc(initial_soc, f"{field}.initial_soc"))
        return bmin, b0

    def add_truck(self, id: str, *, battery_kwh: float, kwh_per_km: float | None = None,
                  deliveries: Sequence[str] = (), order: str = "sequential", start: str | None = None,
                  end: str | None = None, min_soc: float | None = None, initial_soc: float | None = None,
                  min_energy_kwh: float | None = None, initial_energy_kwh: float | None = None,
                  max_duration_h: float | None = None) -> str:
        """A truck serving `deliveries` (in that order when `order='sequential'`, in any order when
        'flexible'); `start` defaults to the only depot, `end` None means the route ends at its last
        delivery. Minimum and initial energy as SoC fractions (default 5 % and 100 %) or in kWh."""
        f = f"trucks[{id!r}]"
        if not isinstance(id, str) or not id:
            raise InstanceError(self.source, "trucks", f"a truck id must be a non-empty string, got {id!r}")
        if id in self.trucks:
            raise InstanceError(self.source, f"{f}.id", f"a second truck named {id!r}")
        if order not in ("sequential", "flexible"):
            raise InstanceError(self.source, f"{f}.order", f"must be 'sequential' or 'flexible', got {order!r}")
        if isinstance(deliveries, str):
            raise InstanceError(self.source, f"{f}.deliveries", "must be a list of customer ids, not one string")
        cap = self._positive(battery_kwh, f"{f}.battery_kwh")
        rate = None if kwh_per_km is None else self._positive(kwh_per_km, f"{f}.kwh_per_km")
        bmin, b0 = self._energies(f, cap, min_soc, initial_soc, min_energy_kwh, initial_energy_kwh)
        dmax = None if max_duration_h is None else self._positive(max_duration_h, f"{f}.max_duration_h")
        self.trucks[id] = TruckSpec(id, cap, rate, tuple(deliveries), order, start, end, bmin, b0, dmax)
        return id

    def set_fleet(self, *, battery_kwh: float, kwh_per_km: float | None = None, max_trucks: int | None = None,
                  start: str | None = None, end: str | None = None, min_soc: float | None = None,
                  initial_soc: float | None = None, min_energy_kwh: float | None = None,
                  initial_energy_kwh: float | None = None, max_duration_h: float | None = None) -> None:
        """The vehicles of the delivery pool: every customer that no truck lists is pooled, and the
        planners route up to `max_trucks` such vehicles (named V0, V1, … in plans)."""
        if max_trucks is not None and (isinstance(max_trucks, bool) or not isinstance(max_trucks, int)
                                       or max_trucks < 1):
            raise InstanceError(self.source, "fleet.max_trucks", f"must be an integer ≥ 1 or None, got {max_trucks!r}")
        cap = self._positive(battery_kwh, "fleet.battery_kwh")
        rate = None if kwh_per_km is None else self._positive(kwh_per_km, "fleet.kwh_per_km")
        bmin, b0 = self._energies("fleet", cap, min_soc, initial_soc, min_energy_kwh, initial_energy_kwh)
        dmax = None if max_duration_h is None else self._positive(max_duration_h, "fleet.max_duration_h")
        self.fleet = FleetSpec(cap, rate, max_trucks, start, end, bmin, b0, dmax)

    # ------------------------------------------------------------------ roads
    def add_edge(self, frm: str, to: str, *, time_h: float | None = None, distance_km: float | None = None,
                 energy_kwh: float | None = None) -> None:
        """The road frm → to (directed); what is given overrides the matrices and the coordinates.
        A distance alone gives time = distance ÷ speed and energy = kWh/km × distance."""
        f = f"edges[{frm!r} → {to!r}]"
        if frm == to:
            raise InstanceError(self.source, f, "an edge joins two different nodes")
        vals: dict[str, float] = {}
        if time_h is not None:
            vals["time_h"] = self._positive(time_h, f"{f}.time_h")
        if distance_km is not None:
            vals["distance_km"] = self._nonneg(distance_km, f"{f}.distance_km")
        if energy_kwh is not None:
            vals["energy_kwh"] = self._number(energy_kwh, f"{f}.energy_kwh")  # may be negative (downhill)
        if not vals:
            raise InstanceError(self.source, f, "give time_h, distance_km or energy_kwh")
        self.edges[(frm, to)] = {**self.edges.get((frm, to), {}), **vals}

    def set_matrices(self, *, time_h: Any = None, distance_km: Any = None, energy_kwh: Any = None) -> None:
        """Full matrices over the nodes in the order they were added (row = from, column = to; NaN =
        no road), e.g. an OSRM / Valhalla table converted to h and km; edges override them."""
        n = len(self.nodes)
        for key, m in (("time_h", time_h), ("distance_km", distance_km), ("energy_kwh", energy_kwh)):
            if m is None:
                continue
            a = np.array(m, dtype=float)
            if a.shape != (n, n):
                raise InstanceError(self.source, f"matrices.{key}",
                                    f"must be {n}×{n} (the nodes added so far), got shape {a.shape}")
            if np.isinf(a).any():
                raise InstanceError(self.source, f"matrices.{key}", "has an infinite entry (use NaN for no road)")
            if np.nan_to_num(np.diag(a), nan=0.0).any():
                raise InstanceError(self.source, f"matrices.{key}", "diagonal entries must be 0 (or NaN)")
            self.matrices[key] = a

    # ------------------------------------------------------------------ assembly
    def great_circle_matrix(self) -> np.ndarray:
        """Road km between the nodes added so far: great-circle km × `road_factor` (all need lat, lon)."""
        missing = [nd.id for nd in self.nodes.values() if nd.lat is None]
        if missing:
            raise InstanceError(self.source, f"nodes[{missing[0]!r}].lat", "no coordinates for great-circle distances")
        lat = np.array([nd.lat for nd in self.nodes.values()])
        lon = np.array([nd.lon for nd in self.nodes.values()])
        return great_circle_km(lat, lon) * self.road_factor

    def kwh_per_km(self) -> float | None:
        """The kWh/km shared by the trucks and the fleet (None if none gives one); differing values are an error."""
        rates = [(f"trucks[{t.id!r}]", t.kwh_per_km) for t in self.trucks.values() if t.kwh_per_km is not None]
        if self.fleet is not None and self.fleet.kwh_per_km is not None:
            rates.append(("fleet", self.fleet.kwh_per_km))
        for field, r in rates[1:]:
            if r != rates[0][1]:
                raise InstanceError(self.source, f"{field}.kwh_per_km",
                                    f"{r:g} differs from {rates[0][1]:g} of {rates[0][0]}: the instance format holds "
                                    "one energy matrix for every truck, so all trucks must share one kWh/km "
                                    "(build one instance per truck type, or use the largest value: conservative)")
        return rates[0][1] if rates else None

    def _network(self) -> dict:
        ids = list(self.nodes)
        n = len(ids)
        idx = {v: k for k, v in enumerate(ids)}
        for (u, v) in self.edges:
            for end in (u, v):
                if end not in idx:
                    raise InstanceError(self.source, f"edges[{u!r} → {v!r}]", f"{end!r} is not a node of the model")
        nan = np.full((n, n), np.nan)
        dist = self.matrices.get("distance_km", nan).copy()
        time = self.matrices.get("time_h", nan).copy()
        energy = self.matrices.get("energy_kwh", nan).copy()
        has_coords = all(nd.lat is not None for nd in self.nodes.values())
        if has_coords and "distance_km" not in self.matrices:
            dist = self.great_circle_matrix()
        for a in (dist, time, energy):
            np.fill_diagonal(a, 0.0)
        for (u, v), vals in self.edges.items():
            i, j = idx[u], idx[v]
            for k, x in vals.items():
                {"time_h": time, "distance_km": dist, "energy_kwh": energy}[k][i, j] = x
        derived_time = np.isnan(time) & ~np.isnan(dist)
        time[derived_time] = dist[derived_time] / self.speed_kmh
        rate = self.kwh_per_km()
        need_energy = np.isnan(energy) & ~np.isnan(dist)
        if need_energy.any():
            if rate is None:
                i, j = map(int, np.argwhere(need_energy)[0])
                raise InstanceError(self.source, f"edges[{ids[i]!r} → {ids[j]!r}].energy_kwh",
                                    "unknown: give the trucks' kwh_per_km, or energy_kwh on every edge")
            energy[need_energy] = rate * dist[need_energy]
        off = ~np.eye(n, dtype=bool)
        for a, b, what in ((time, energy, "energy_kwh"), (energy, time, "time_h")):
            bad = off & ~np.isnan(a) & np.isnan(b)
            if bad.any():
                i, j = map(int, np.argwhere(bad)[0])
                raise InstanceError(self.source, f"edges[{ids[i]!r} → {ids[j]!r}].{what}",
                                    "unknown while the other quantity of this road is given (give distance_km, "
                                    "or both time_h and energy_kwh)")
        zero = off & (time <= 0)
        if zero.any():
            i, j = map(int, np.argwhere(zero)[0])
            why = " (the two places coincide: merge them or give the edge a time)" if dist[i, j] == 0 else ""
            raise InstanceError(self.source, f"edges[{ids[i]!r} → {ids[j]!r}].time_h", f"must be > 0{why}")

        def rows(a: np.ndarray) -> list:
            return [[None if math.isnan(x) else float(x) for x in r] for r in a.tolist()]

        out: dict[str, Any] = {"nodes": ids, "travel_time_h": rows(time), "energy_kwh": rows(energy)}
        if (~np.isnan(dist[off])).any():
            out["distance_km"] = rows(dist)
        if has_coords:
            out["coordinates"] = [[nd.lon, nd.lat] for nd in self.nodes.values()]
        return out

    def _start(self, start: str | None, field: str) -> str:
        if start is not None:
            return start
        depots = [nd.id for nd in self.nodes.values() if nd.kind == "depot"]
        if len(depots) != 1:
            raise InstanceError(self.source, f"{field}.start", f"not given, and the model has {len(depots)} depots "
                                "(the default start is the only depot)")
        return depots[0]

    def _check_node(self, name: Any, field: str, kinds: Iterable[str] = KINDS) -> None:
        nd = self.nodes.get(name) if isinstance(name, str) else None
        if nd is None:
            raise InstanceError(self.source, field, f"{name!r} is not a node of the model")
        kinds = tuple(kinds)
        if nd.kind not in kinds:
            raise InstanceError(self.source, field, f"{name!r} is a {nd.kind}, not a {' or '.join(kinds)}")

    def to_json(self) -> dict:
        """The instance's JSON object (embedded network), as `etruck validate` reads it."""
        if not self.nodes:
            raise InstanceError(self.source, "nodes", "the model has no nodes")
        assigned: dict[str, str] = {}
        trucks = []
        for t in self.trucks.values():
            f = f"trucks[{t.id!r}]"
            start = self._start(t.start, f)
            self._check_node(start, f"{f}.start")
            if t.end is not None:
                self._check_node(t.end, f"{f}.end")
            for j, d in enumerate(t.deliveries):
                self._check_node(d, f"{f}.deliveries[{j}]", ("customer",))
                if d in assigned:
                    raise InstanceError(self.source, f"{f}.deliveries[{j}]",
                                        f"customer {d!r} is already a delivery of truck {assigned[d]!r}")
                assigned[d] = t.id
            trucks.append({"id": t.id, "battery_kwh": t.battery_kwh, "min_energy_kwh": t.min_energy_kwh,
                           "initial_energy_kwh": t.initial_energy_kwh, "start": start,
                           "deliveries": list(t.deliveries), "order": t.order, "end": t.end,
                           "max_duration_h": t.max_duration_h})
        pool = [nd.id for nd in self.nodes.values() if nd.kind == "customer" and nd.id not in assigned]
        if pool and self.fleet is None:
            raise InstanceError(self.source, f"nodes[{pool[0]!r}]",
                                f"customer {pool[0]!r} is a delivery of no truck and there is no fleet for a "
                                "delivery pool: list it in a truck's deliveries, or call set_fleet(...)")
        chargers = [{"node": nd.id, "ports": nd.ports,
                     "curve": nd.curve.to_json() if isinstance(nd.curve, ChargingCurve) else nd.curve,
                     **({"name": nd.name} if nd.name else {})} for nd in self.nodes.values() if nd.kind == "charger"]
        d: dict[str, Any] = {
            "format": FORMAT, "version": 1, "name": self.name, "network": self._network(),
            "chargers": chargers, "trucks": trucks, "unloading_h": self.unloading_h,
            "unloading_h_by_node": {nd.id: nd.service_h for nd in self.nodes.values() if nd.service_h is not None},
            "uncertainty": _plain(self.uncertainty), "decision": _plain(self.decision),
        }
        if pool:
            fl = self.fleet
            start = self._start(fl.start, "fleet")
            self._check_node(start, "fleet.start")
            if fl.end is not None:
                self._check_node(fl.end, "fleet.end")
            for key, lo, hi in (("min_energy_kwh", 0.0, fl.battery_kwh), ("initial_energy_kwh", fl.min_energy_kwh,
                                                                          fl.battery_kwh)):
                v = getattr(fl, key)
                if not lo <= v <= hi or (key == "min_energy_kwh" and v >= hi):
                    raise InstanceError(self.source, f"fleet.{key}", f"{v:g} must lie in [{lo:g}, {hi:g}"
                                        + (")" if key == "min_energy_kwh" else "]"))
            d["deliveries_pool"] = pool
            d["fleet"] = {"max_trucks": fl.max_trucks, "start": start, "end": fl.end, "battery_kwh": fl.battery_kwh,
                          "min_energy_kwh": fl.min_energy_kwh, "initial_energy_kwh": fl.initial_energy_kwh,
                          "max_duration_h": fl.max_duration_h}
        return d

    def data(self) -> Instance:
        """The validated instance (the same checks as `etruck validate`)."""
        return instance_from_json(self.to_json(), self.source)

    def solve(self, method: str = "nn2opt+", *, time_limit: float = 10.0, **options: Any) -> "Result":
        """Plan the instance with `method` (see `etruck_opt.solvers.method_names()`) within
        `time_limit` seconds; `options` go to `solve_instance` (mode, seed, polish, …)."""
        from .solvers.registry import solve_instance

        inst = self.data()
        return Result(solve_instance(inst, method, time_limit=time_limit, **options), inst)


def _plain(obj: Any) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(obj)))


# ---------------------------------------------------------------------- solve results

@dataclass(frozen=True)
class Stop:
    """One arrival of a route: where, when (h since t = 0), the battery on arrival and at departure,
    and what the truck does there (deliver, charge after `wait_h` of queueing, or nothing)."""

    node: str
    arrive_h: float
    depart_h: float
    energy_in_kwh: float
    energy_out_kwh: float
    delivery: bool = False
    charge_h: float = 0.0
    wait_h: float = 0.0

    @property
    def charged_kwh(self) -> float:
        """Energy bought here (0 unless the truck charges)."""
        return self.energy_out_kwh - self.energy_in_kwh if self.charge_h > 0 else 0.0


@dataclass(frozen=True)
class Route:
    """A truck's planned route: its stops in order, starting with its start at t = 0."""

    truck: str
    stops: tuple[Stop, ...]

    @property
    def deliveries(self) -> tuple[str, ...]:
        """The delivered customers, in visiting order."""
        return tuple(s.node for s in self.stops if s.delivery)

    @property
    def charges(self) -> tuple[Stop, ...]:
        """The stops where the truck charges."""
        return tuple(s for s in self.stops if s.charge_h > 0)

    @property
    def finish_h(self) -> float:
        """When the route ends (h since t = 0)."""
        return self.stops[-1].depart_h if self.stops else 0.0


def _routes(plan: "Plan", inst: Instance) -> tuple[Route, ...]:
    caps = {t.id: (t.start, t.initial_energy_kwh) for t in inst.trucks}
    fleet = dict(inst.fleet)
    out = []
    for r in plan.routes:
        start, b0 = caps.get(r.truck, (fleet.get("start"), fleet.get("initial_energy_kwh")))
        stops: list[Stop] = [Stop(str(start), 0.0, 0.0, float(b0 or 0.0), float(b0 or 0.0))]
        for s in r.steps:
            last = stops[-1]
            if s.kind == "drive":
                stops.append(Stop(s.node, s.time_h, s.time_h, s.energy_after_kwh, s.energy_after_kwh))
            elif s.kind == "charge":
                stops[-1] = dataclasses.replace(last, depart_h=s.time_h, energy_out_kwh=s.energy_after_kwh,
                                                charge_h=last.charge_h + s.hours, wait_h=last.wait_h + s.wait_h)
            else:
                stops[-1] = dataclasses.replace(last, depart_h=s.time_h, delivery=True)
        out.append(Route(r.truck, tuple(stops)))
    return tuple(out)


@dataclass(frozen=True)
class Result:
    """A plan of a `Model`'s instance: status, predicted cost (hours) and routes; `str()` reads aloud."""

    plan: "Plan"
    instance: Instance

    def is_feasible(self) -> bool:
        """The planner found routes that serve every delivery (status optimal or feasible)."""
        return self.plan.status in ("optimal", "feasible") and self.plan.has_routes

    def cost(self) -> float:
        """The plan's predicted total hours (driving + charging + waiting + unloading, noise off);
        inf when there is no feasible plan."""
        if not self.is_feasible() or self.plan.objective is None:
            return math.inf
        return float(self.plan.objective)

    @property
    def routes(self) -> tuple[Route, ...]:
        """One route per truck that drives (pool vehicles are named V0, V1, …)."""
        return _routes(self.plan, self.instance)

    def simulate(self, scenarios: int = 20, seed: int = 0) -> "pd.DataFrame":
        """Follow the plan in the stochastic simulator over `scenarios` seeds (seed, seed + 1, …);
        one row of metrics per scenario. Pooled deliveries become trucks of the plan's routes."""
        import pandas as pd

        from .plan import PlanFollower
        from .sim.engine import Simulator
        from .sim.runner import run_episode
        from .solvers.heuristics.routes import assign_routes

        if not self.is_feasible():
            raise SolverError(f"no feasible plan to simulate ({self.plan.status}: {self.plan.reason or 'no routes'})",
                              "status", "plan")
        inst = assign_routes(self.instance, self.plan) if self.instance.deliveries_pool else self.instance
        sim = Simulator(inst)
        follower = PlanFollower(self.plan)
        rows = [{"scenario": s, **run_episode(sim, follower, s).row()} for s in range(seed, seed + scenarios)]
        return pd.DataFrame(rows)

    def __str__(self) -> str:
        p = self.plan
        head = f"{p.method} on {self.instance.name}: {p.status}"
        if not self.is_feasible():
            return head + (f" ({p.reason})" if p.reason else "") + f", {p.runtime_s:.1f} s"
        tot = p.predicted_totals()
        head += (f", cost {self.cost():.2f} h = drive {tot['routing_time_h']:.2f} + charge {tot['charging_time_h']:.2f}"
                 f" + wait {tot['waiting_time_h']:.2f} + unload {tot['unloading_time_h']:.2f} (predicted, noise off),"
                 f" {p.runtime_s:.1f} s")
        start = {t.id: t.initial_energy_kwh for t in self.instance.trucks}
        pool_b0 = dict(self.instance.fleet).get("initial_energy_kwh")
        initial = {r.truck: start.get(r.truck, pool_b0) for r in p.routes}
        return head + "\n" + p.routes_text({k: v for k, v in initial.items() if v is not None})
