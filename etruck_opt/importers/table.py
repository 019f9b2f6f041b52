"""Importer for a fleet given as tables: NODES.csv (depots, customers, chargers), TRUCKS.csv, and
optionally duration (h) and distance (km) matrices as OSRM / Valhalla tables export them.

Rows are numbered as a spreadsheet shows them (the header is row 1); every bad cell is one
InstanceError `FILE: row R, column C: reason`. The instance is assembled by `etruck_opt.builder.Model`
(great-circle × road factor and distance ÷ speed where no matrix is given; energy = kWh/km × km).
Customers with no `truck` form the delivery pool, served by the trucks that have no customers.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..builder import DEFAULT_MIN_SOC, KINDS, Model
from ..errors import InstanceError

NODE_COLUMNS = ("id", "kind", "lat", "lon", "service_h", "ports", "power_kw", "truck", "order")
TRUCK_COLUMNS = ("id", "battery_kwh", "kwh_per_km", "min_soc", "initial_soc", "start", "end", "max_duration_h")
MAX_TRIP_H = 200.0  # the default episode limit: a longer trip is almost surely in seconds
MAX_TRIP_KM = 40075.0  # Earth's circumference: a longer trip is almost surely in metres
POOL_ALIKE = ("battery_kwh", "min_soc", "initial_soc", "start", "end", "max_duration_h")


@dataclass(frozen=True)
class Row:
    """One data row of a table: its spreadsheet row number and its cells (stripped; '' when empty)."""

    number: int
    cells: dict[str, str]

    def get(self, column: str) -> str:
        """The cell of `column` ('' if empty or absent)."""
        return self.cells.get(column, "")


@dataclass(frozen=True)
class Table:
    """A CSV file read as rows under named columns."""

    file: str
    columns: tuple[str, ...]
    rows: tuple[Row, ...]

    def error(self, row: Row, column: str, reason: str) -> InstanceError:
        """The one-line error of a bad cell."""
        return InstanceError(self.file, f"row {row.number}, column {column}", reason)


def read_table(path: str | Path, required: tuple[str, ...], known: tuple[str, ...]) -> Table:
    """Read a CSV (UTF-8, an Excel BOM allowed) with a header; unknown or missing columns and rows
    with more cells than the header are errors; blank rows are skipped."""
    file = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise InstanceError(file, "row 1", "the file is empty (expected a header row)")
            columns = tuple(h.strip().lower() for h in header)
            for k, c in enumerate(columns):
                if c not in known:
                    raise InstanceError(file, f"row 1, column {k + 1}",
                                        f"unknown column {header[k].strip()!r} (known: {', '.join(known)})")
                if c in columns[:k]:
                    raise InstanceError(file, f"row 1, column {k + 1}", f"column {c!r} appears twice")
            for c in required:
                if c not in columns:
                    raise InstanceError(file, f"row 1, column {c}", "missing (the header must name "
                                        + ", ".join(required) + ")")
            rows = []
            for cells in reader:
                number = reader.line_num
                if not any(x.strip() for x in cells):
                    continue
                if len(cells) > len(columns):
                    raise InstanceError(file, f"row {number}, column {len(columns) + 1}",
                                        f"{len(cells)} cells but the header has {len(columns)} columns")
                rows.append(Row(number, {c: x.strip() for c, x in zip(columns, cells)}))
    except FileNotFoundError:
        raise InstanceError(file, "(file)", "no such file") from None
    except IsADirectoryError:
        raise InstanceError(file, "(file)", "is a directory, not a CSV file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InstanceError(file, "(file)", f"cannot read: {exc}") from None
    return Table(file, columns, tuple(rows))


def _float(t: Table, row: Row, col: str, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False) -> float | None:
    """The number in a cell (None if empty), within [lo, hi] (open ends as told)."""
    text = row.get(col)
    if text == "":
        return None
    try:
        x = float(text)
    except ValueError:
        raise t.error(row, col, f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise t.error(row, col, f"{text!r} is not a finite number")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise t.error(row, col, f"{text} must be {'>' if lo_open else '≥'} {lo:g}")
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise t.error(row, col, f"{text} must be {'<' if hi_open else '≤'} {hi:g}")
    return x


def _int(t: Table, row: Row, col: str, lo: int) -> int | None:
    text = row.get(col)
    if text == "":
        return None
    try:
        f = float(text)
    except ValueError:
        f = math.nan
    if not (math.isfinite(f) and f.is_integer()):  # "2" and "2.0" (spreadsheet exports) are integers
        raise t.error(row, col, f"{text!r} is not an integer")
    x = int(f)
    if x < lo:
        raise t.error(row, col, f"{text} must be ≥ {lo}")
    return x


def _required(t: Table, row: Row, col: str, value: Any, why: str = "") -> Any:
    if value is None or value == "":
        raise t.error(row, col, "empty" + (f" ({why})" if why else ""))
    return value


def _only_for(t: Table, row: Row, kind: str, cols: tuple[str, ...], allowed: str) -> None:
    for col in cols:
        if row.get(col) != "":
            raise t.error(row, col, f"only {allowed} have a {col} (this row is a {kind})")


@dataclass(frozen=True)
class Matrix:
    """A square table over the node ids: values (NaN = no road) and the cell names for errors."""

    file: str
    values: np.ndarray
    row_numbers: tuple[int, ...]  # spreadsheet row of each node's row (NODES.csv order)
    column_names: tuple[str, ...]  # how errors name each node's column


def read_matrix(path: str | Path, ids: list[str], what: str, unit: str, limit: float) -> Matrix:
    """A matrix CSV, either labelled (a header row of node ids, each row starting with its node id, in
    any order) or bare (one row of numbers per node, in NODES.csv order). Empty, 'null' or 'nan' cells
    are no road; the diagonal must be 0 or empty; values must be ≥ 0 and below `limit`."""
    file = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            lines = [(reader.line_num, [x.strip() for x in cells]) for cells in reader if any(x.strip() for x in cells)]
    except FileNotFoundError:
        raise InstanceError(file, "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InstanceError(file, "(file)", f"cannot read: {exc}") from None
    n = len(ids)
    if not lines:
        raise InstanceError(file, "row 1", "the file is empty")
    pos = {v: k for k, v in enumerate(ids)}
    first = lines[0][1]
    corner = len(first) == n + 1
    labelled = corner or (len(first) == n and set(first) == set(ids))
    if labelled:
        head = first[1:] if corner else first
        order = []
        for k, name in enumerate(head):
            if name not in pos:
                raise InstanceError(file, f"row {lines[0][0]}, column {k + 1 + corner}",
                                    f"{name!r} is not an id of the nodes table")
            if name in head[:k]:
                raise InstanceError(file, f"row {lines[0][0]}, column {k + 1 + corner}", f"{name!r} appears twice")
            order.append(pos[name])
        missing = [v for v in ids if v not in head]
        if missing:
            raise InstanceError(file, f"row {lines[0][0]}", f"no column for node {missing[0]!r}")
        body = lines[1:]
        cols = [0] * n
        for k, j in enumerate(order):
            cols[j] = k + 1
        col_names = tuple(ids)
    else:
        body = lines
        cols = list(range(n))
        col_names = tuple(f"{k + 1}" for k in range(n))
    values = np.full((n, n), np.nan)
    row_of: dict[int, int] = {}
    for number, cells in body:
        if labelled:
            name = cells[0]
            if name not in pos:
                raise InstanceError(file, f"row {number}, column 1", f"{name!r} is not an id of the nodes table")
            i = pos[name]
            if i in row_of:
                raise InstanceError(file, f"row {number}, column 1", f"a second row for {name!r} (row {row_of[i]})")
        else:
            i = len(row_of)
            if i >= n:
                raise InstanceError(file, f"row {number}", f"more rows than the {n} nodes")
        row_of[i] = number
        width = n + 1 if labelled else n
        if len(cells) != width:
            raise InstanceError(file, f"row {number}", f"{len(cells)} cells, expected {width}"
                                + (" (the node id, then one per node)" if labelled else " (one per node)"))
        for j in range(n):
            text = cells[cols[j]]
            where = f"row {number}, column {col_names[j]}"
            if text.lower() in ("", "null", "nan", "none"):
                continue
            try:
                x = float(text)
            except ValueError:
                raise InstanceError(file, where, f"{text!r} is not a number") from None
            if not math.isfinite(x) or x < 0:
                raise InstanceError(file, where, f"{text} must be a finite {what} ≥ 0 (empty = no road)")
            if i == j and x != 0:
                raise InstanceError(file, where, f"the diagonal ({ids[i]} to itself) must be 0 or empty")
            if x > limit:
                raise InstanceError(file, where, f"{text} {unit} is implausibly long: is the table in "
                                    + ("seconds (divide by 3600)?" if unit == "h" else "metres (divide by 1000)?"))
            values[i, j] = x
    if len(row_of) < n:
        missing = next(v for k, v in enumerate(ids) if k not in row_of)
        raise InstanceError(file, "(rows)", f"no row for node {missing!r} ({len(row_of)} rows for {n} nodes)")
    np.fill_diagonal(values, 0.0)
    rows = tuple(row_of[i] for i in range(n))
    return Matrix(file, values, rows, tuple(f"column {c}" for c in col_names))


def table_model(nodes_csv: str | Path, trucks_csv: str | Path, *, durations_h: str | Path | None = None,
                distances_km: str | Path | None = None, speed_kmh: float = 60.0, road_factor: float = 1.3,
                name: str = "table") -> Model:
    """The `Model` of the tables: nodes in NODES.csv order, trucks in TRUCKS.csv order, the pool's
    fleet from the trucks without customers; matrices replace great-circle distances / derived times."""
    if not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise InstanceError("--speed-kmh", "speed_kmh", f"must be > 0, got {speed_kmh}")
    if not (math.isfinite(road_factor) and road_factor >= 1):
        raise InstanceError("--road-factor", "road_factor", f"must be ≥ 1, got {road_factor}")
    both = durations_h is not None and distances_km is not None
    nodes = read_table(nodes_csv, ("id", "kind") if both else ("id", "kind", "lat", "lon"), NODE_COLUMNS)
    trucks = read_table(trucks_csv, ("id", "battery_kwh", "kwh_per_km"), TRUCK_COLUMNS)
    if not nodes.rows:
        raise InstanceError(nodes.file, "row 2", "no nodes (one row per depot, customer and charger)")
    if not trucks.rows:
        raise InstanceError(trucks.file, "row 2", "no trucks (one row per truck)")

    model = Model(name, speed_kmh=speed_kmh, road_factor=road_factor)
    model.source = f"{nodes.file} + {trucks.file}"  # what the instance's own checks name
    node_row: dict[str, Row] = {}
    assigned: dict[str, list[tuple[int | None, Row]]] = {}
    pool: list[Row] = []
    truck_ids: dict[str, Row] = {}
    for row in trucks.rows:
        tid = _required(trucks, row, "id", row.get("id"))
        if tid in truck_ids:
            raise trucks.error(row, "id", f"{tid!r} is also the id of row {truck_ids[tid].number}")
        truck_ids[tid] = row
    seen_place: dict[tuple[float, float], Row] = {}
    for row in nodes.rows:
        nid = _required(nodes, row, "id", row.get("id"))
        if nid in node_row:
            raise nodes.error(row, "id", f"{nid!r} is also the id of row {node_row[nid].number}")
        kind = _required(nodes, row, "kind", row.get("kind").lower(), "depot, customer or charger")
        if kind not in KINDS:
            raise nodes.error(row, "kind", f"{row.get('kind')!r}: must be depot, customer or charger")
        lat = _float(nodes, row, "lat", -90.0, 90.0)
        lon = _float(nodes, row, "lon", -180.0, 180.0)
        if (lat is None) != (lon is None):
            raise nodes.error(row, "lon" if lon is None else "lat", "empty while the other coordinate is given")
        if lat is None and not both:
            raise nodes.error(row, "lat", "empty: needed for great-circle distances (or give both "
                              "--durations-h and --distances-km)")
        if lat is not None and durations_h is None and distances_km is None:
            other = seen_place.get((lat, lon))
            if other is not None:
                raise nodes.error(row, "lat", f"the same place as row {other.number} ({other.get('id')}): a trip "
                                  "between them would take 0 h (merge them: a depot with a charger is one charger "
                                  "row, named as the trucks' start and end; or give --durations-h)")
            seen_place[(lat, lon)] = row
        node_row[nid] = row
        if kind == "customer":
            _only_for(nodes, row, kind, ("ports", "power_kw"), "chargers")
            model.add_customer(nid, lat, lon, service_h=_float(nodes, row, "service_h", 0.0))
            truck = row.get("truck")
            order = _int(nodes, row, "order", 0)
            if truck == "":
                if order is not None:
                    raise nodes.error(row, "order", "given for a customer with no truck (the pool has no order)")
                pool.append(row)
            elif truck not in truck_ids:
                raise nodes.error(row, "truck", f"{truck!r} is not an id of {trucks.file}")
            else:
                assigned.setdefault(truck, []).append((order, row))
            continue
        _only_for(nodes, row, kind, ("service_h", "truck", "order"), "customers")
        if kind == "depot":
            _only_for(nodes, row, kind, ("ports", "power_kw"), "chargers")
            model.add_depot(nid, lat, lon)
        else:
            ports = _required(nodes, row, "ports", _int(nodes, row, "ports", 1), "a charger's number of ports")
            power = _required(nodes, row, "power_kw", _float(nodes, row, "power_kw", 0.0, lo_open=True),
                              "a charger's power in kW")
            model.add_charger(nid, lat, lon, ports=ports, power_kw=power)

    ids = list(node_row)
    depots = [r.get("id") for r in nodes.rows if r.get("kind").lower() == "depot"]
    specs = _trucks(trucks, node_row, depots, nodes.file)
    rate_row = trucks.rows[0]
    for row in trucks.rows[1:]:
        if specs[row.get("id")]["kwh_per_km"] != specs[rate_row.get("id")]["kwh_per_km"]:
            raise trucks.error(row, "kwh_per_km",
                               f"{row.get('kwh_per_km')} differs from {rate_row.get('kwh_per_km')} (row "
                               f"{rate_row.number}): the instance format holds one energy matrix for every truck; "
                               "import one table per kWh/km, or give all trucks the largest value (conservative)")
    idle = [r for r in trucks.rows if r.get("id") not in assigned]
    for row in trucks.rows:
        tid = row.get("id")
        s = specs[tid]
        if pool and tid not in assigned:
            continue  # serves the pool
        stops = assigned.get(tid, [])
        given = [o is not None for o, _ in stops]
        if any(given) and not all(given):
            r = next(r for o, r in stops if o is None)
            raise nodes.error(r, "order", f"empty while other customers of truck {tid!r} have one (give every "
                              "customer of a truck an order → sequential, or none → flexible)")
        if all(given) and stops:
            by: dict[int, Row] = {}
            for o, r in stops:
                if o in by:
                    raise nodes.error(r, "order", f"{o} is also the order of row {by[o].number} for truck {tid!r}")
                by[o] = r
            stops = sorted(stops, key=lambda x: x[0])
        model.add_truck(tid, deliveries=[r.get("id") for _, r in stops],
                        order="flexible" if stops and not all(given) else "sequential", **s)
    if pool:
        if not idle:
            raise nodes.error(pool[0], "truck", f"empty (the delivery pool), but every truck of {trucks.file} has "
                              "customers: give this customer a truck, or add a truck with no customers to serve "
                              "the pool")
        ref = idle[0]
        for row in idle[1:]:
            for col in POOL_ALIKE:
                if specs[row.get("id")][col] != specs[ref.get("id")][col]:
                    raise trucks.error(row, col, f"{row.get(col) or 'empty'} differs from {ref.get(col) or 'empty'} "
                                       f"(row {ref.number}): the trucks without customers serve the pool and must be "
                                       "alike (the format's fleet holds one vehicle type)")
        s = dict(specs[ref.get("id")])
        model.set_fleet(max_trucks=len(idle), **s)
    _matrices(model, ids, node_row, durations_h, distances_km)
    return model


def _trucks(t: Table, node_row: dict[str, Row], depots: list[str], nodes_file: str) -> dict[str, dict]:
    """Each truck row checked, as keyword arguments of `Model.add_truck` (without deliveries / order)."""
    out: dict[str, dict] = {}
    for row in t.rows:  # ids are checked (non-empty, unique) before the nodes
        tid = row.get("id")
        cap = _required(t, row, "battery_kwh", _float(t, row, "battery_kwh", 0.0, lo_open=True))
        rate = _required(t, row, "kwh_per_km", _float(t, row, "kwh_per_km", 0.0, lo_open=True))
        min_soc = _float(t, row, "min_soc", 0.0, 1.0, hi_open=True)
        init = _float(t, row, "initial_soc", 0.0, 1.0)
        lo = DEFAULT_MIN_SOC if min_soc is None else min_soc
        if init is not None and init < lo:
            raise t.error(row, "initial_soc", f"{init:g} is below the minimum SoC {lo:g}"
                          + (" (the default min_soc)" if min_soc is None else ""))
        ends = {}
        for col in ("start", "end"):
            v = row.get(col)
            if v and v not in node_row:
                raise t.error(row, col, f"{v!r} is not an id of {nodes_file}")
            ends[col] = v or None
        if ends["start"] is None:
            if len(depots) != 1:
                raise t.error(row, "start", f"empty, and {nodes_file} has {len(depots)} depots (the default start "
                              "is the only depot)")
            ends["start"] = depots[0]
        dmax = _float(t, row, "max_duration_h", 0.0, lo_open=True)
        out[tid] = {"battery_kwh": cap, "kwh_per_km": rate, "min_soc": min_soc, "initial_soc": init,
                    "start": ends["start"], "end": ends["end"], "max_duration_h": dmax}
    return out


def _matrices(model: Model, ids: list[str], node_row: dict[str, Row], durations_h: Any, distances_km: Any) -> None:
    """Put the matrix files into the model; a road in one table must be a road in the other."""
    dur = read_matrix(durations_h, ids, "duration", "h", MAX_TRIP_H) if durations_h is not None else None
    dist = read_matrix(distances_km, ids, "distance", "km", MAX_TRIP_KM) if distances_km is not None else None
    n = len(ids)
    off = ~np.eye(n, dtype=bool)
    if dur is not None:
        zero = off & (dur.values == 0)
        if zero.any():
            i, j = map(int, np.argwhere(zero)[0])
            raise InstanceError(dur.file, f"row {dur.row_numbers[i]}, {dur.column_names[j]}",
                                f"0 h between two different nodes ({ids[i]} → {ids[j]}): merge them")
    if dist is not None and dur is None:
        zero = off & (dist.values == 0)
        if zero.any():
            i, j = map(int, np.argwhere(zero)[0])
            raise InstanceError(dist.file, f"row {dist.row_numbers[i]}, {dist.column_names[j]}",
                                f"0 km between two different nodes ({ids[i]} → {ids[j]}) makes a 0 h trip: merge "
                                "them, or give --durations-h")
    if dur is not None and dist is not None:
        gap = off & np.isnan(dist.values) & ~np.isnan(dur.values)
        if gap.any():
            i, j = map(int, np.argwhere(gap)[0])
            raise InstanceError(dist.file, f"row {dist.row_numbers[i]}, {dist.column_names[j]}",
                                f"empty, but {dur.file} has a duration for {ids[i]} → {ids[j]} (no energy without "
                                "a distance)")
        both = off & ~np.isnan(dist.values) & ~np.isnan(dur.values) & (dist.values > 0)
        if both.any():
            speed = float(np.median(dist.values[both] / dur.values[both]))
            if not 3.0 <= speed <= 150.0:
                raise InstanceError(dur.file, "(file)", f"with {dist.file} it gives a median speed of {speed:.3g} km/h"
                                    ": durations must be in hours and distances in km (OSRM gives seconds and metres)")
    if dur is None and dist is None:
        return
    if dist is None:  # distances from the coordinates, only where the durations have a road
        d = model.great_circle_matrix()
        d[np.isnan(dur.values)] = np.nan
        model.set_matrices(time_h=dur.values, distance_km=d)
    elif dur is None:
        model.set_matrices(distance_km=dist.values)
    else:
        t = dur.values.copy()
        t[np.isnan(dist.values)] = np.nan  # no distance, no energy: no road
        model.set_matrices(time_h=t, distance_km=dist.values)
