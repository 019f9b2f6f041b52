"""`etruck generate`: draw an instance with the paper's generator."""
from __future__ import annotations

import argparse
import sys

from .args import nonneg_int, output_path, positive_int, seed_int, setting_args


def register(sub) -> None:
    """Add the `generate` verb."""
    p = sub.add_parser("generate", help="draw an instance with the paper's generator")
    p.add_argument("--network", default="synthetic", help="synthetic[:SEED] | DIR (California format) | FILE")
    p.add_argument("--setting", help="shorthand NTSS, e.g. 10T3S or 1T20S (1T20S implies flexible)")
    p.add_argument("--trucks", type=positive_int)
    p.add_argument("--stops", type=nonneg_int)
    p.add_argument("--mode", choices=["sequential", "flexible"])
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--deterministic", action="store_true", help="switch the uncertainty off in the instance")
    p.add_argument("-o", "--output", type=output_path, required=True)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Draw the instance and write it to --output."""
    from ..generate import generate_instance
    from ..instance import save_instance
    from ..network import resolve_network

    trucks, stops, mode = setting_args(args)
    net, ref = resolve_network(args.network)
    inst = generate_instance(net, trucks, stops, mode, args.seed, network_path=ref)
    if args.deterministic:
        inst = inst.deterministic()
    save_instance(inst, args.output)
    print(f"{args.output}: {len(inst.trucks)} trucks × {stops} stops ({mode}), seed {args.seed}", file=sys.stderr)
    return 0
