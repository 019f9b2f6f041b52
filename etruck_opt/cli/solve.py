"""`etruck solve FILE --method M`: plan an instance; `-o PLAN.json`, `--json` for one summary object.

Exit code 0 whenever the planner ran, whatever its status (infeasible included: the status and
its reason are the answer); 2 for bad input or options.
"""
from __future__ import annotations

import argparse
import json
import sys


def register(sub) -> None:
    """Add the `solve` verb."""
    p = sub.add_parser("solve", help="plan an instance (milp, nn2opt, nn2opt+, ortools, …)")
    p.add_argument("file")
    p.add_argument("--method", default="milp")
    p.add_argument("--mode", choices=["sequential", "flexible"], help="override every truck's order mode")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds")
    p.add_argument("--mip-gap", type=float, default=1e-4)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-port-capacity", action="store_true", help="the paper's decoupled per-truck model")
    p.add_argument("--discrete", action="store_true", help="charge durations from the instance's set only")
    p.add_argument("--max-chargers-per-leg", type=int, default=2)
    p.add_argument("--polish", action="store_true",
                   help="then re-optimise each route's charge amounts with cvxpy (routes fixed)")
    p.add_argument("--verbose", action="store_true", help="solver log on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("-o", "--output", help="write the plan as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Plan the instance, write the plan if asked, print its summary."""
    from ..instance import load_instance
    from ..solvers import solve_instance

    inst = load_instance(args.file)
    plan = solve_instance(inst, args.method, mode=args.mode, time_limit=args.time_limit, mip_gap=args.mip_gap,
                          threads=args.threads, seed=args.seed, verbose=args.verbose,
                          port_capacity=not args.no_port_capacity, discrete=args.discrete,
                          max_chargers_per_leg=args.max_chargers_per_leg, polish=args.polish)
    if args.output:
        plan.save(args.output)
    summary = plan.summary()
    if args.json:
        json.dump(summary, sys.stdout, default=float)
        sys.stdout.write("\n")
    else:
        for k, v in summary.items():
            print(f"{k:18} {v}", file=sys.stderr)
    return 0
