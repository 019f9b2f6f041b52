"""`etruck generate`, `etruck validate`, `etruck import evrpnl`."""
from __future__ import annotations

import argparse
import json
import sys

from .errors import InstanceError


def nonneg_int(text: str) -> int:
    """argparse type: an integer ≥ 0 (seeds, counts)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text} must be ≥ 0")
    return v


def add_generate(sub) -> None:
    p = sub.add_parser("generate", help="draw an instance with the paper's generator")
    p.add_argument("--network", default="synthetic", help="synthetic[:SEED] | DIR (California format) | FILE")
    p.add_argument("--setting", help="shorthand NTSS, e.g. 10T3S or 1T20S (1T20S implies flexible)")
    p.add_argument("--trucks", type=int)
    p.add_argument("--stops", type=int)
    p.add_argument("--mode", choices=["sequential", "flexible"])
    p.add_argument("--seed", type=nonneg_int, default=0)
    p.add_argument("--deterministic", action="store_true", help="switch the uncertainty off in the instance")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(run=run_generate)


def setting_args(args: argparse.Namespace) -> tuple[int, int, str]:
    """Trucks, stops and mode from --setting / --trucks / --stops / --mode."""
    from .generate import parse_setting

    trucks, stops = (parse_setting(args.setting) if args.setting else (None, None))
    trucks = args.trucks if args.trucks is not None else trucks
    stops = args.stops if args.stops is not None else stops
    if trucks is None or stops is None:
        raise InstanceError("--setting", "setting", "give --setting NTSS or both --trucks and --stops")
    if trucks < 1 or stops < 0:
        raise InstanceError("--trucks", "trucks", "need at least one truck and a non-negative number of stops")
    mode = args.mode or ("flexible" if args.setting and stops >= 10 and trucks == 1 else "sequential")
    return trucks, stops, mode


def run_generate(args: argparse.Namespace) -> int:
    from .generate import generate_instance
    from .instance import save_instance
    from .network import resolve_network

    trucks, stops, mode = setting_args(args)
    net, ref = resolve_network(args.network)
    inst = generate_instance(net, trucks, stops, mode, args.seed, network_path=ref)
    if args.deterministic:
        inst = inst.deterministic()
    save_instance(inst, args.output)
    print(f"{args.output}: {len(inst.trucks)} trucks × {stops} stops ({mode}), seed {args.seed}", file=sys.stderr)
    return 0


def add_validate(sub) -> None:
    p = sub.add_parser("validate", help="check an instance file (exit 2 with one line if bad)")
    p.add_argument("file")
    p.set_defaults(run=run_validate)


def run_validate(args: argparse.Namespace) -> int:
    from .instance import load_instance

    inst = load_instance(args.file)
    print(f"{args.file}: ok ({len(inst.trucks)} trucks, {len(inst.chargers)} chargers, "
          f"{inst.network.n} nodes, {sum(len(t.deliveries) for t in inst.trucks)} deliveries)")
    return 0


def add_import(sub) -> None:
    p = sub.add_parser("import", help="convert a benchmark file into an instance")
    p.add_argument("kind", choices=["evrpnl"])
    p.add_argument("file")
    p.add_argument("--route", action="append", default=None,
                   help="customers of one truck, comma-separated (repeat per truck); none = full problem")
    p.add_argument("--mode", choices=["sequential", "flexible"], default="sequential")
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(run=run_import)


def run_import(args: argparse.Namespace) -> int:
    from .importers.evrpnl import evrpnl_instance, read_evrpnl
    from .instance import instance_from_json
    from .util import atomic_write_text

    data = read_evrpnl(args.file)
    routes = None
    if args.route:
        routes = []
        for text in args.route:
            try:
                routes.append([int(x) for x in text.split(",") if x.strip()])
            except ValueError:
                raise InstanceError(args.file, "--route", f"{text!r} is not a comma-separated list of node ids") from None
    d = evrpnl_instance(data, routes, args.mode)
    instance_from_json(d, args.output)  # validate before writing
    atomic_write_text(args.output, json.dumps(d) + "\n")
    print(f"{args.output}: {len(d['trucks'])} trucks from {args.file}", file=sys.stderr)
    return 0
