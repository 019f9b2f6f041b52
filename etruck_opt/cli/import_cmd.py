"""`etruck import evrpnl FILE`: convert a benchmark file into an instance."""
from __future__ import annotations

import argparse
import json
import sys

from ..errors import InstanceError


def register(sub) -> None:
    """Add the `import` verb."""
    p = sub.add_parser("import", help="convert a benchmark file into an instance")
    p.add_argument("kind", choices=["evrpnl"])
    p.add_argument("file")
    p.add_argument("--route", action="append", default=None,
                   help="customers of one truck, comma-separated (repeat per truck); none = full problem")
    p.add_argument("--mode", choices=["sequential", "flexible"], default="sequential")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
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
