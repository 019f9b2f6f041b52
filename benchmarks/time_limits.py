"""Wall time against the time limit, and whether a plan comes back (issue 13 §3).

For each planner (milp, ortools, nn2opt+) and shipped instance (1T20S, 10T3S, 100T3S by default),
at each limit T: the wall time of `solve_instance(..., time_limit=T)` including model building,
its overrun over T + max(0.5 s, 5 %) (the target), the status and whether routes came back.

    python benchmarks/time_limits.py [--methods milp,ortools,nn2opt+] [--instances 1T20S,10T3S,100T3S]
                                     [--limits 2,5,30]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from etruck_opt.instance import load_instance
from etruck_opt.solvers import solve_instance

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="milp,ortools,nn2opt+")
    ap.add_argument("--instances", default="1T20S,10T3S,100T3S")
    ap.add_argument("--limits", default="2,5,30")
    args = ap.parse_args(argv)
    limits = [float(x) for x in args.limits.split(",")]
    print(f"{'instance':>8} {'method':>8} {'limit_s':>7} {'wall_s':>7} {'target_s':>8} {'within':>6} "
          f"{'status':>10} {'plan':>4} {'objective_h':>11}")
    n = met = plans = 0
    for name in args.instances.split(","):
        inst = load_instance(ROOT / "instances" / f"{name}.json")
        for method in args.methods.split(","):
            for limit in limits:
                t0 = time.perf_counter()
                plan = solve_instance(inst, method, time_limit=limit)
                wall = time.perf_counter() - t0
                target = limit + max(0.5, 0.05 * limit)
                ok = wall <= target
                n, met, plans = n + 1, met + ok, plans + bool(plan.routes)
                obj = "-" if plan.objective is None else f"{plan.objective:.3f}"
                print(f"{name:>8} {method:>8} {limit:7.1f} {wall:7.2f} {target:8.2f} {'yes' if ok else 'NO':>6} "
                      f"{plan.status:>10} {'yes' if plan.routes else 'no':>4} {obj:>11}", flush=True)
    print(f"\nwithin T + max(0.5 s, 5 %): {met}/{n}; a plan came back: {plans}/{n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
