"""`etruck import evrpnl FILE` (a benchmark file) and `etruck import table NODES.csv --trucks TRUCKS.csv`
(your own fleet as tables): convert into a validated instance, written atomically."""
from __future__ import annotations

import argparse
import json
import sys

from ..errors import InstanceError
from .args import output_path, positive_float


def register(sub) -> None:
    """Add the `import` verb with its kinds `evrpnl` and `table`."""
    p = sub.add_parser("import", help="convert a benchmark file or your own tables (CSV) into an instance")
    kinds = p.add_subparsers(dest="kind", required=True, metavar="{evrpnl,table}")

    ev = kinds.add_parser("evrpnl", help="an E-VRP-NL benchmark XML file")
    ev.add_argument("file")
    ev.add_argument("--route", action="append", default=None,
                    help="customers of one truck, comma-separated (repeat per truck); none = full problem")
    ev.add_argument("--mode", choices=["sequential", "flexible"], default="sequential")
    ev.add_argument("-o", "--output", type=output_path, required=True)

    tb = kinds.add_parser(
        "table", help="your fleet: a CSV of nodes and a CSV of trucks (docs/own-data.md)",
        description="NODES.csv: id, kind (depot|customer|charger), lat, lon, and optional service_h, ports, "
                    "power_kw, truck, order. TRUCKS.csv: id, battery_kwh, kwh_per_km, and optional min_soc, "
                    "initial_soc, start, end, max_duration_h. See docs/own-data.md.")
    tb.add_argument("nodes", metavar="NODES.csv", help="one row per depot, customer and charger")
    tb.add_argument("--trucks", required=True, metavar="TRUCKS.csv", help="one row per truck")
    tb.add_argument("--durations-h", metavar="M.csv",
                    help="travel-time matrix in hours, labelled by node id (default: distance ÷ speed)")
    tb.add_argument("--distances-km", metavar="M.csv",
                    help="distance matrix in km, labelled by node id (default: great-circle × road factor)")
    tb.add_argument("--speed-kmh", type=positive_float, default=60.0, metavar="KMH",
                    help="speed of the times derived from distances (default: %(default)g)")
    tb.add_argument("--road-factor", type=positive_float, default=1.3, metavar="F",
                    help="road km per great-circle km (default: %(default)g)")
    tb.add_argument("--name", help="instance name (default: the output file's stem)")
    tb.add_argument("-o", "--output", type=output_path, required=True, metavar="inst.json",
                    help="the instance to write")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the chosen kind of import."""
    return run_table(args) if args.kind == "table" else run_evrpnl(args)


def run_evrpnl(args: argparse.Namespace) -> int:
    """Read the benchmark file, build the instance, check it and write it to --output."""
    from ..importers.evrpnl import evrpnl_instance, read_evrpnl
    from ..instance import instance_from_json
    from ..util import atomic_write_text

    data = read_evrpnl(args.file)
    routes = None
    if args.route:
        routes = []
        for text in args.route:
            try:
                routes.append([int(x) for x in text.split(",") if x.strip()])
            except ValueError:
                raise InstanceError(args.file, "--route",
                                    f"{text!r} is not a comma-separated list of node ids") from None
    d = evrpnl_instance(data, routes, args.mode)
    instance_from_json(d, args.output)  # validate before writing
    atomic_write_text(args.output, json.dumps(d) + "\n")
    print(f"{args.output}: {len(d['trucks'])} trucks from {args.file}", file=sys.stderr)
    return 0


def run_table(args: argparse.Namespace) -> int:
    """Read the tables, build and validate the instance, write it to --output (atomically)."""
    from pathlib import Path

    from ..importers.table import table_model
    from ..instance import save_instance

    model = table_model(args.nodes, args.trucks, durations_h=args.durations_h, distances_km=args.distances_km,
                        speed_kmh=args.speed_kmh, road_factor=args.road_factor,
                        name=args.name or Path(args.output).stem)
    inst = model.data()
    save_instance(inst, args.output)
    pool = len(inst.deliveries_pool)
    fleet = dict(inst.fleet)
    counts = [_count(sum(nd.kind == k for nd in model.nodes.values()), k) for k in ("depot", "customer", "charger")]
    counts.append(_count(len(inst.trucks), "truck"))
    if pool:
        counts.append(f"{_count(pool, 'pooled delivery', 'pooled deliveries')} for up to "
                      f"{_count(fleet.get('max_trucks'), 'pool truck')}")
    roads = "--distances-km" if args.distances_km else f"great-circle km × {args.road_factor:g}"
    times = "--durations-h" if args.durations_h else f"km ÷ {args.speed_kmh:g} km/h"
    print(f"{args.output}: {', '.join(counts)}; distances from {roads}, times from {times}, "
          f"energy {model.kwh_per_km():g} kWh/km × km", file=sys.stderr)
    return 0


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{n} {one if n == 1 else (many or one + 's')}"
