"""`etruck solve FILE --method M`: plan an instance; its summary and routes, `-o PLAN.json`, `--json`.

Exit code 0 when a plan came back (optimal or feasible); 3 when the planner ran but has no feasible
plan for the whole fleet (infeasible, the time limit passed without one, or `partial`: the trucks it
could not plan are listed with their reasons, and `-o` still writes the plan of the others);
2 for bad input or options, or an instance the method cannot plan.
"""
from __future__ import annotations

import argparse
import json
import sys

from .args import nonneg_float, output_path, positive_float, positive_int, seed_int

EXIT_NO_PLAN = 3


def register(sub) -> None:
    """Add the `solve` verb."""
    from ..solvers import method_names

    p = sub.add_parser("solve", help="plan an instance (milp, nn2opt, nn2opt+, ortools, …)",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("file", help="instance file")
    p.add_argument("--method", default="milp", choices=method_names(), help="the planner")
    p.add_argument("--mode", choices=["sequential", "flexible"], help="override every truck's order mode")
    p.add_argument("--time-limit", type=positive_float, default=60.0, help="seconds")
    p.add_argument("--mip-gap", type=nonneg_float, default=1e-4, help="relative gap at which the MILP stops")
    p.add_argument("--threads", type=positive_int, default=1, help="solver threads")
    p.add_argument("--seed", type=seed_int, default=0, help="solver seed")
    p.add_argument("--no-port-capacity", action="store_true", help="the paper's decoupled per-truck model")
    p.add_argument("--discrete", action="store_true", help="charge durations from the instance's set only")
    p.add_argument("--max-chargers-per-leg", type=int, default=2, help="0, 1 or 2")
    p.add_argument("--polish", action="store_true",
                   help="then re-optimise each route's charge amounts with cvxpy (routes fixed)")
    p.add_argument("--verbose", action="store_true", help="solver log on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object (summary and routes) on stdout")
    p.add_argument("-o", "--output", type=output_path, help="write the plan as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Plan the instance, write the plan if asked, print its summary and routes; 3 without a plan."""
    from ..instance import load_instance
    from ..plan import json_safe
    from ..solvers import solve_instance
    from ..solvers.registry import check_method_fits

    inst = load_instance(args.file)
    check_method_fits(inst, args.method, args.file)
    plan = solve_instance(inst, args.method, mode=args.mode, time_limit=args.time_limit, mip_gap=args.mip_gap,
                          threads=args.threads, seed=args.seed, verbose=args.verbose,
                          port_capacity=not args.no_port_capacity, discrete=args.discrete,
                          max_chargers_per_leg=args.max_chargers_per_leg, polish=args.polish)
    if args.output:
        plan.save(args.output)
    summary = plan.summary()
    if args.json:
        out = {"instance": args.file, **summary, "instance_fingerprint": plan.instance_fingerprint,
               "routes": plan.to_json()["routes"]}
        sys.stdout.write(json.dumps(json_safe(out), allow_nan=False) + "\n")
    else:
        for k, v in summary.items():
            if k == "unplanned":
                for x in v:
                    print(f"{'unplanned':18} {x['truck']}: {x['reason']}", file=sys.stderr)
                continue
            print(f"{k:18} {'' if v is None else v}", file=sys.stderr)
        if plan.routes:
            print("", file=sys.stderr)
            print(plan.routes_text(_initial_kwh(inst, plan)), file=sys.stderr)
    return 0 if plan.status in ("optimal", "feasible") else EXIT_NO_PLAN


def _initial_kwh(inst, plan) -> dict[str, float]:
    """kWh at the start of every route: the truck's, or the fleet's for the vehicles of a pool."""
    out = {t.id: t.initial_energy_kwh for t in inst.trucks}
    fleet = dict(inst.fleet)
    full = fleet.get("initial_energy_kwh", fleet.get("battery_kwh"))
    for r in plan.routes:
        if r.truck not in out and isinstance(full, (int, float)):
            out[r.truck] = float(full)
    return out
