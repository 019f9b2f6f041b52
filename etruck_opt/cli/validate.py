"""`etruck validate FILE`: check an instance file (exit 2 with one line if bad)."""
from __future__ import annotations

import argparse


def register(sub) -> None:
    """Add the `validate` verb."""
    p = sub.add_parser("validate", help="check an instance file (exit 2 with one line if bad)")
    p.add_argument("file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Load the instance (which checks it) and print a one-line summary."""
    from ..instance import load_instance

    inst = load_instance(args.file)
    pool = ""
    if inst.deliveries_pool:
        fleet = dict(inst.fleet)
        limits = ", ".join(f"{k} {fleet[k]:g}" for k in ("max_trucks", "battery_kwh", "max_duration_h")
                           if isinstance(fleet.get(k), (int, float)))
        pool = f", {len(inst.deliveries_pool)} pooled deliveries" + (f" (fleet: {limits})" if limits else "")
    print(f"{args.file}: ok ({len(inst.trucks)} trucks, {len(inst.chargers)} chargers, "
          f"{inst.network.n} nodes, {sum(len(t.deliveries) for t in inst.trucks)} deliveries{pool})")
    return 0
