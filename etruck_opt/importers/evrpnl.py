"""Importer for the E-VRP-NL benchmark (Montoya, Gueret, Mendoza, Villegas 2017).

The benchmark XML (see ``shared/benchmarks/evrpnl/instances/readme.txt``) gives coordinates in km,
speed in km/h, consumption in Wh/km, battery capacity in Wh and charging functions as breakpoints
(charging_time h, battery_level Wh) from an empty battery. :func:`read_evrpnl` reads one file into
an :class:`EvrpnlData` (energies converted to kWh); :func:`evrpnl_instance` builds an etruck-opt
instance dict with an embedded network, either with fixed routes (one truck per route) or as the
full problem (all customers in ``deliveries_pool``). :func:`read_bks` and :func:`read_bks_routes`
read the best-known-solution tables shipped with the benchmark.
"""
from __future__ import annotations

import csv
import math
import operator
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from etruck_opt.errors import InstanceError

__all__ = [
    "EvrpnlData",
    "read_evrpnl",
    "evrpnl_instance",
    "read_bks",
    "read_bks_routes",
]

DEPOT, CUSTOMER, STATION = 0, 1, 2
_MODES = ("sequential", "flexible")


@dataclass(frozen=True)
class EvrpnlData:
    """One E-VRP-NL instance, in etruck-opt units (h, km, kWh).

    ``node_ids``, ``node_types`` and ``coordinates`` are parallel tuples in XML order;
    ``cs_type`` maps each station node id to its station type ("slow", "normal", "fast");
    ``charging_functions`` maps each station type to breakpoints ``((t_h, level_kwh), ...)``
    starting at ``(0.0, 0.0)``; ``service_time_h`` maps each customer node id to its service time.
    ``source`` is the file the data was read from ("" when built by hand).
    """

    name: str
    node_ids: tuple[int, ...]
    node_types: tuple[int, ...]
    coordinates: tuple[tuple[float, float], ...]
    cs_type: dict[int, str]
    speed_kmh: float
    consumption_kwh_per_km: float
    battery_kwh: float
    max_travel_time_h: float
    charging_functions: dict[str, tuple[tuple[float, float], ...]]
    service_time_h: dict[int, float]
    source: str = ""

    @property
    def depot(self) -> int:
        """Id of the (single) depot node."""
        return next(i for i, t in zip(self.node_ids, self.node_types) if t == DEPOT)

    @property
    def customers(self) -> list[int]:
        """Customer node ids in XML order."""
        return [i for i, t in zip(self.node_ids, self.node_types) if t == CUSTOMER]

    @property
    def stations(self) -> list[int]:
        """Charging-station node ids in XML order."""
        return [i for i, t in zip(self.node_ids, self.node_types) if t == STATION]

    def distance_matrix(self) -> list[list[float]]:
        """Full double-precision Euclidean distances (km), rows/columns in ``node_ids`` order."""
        xy = self.coordinates
        return [[0.0 if a == b else math.hypot(xa - xb, ya - yb) for b, (xb, yb) in enumerate(xy)]
                for a, (xa, ya) in enumerate(xy)]


# ---------------------------------------------------------------------------------------------
# XML reading
# ---------------------------------------------------------------------------------------------

def _child(elem: ET.Element, tag: str, path: str, file: str) -> ET.Element:
    found = elem.find(tag)
    if found is None:
        raise InstanceError(file, f"{path}/{tag}" if path else tag, "missing tag")
    return found


def _text(elem: ET.Element, tag: str, path: str, file: str) -> str:
    found = _child(elem, tag, path, file)
    text = (found.text or "").strip()
    if not text:
        raise InstanceError(file, f"{path}/{tag}" if path else tag, "empty value")
    return text


def _number(text: str, field: str, file: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InstanceError(file, field, f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise InstanceError(file, field, f"not a finite number: {text!r}")
    return value


def _num_child(elem: ET.Element, tag: str, path: str, file: str) -> float:
    return _number(_text(elem, tag, path, file), f"{path}/{tag}", file)


def _int_attr(elem: ET.Element, attr: str, field: str, file: str) -> int:
    text = elem.get(attr)
    if text is None:
        raise InstanceError(file, f"{field}@{attr}", "missing attribute")
    try:
        return int(text.strip())
    except ValueError:
        raise InstanceError(file, f"{field}@{attr}", f"not an integer: {text!r}") from None


def _positive(value: float, field: str, file: str) -> float:
    if value <= 0:
        raise InstanceError(file, field, f"must be > 0, got {value!r}")
    return value


def _read_nodes(root: ET.Element, file: str):
    nodes_elem = _child(_child(root, "network", "", file), "nodes", "network", file)
    node_elems = nodes_elem.findall("node")
    if not node_elems:
        raise InstanceError(file, "network/nodes/node", "no nodes")
    ids: list[int] = []
    types: list[int] = []
    coords: list[tuple[float, float]] = []
    cs_type: dict[int, str] = {}
    seen: set[int] = set()
    for k, node in enumerate(node_elems, start=1):
        path = f"network/nodes/node[{k}]"
        nid = _int_attr(node, "id", path, file)
        ntype = _int_attr(node, "type", path, file)
        if nid in seen:
            raise InstanceError(file, f"{path}@id", f"duplicate node id {nid}")
        if ntype not in (DEPOT, CUSTOMER, STATION):
            raise InstanceError(file, f"{path}@type", f"unknown node type {ntype} (expected 0, 1 or 2)")
        seen.add(nid)
        x = _num_child(node, "cx", path, file)
        y = _num_child(node, "cy", path, file)
        if ntype == STATION:
            custom = _child(node, "custom", path, file)
            cs_type[nid] = _text(custom, "cs_type", f"{path}/custom", file)
        ids.append(nid)
        types.append(ntype)
        coords.append((x, y))
    n_depots = types.count(DEPOT)
    if n_depots != 1:
        raise InstanceError(file, "network/nodes/node@type", f"expected exactly one depot (type 0), found {n_depots}")
    return ids, types, coords, cs_type


def _read_function(func: ET.Element, path: str, file: str, battery_wh: float) -> tuple[tuple[float, float], ...]:
    points: list[tuple[float, float]] = []
    for k, bp in enumerate(func.findall("breakpoint"), start=1):
        bp_path = f"{path}/breakpoint[{k}]"
        t = _num_child(bp, "charging_time", bp_path, file)
        level = _num_child(bp, "battery_level", bp_path, file)
        points.append((t, level))
    if not points:
        raise InstanceError(file, f"{path}/breakpoint", "no breakpoints")
    if points[0] != (0.0, 0.0):
        if points[0][0] <= 0.0 or points[0][1] <= 0.0:
            raise InstanceError(file, f"{path}/breakpoint[1]",
                                f"first breakpoint must be (0, 0) or positive, got {points[0]}")
        points.insert(0, (0.0, 0.0))
    slopes: list[float] = []
    for (t0, b0), (t1, b1) in zip(points, points[1:]):
        if not (t1 > t0 and b1 > b0):
            raise InstanceError(file, path,
                                "breakpoints must be strictly increasing in charging_time and battery_level")
        slopes.append((b1 - b0) / (t1 - t0))
    for s0, s1 in zip(slopes, slopes[1:]):
        if s1 > s0 * (1.0 + 1e-12):
            raise InstanceError(file, path, "charging function is not concave")
    last = points[-1][1]
    if abs(last - battery_wh) > 1e-9 * battery_wh:
        raise InstanceError(file, path,
                            f"last battery_level {last:g} Wh differs from battery_capacity {battery_wh:g} Wh")
    return tuple((t, b / 1000.0) for t, b in points)


def read_evrpnl(path) -> EvrpnlData:
    """Read one E-VRP-NL XML file.

    Raises :class:`InstanceError` (file, XML field path, reason) for a missing or unreadable file,
    malformed XML, a missing tag, a non-numeric or non-positive value, or inconsistent data.
    """
    file = str(path)
    p = Path(path)
    if not p.is_file():
        raise InstanceError(file, "file", "no such file")
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise InstanceError(file, "xml", f"not well-formed XML: {exc}") from None
    except OSError as exc:
        raise InstanceError(file, "file", f"cannot read: {exc.strerror or exc}") from None
    if root.tag != "instance":
        raise InstanceError(file, root.tag, "root element must be <instance>")

    info = root.find("info")
    name_elem = info.find("name") if info is not None else None
    name = (name_elem.text or "").strip() if name_elem is not None else ""
    if not name:
        name = p.stem

    ids, types, coords, cs_type = _read_nodes(root, file)

    vp_path = "fleet/vehicle_profile"
    vp = _child(_child(root, "fleet", "", file), "vehicle_profile", "fleet", file)
    max_time = _positive(_num_child(vp, "max_travel_time", vp_path, file), f"{vp_path}/max_travel_time", file)
    speed = _positive(_num_child(vp, "speed_factor", vp_path, file), f"{vp_path}/speed_factor", file)
    custom_path = f"{vp_path}/custom"
    custom = _child(vp, "custom", vp_path, file)
    consumption_wh = _positive(_num_child(custom, "consumption_rate", custom_path, file),
                               f"{custom_path}/consumption_rate", file)
    battery_wh = _positive(_num_child(custom, "battery_capacity", custom_path, file),
                           f"{custom_path}/battery_capacity", file)

    cf_path = f"{custom_path}/charging_functions"
    cf_elem = _child(custom, "charging_functions", custom_path, file)
    functions: dict[str, tuple[tuple[float, float], ...]] = {}
    for k, func in enumerate(cf_elem.findall("function"), start=1):
        f_path = f"{cf_path}/function[{k}]"
        kind = (func.get("cs_type") or "").strip()
        if not kind:
            raise InstanceError(file, f"{f_path}@cs_type", "missing attribute")
        if kind in functions:
            raise InstanceError(file, f"{f_path}@cs_type", f"duplicate charging function for cs_type {kind!r}")
        functions[kind] = _read_function(func, f_path, file, battery_wh)
    for nid, kind in cs_type.items():
        if kind not in functions:
            k = ids.index(nid) + 1
            raise InstanceError(file, f"network/nodes/node[{k}]/custom/cs_type",
                                f"no charging function for cs_type {kind!r}")

    type_of = dict(zip(ids, types))
    service: dict[int, float] = {}
    requests = _child(root, "requests", "", file)
    for k, req in enumerate(requests.findall("request"), start=1):
        r_path = f"requests/request[{k}]"
        node = _int_attr(req, "node", r_path, file)
        if type_of.get(node) != CUSTOMER:
            raise InstanceError(file, f"{r_path}@node", f"node {node} is not a customer")
        if node in service:
            raise InstanceError(file, f"{r_path}@node", f"customer {node} has more than one request")
        st = _num_child(req, "service_time", r_path, file)
        if st < 0:
            raise InstanceError(file, f"{r_path}/service_time", f"must be >= 0, got {st!r}")
        service[node] = st
    for nid, t in zip(ids, types):
        if t == CUSTOMER and nid not in service:
            raise InstanceError(file, "requests/request", f"customer {nid} has no request")
    ordered_service = {nid: service[nid] for nid, t in zip(ids, types) if t == CUSTOMER}

    return EvrpnlData(
        name=name,
        node_ids=tuple(ids),
        node_types=tuple(types),
        coordinates=tuple(coords),
        cs_type=cs_type,
        speed_kmh=speed,
        consumption_kwh_per_km=consumption_wh / 1000.0,
        battery_kwh=battery_wh / 1000.0,
        max_travel_time_h=max_time,
        charging_functions=functions,
        service_time_h=ordered_service,
        source=file,
    )


# ---------------------------------------------------------------------------------------------
# Instance building
# ---------------------------------------------------------------------------------------------

def _check_routes(data: EvrpnlData, routes, file: str) -> list[list[int]]:
    customers = set(data.customers)
    seen: dict[int, int] = {}
    checked: list[list[int]] = []
    for k, route in enumerate(routes):
        out: list[int] = []
        for node in route:
            try:
                if isinstance(node, bool):
                    raise TypeError
                nid = operator.index(node)
            except TypeError:
                raise InstanceError(file, "route", f"route {k}: {node!r} is not an integer node id") from None
            if nid not in customers:
                raise InstanceError(file, "route", f"node {nid} is not a customer of {data.name}")
            if nid in seen:
                where = "twice in route" if seen[nid] == k else f"in routes {seen[nid]} and"
                raise InstanceError(file, "route", f"customer {nid} appears {where} {k}")
            seen[nid] = k
            out.append(nid)
        checked.append(out)
    return checked


def evrpnl_instance(data: EvrpnlData, routes: list[list[int]] | None, mode: str,
                    name: str | None = None) -> dict:
    """Build an etruck-opt instance dict (embedded network) from E-VRP-NL data.

    ``routes``: one truck ``R{k}`` per route, serving the route's customers (in order when
    ``mode == "sequential"``, as a set when ``"flexible"``), from and back to the depot.
    ``routes=None``: the full problem, no trucks, every customer in ``deliveries_pool`` and a
    ``fleet`` description with unlimited trucks.
    """
    file = data.source or data.name
    if mode not in _MODES:
        raise InstanceError(file, "order", f"mode must be 'sequential' or 'flexible', got {mode!r}")
    checked = None if routes is None else _check_routes(data, routes, file)

    names = [str(i) for i in data.node_ids]
    dist = data.distance_matrix()
    travel = [[d / data.speed_kmh for d in row] for row in dist]
    energy = [[d * data.consumption_kwh_per_km for d in row] for row in dist]
    depot = str(data.depot)
    n_trucks = 0 if checked is None else len(checked)
    ports = max(1, n_trucks)

    chargers = []
    for nid in data.stations:
        kind = data.cs_type[nid]
        chargers.append({
            "node": str(nid),
            "ports": ports,
            "curve": {"type": "piecewise_linear",
                      "breakpoints": [[float(t), float(b)] for t, b in data.charging_functions[kind]]},
            "name": kind,
        })

    trucks = []
    for k, route in enumerate(checked or []):
        trucks.append({
            "id": f"R{k}",
            "battery_kwh": data.battery_kwh,
            "min_energy_kwh": 0.0,
            "initial_energy_kwh": data.battery_kwh,
            "start": depot,
            "deliveries": [str(c) for c in route],
            "order": mode,
            "end": depot,
            "max_duration_h": data.max_travel_time_h,
        })

    instance = {
        "format": "etruck-opt/instance",
        "version": 1,
        "name": name if name is not None else data.name,
        "network": {
            "nodes": names,
            "travel_time_h": travel,
            "energy_kwh": energy,
            "coordinates": [[float(x), float(y)] for x, y in data.coordinates],
            "distance_km": dist,
        },
        "chargers": chargers,
        "trucks": trucks,
        "unloading_h": 0.0,
        "unloading_h_by_node": {str(c): float(t) for c, t in data.service_time_h.items()},
        "uncertainty": {"enabled": False},
        "decision": {"alpha": 1.0, "k_chg": len(data.stations), "require_reachable_charger": False},
    }
    if checked is None:
        instance["deliveries_pool"] = [str(c) for c in data.customers]
        instance["fleet"] = {
            "max_trucks": None,
            "start": depot,
            "end": depot,
            "max_duration_h": data.max_travel_time_h,
            "battery_kwh": data.battery_kwh,
            "min_energy_kwh": 0.0,
        }
    return instance


# ---------------------------------------------------------------------------------------------
# Best-known solutions
# ---------------------------------------------------------------------------------------------

def _csv_rows(directory, filename: str, required: tuple[str, ...]):
    p = Path(directory)
    if p.is_dir():
        p = p / filename
    file = str(p)
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            missing = [c for c in required if c not in header]
            if missing:
                raise InstanceError(file, missing[0], "missing column")
            rows = list(reader)
    except FileNotFoundError:
        raise InstanceError(file, "file", "no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InstanceError(file, "file", f"cannot read: {exc}") from None
    return file, rows


def _csv_float(row: dict, col: str, line: int, file: str) -> float:
    return _number((row.get(col) or "").strip(), f"line {line}/{col}", file)


def _csv_int(row: dict, col: str, line: int, file: str) -> int:
    text = (row.get(col) or "").strip()
    try:
        return int(text)
    except ValueError:
        raise InstanceError(file, f"line {line}/{col}", f"not an integer: {text!r}") from None


def read_bks(directory) -> dict[str, float]:
    """``bks.csv`` in ``directory`` (or the csv path itself): instance name -> bks_total_hours."""
    file, rows = _csv_rows(directory, "bks.csv", ("instance", "bks_total_hours"))
    out: dict[str, float] = {}
    for line, row in enumerate(rows, start=2):
        inst = (row.get("instance") or "").strip()
        if not inst:
            raise InstanceError(file, f"line {line}/instance", "empty value")
        out[inst] = _csv_float(row, "bks_total_hours", line, file)
    return out


_ROUTE_FLOATS = ("drive_h", "charge_h", "obj_h", "service_h")
_ROUTE_INTS = ("route", "n_charges")


def read_bks_routes(directory) -> list[dict]:
    """Rows of ``bks_routes.csv`` in ``directory`` (or the csv path itself), in file order.

    Each row: ``instance`` (str), ``route`` (int), ``customers`` (list[int], visiting order),
    ``drive_h``, ``charge_h``, ``obj_h``, ``service_h`` (float), ``n_charges`` (int); any other
    column is kept as a string.
    """
    required = ("instance", "customers") + _ROUTE_FLOATS
    file, rows = _csv_rows(directory, "bks_routes.csv", required)
    out: list[dict] = []
    for line, row in enumerate(rows, start=2):
        rec: dict = {k: (v.strip() if isinstance(v, str) else v) for k, v in row.items() if k is not None}
        if not rec.get("instance"):
            raise InstanceError(file, f"line {line}/instance", "empty value")
        try:
            rec["customers"] = [int(tok) for tok in (row.get("customers") or "").split()]
        except ValueError:
            raise InstanceError(file, f"line {line}/customers",
                                f"not a list of integers: {row.get('customers')!r}") from None
        for col in _ROUTE_FLOATS:
            rec[col] = _csv_float(row, col, line, file)
        for col in _ROUTE_INTS:
            if col in row:
                rec[col] = _csv_int(row, col, line, file)
        out.append(rec)
    return out
