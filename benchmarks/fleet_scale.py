"""Fleets beyond the shipped sizes (issue 13 §3): a plan for every truck that can be planned.

California fleets generated like `etruck generate --trucks N --stops 3 --seed 3` (300 and 1,000
trucks by default). For each planner (milp, nn2opt+) at `--time-limit` seconds: wall time, status,
trucks planned and left out (with the first reasons), objective and bound; then the planned trucks
run in the simulator with the noise off (deviations from the plan, success of the run trucks) and
the process's peak memory. Target: a plan for 1,000 trucks within 60 s from both planners.

    python benchmarks/fleet_scale.py [--data DIR] [--trucks 300,1000] [--methods milp,nn2opt+]
                                     [--time-limit 60] [--seed 3]

The data folder is read at run time (never copied); without it the script says so and exits 0.
"""
from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(CALIFORNIA), help="California data folder")
    ap.add_argument("--trucks", default="300,1000")
    ap.add_argument("--methods", default="milp,nn2opt+")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    if not Path(args.data).is_dir():
        print(f"no California data at {args.data}: nothing to measure")
        return 0
    from etruck_opt.generate import generate_instance
    from etruck_opt.network import resolve_network
    from etruck_opt.plan import PlanFollower
    from etruck_opt.policies.planned import instance_to_run
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode
    from etruck_opt.solvers import solve_instance

    net, ref = resolve_network(args.data)
    print(f"{'trucks':>6} {'method':>8} {'limit_s':>7} {'wall_s':>7} {'status':>9} {'planned':>7} {'left':>4} "
          f"{'objective_h':>12} {'bound_h':>10} {'sim_dev':>7} {'sim_ok':>6} {'peak_MB':>7}")
    met = []
    for n in (int(x) for x in args.trucks.split(",")):
        inst = generate_instance(net, n, 3, "sequential", args.seed, network_path=ref)
        for method in args.methods.split(","):
            t0 = time.perf_counter()
            plan = solve_instance(inst, method, time_limit=args.time_limit)
            wall = time.perf_counter() - t0
            dev = ok = "-"
            if plan.routes:
                follower = PlanFollower(plan)
                run = instance_to_run(inst.deterministic(), follower, method)
                m = run_episode(Simulator(run), follower, 0)
                dev = str(follower.deviations)
                ok = f"{sum(t.success for t in m.trucks)}/{len(m.trucks)}"
            obj = "-" if plan.objective is None else f"{plan.objective:.1f}"
            bnd = "-" if plan.bound is None else f"{plan.bound:.1f}"
            print(f"{n:>6} {method:>8} {args.time_limit:7.0f} {wall:7.1f} {plan.status:>9} {len(plan.routes):>7} "
                  f"{len(plan.unplanned):>4} {obj:>12} {bnd:>10} {dev:>7} {ok:>6} {_peak_mb():7.0f}", flush=True)
            for truck, why in plan.unplanned[:3]:
                print(f"{'':>15} left out {truck}: {why}")
            if plan.reason:
                print(f"{'':>15} reason: {plan.reason[:300]}")
            met.append(bool(plan.routes) and wall <= args.time_limit + max(0.5, 0.05 * args.time_limit))
    print(f"\na plan within the time limit (+ max(0.5 s, 5 %)): {sum(met)}/{len(met)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
