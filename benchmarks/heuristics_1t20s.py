"""California 1T20S (one truck, 20 deliveries in free order, back to the depot): the heuristic
planners against the flexible MILP, planned and then run in the simulator with noise.

Per scenario seed s (instance `generate_instance(california, 1, 20, "flexible", seed=s)`):
- plan with nn2opt, nn2opt+, ortools (each at --time-limit s) and the flexible MILP (at
  --milp-time-limit s); plan objective = predicted total hours (drive + charge + wait + unload),
  gap to the MILP plan's, solve time;
- run each plan in the simulator (noise on, scenario seed s) with PlanFollower, and the paper's
  run-time policy `nn2opt-tour` directly: success %, total time, reward.
Printed next to the paper's 1T20S table (Math. Opt. / Heuristic rows).

    python benchmarks/heuristics_1t20s.py [--scenarios 100] [--time-limit 10] [--milp-time-limit 60]
"""
from __future__ import annotations

import argparse
import math
import statistics as st
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"
PAPER = {"Math. Opt. (paper)": (100.0, 26.8, 10473, 233.1), "Heuristic (paper)": (48.9, 58.6, 9553, 0.2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=10.0, help="nn2opt / nn2opt+ / ortools seconds")
    ap.add_argument("--milp-time-limit", type=float, default=60.0)
    ap.add_argument("--methods", nargs="*", default=["nn2opt", "nn2opt+", "ortools", "milp"])
    ap.add_argument("--network", default=str(CALIFORNIA))
    ap.add_argument("--verbose", action="store_true", help="one line per scenario")
    args = ap.parse_args(argv)

    from etruck_opt.generate import generate_instance
    from etruck_opt.network import resolve_network
    from etruck_opt.plan import PlanFollower
    from etruck_opt.policies.tour import TourHeuristic
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode
    from etruck_opt.solvers import solve_instance
    from etruck_opt.solvers.register_heuristics import register

    register()
    net, ref = resolve_network(args.network)
    methods = list(args.methods)
    rows: dict[str, list[dict]] = {m: [] for m in methods + ["nn2opt-tour (run-time policy)"]}
    print(f"California 1T20S, {args.scenarios} scenarios from seed {args.first_seed}; heuristics "
          f"{args.time_limit:g} s, MILP {args.milp_time_limit:g} s; simulator with noise, PlanFollower")
    for s in range(args.first_seed, args.first_seed + args.scenarios):
        inst = generate_instance(net, 1, 20, mode="flexible", seed=s, network_path=ref)
        plans = {}
        for m in methods:
            tl = args.milp_time_limit if m == "milp" else args.time_limit
            t0 = time.perf_counter()
            kw = {"mode": "flexible"} if m == "milp" else {}
            plans[m] = (solve_instance(inst, m, time_limit=tl, **kw), time.perf_counter() - t0)
        # plan objective: the predicted total hours (drive + charge + wait + unload) of every plan
        # (the MILP's own objective is its α-conservative model value)
        def pred(plan):
            return plan.predicted_totals()["total_time_h"] if plan.routes else math.nan

        ref_obj = pred(plans["milp"][0]) if "milp" in plans and plans["milp"][0].routes else None
        for m, (plan, wall) in plans.items():
            sim = Simulator(inst)
            if plan.routes:
                met = run_episode(sim, PlanFollower(plan), s)
            else:
                met = None
            obj = pred(plan)
            gap = 100.0 * (obj / ref_obj - 1.0) if ref_obj and plan.routes else math.nan
            rows[m].append({"status": plan.status, "obj": obj, "gap": gap, "solve_s": wall,
                            "success": bool(met and met.success), "total_h": met.total_time_h if met else math.nan,
                            "reward": met.reward if met else math.nan,
                            "charging_h": met.charging_time_h if met else math.nan,
                            "deviations": getattr(met, "plan_deviations", 0) if met else 0})
        sim = Simulator(inst)
        met = run_episode(sim, TourHeuristic(), s)
        rows["nn2opt-tour (run-time policy)"].append({"status": "-", "obj": math.nan, "gap": math.nan, "solve_s": met.exec_time_s,
                                       "success": met.success, "total_h": met.total_time_h, "reward": met.reward,
                                       "charging_h": met.charging_time_h, "deviations": 0})
        if args.verbose:
            print(f"seed {s}: " + "  ".join(f"{m}={r[-1]['obj']:.2f}h/{'ok' if r[-1]['success'] else 'FAIL'}"
                                            for m, r in rows.items()), flush=True)

    def mean(xs):
        xs = [x for x in xs if not (isinstance(x, float) and math.isnan(x))]
        return st.fmean(xs) if xs else math.nan

    def sd(xs):
        xs = [x for x in xs if not (isinstance(x, float) and math.isnan(x))]
        return st.pstdev(xs) if len(xs) > 1 else 0.0

    print(f"\n{'method':<30}{'plans ok':>9}{'plan_h':>9}{'gap_%':>8}{'solve_s':>9}{'success_%':>10}"
          f"{'total_h':>9}{'charge_h':>9}{'reward':>16}{'deviations':>11}")
    for m, r in rows.items():
        ok = sum(1 for x in r if x["status"] in ("optimal", "feasible"))
        print(f"{m:<30}{ok:>9}{mean([x['obj'] for x in r]):>9.2f}{mean([x['gap'] for x in r]):>8.2f}"
              f"{mean([x['solve_s'] for x in r]):>9.2f}{100 * mean([x['success'] for x in r]):>10.1f}"
              f"{mean([x['total_h'] for x in r]):>9.2f}{mean([x['charging_h'] for x in r]):>9.2f}"
              f"{mean([x['reward'] for x in r]):>9.0f} ± {sd([x['reward'] for x in r]):<5.0f}"
              f"{mean([x['deviations'] for x in r]):>11.2f}")
    for m, (succ, tot, rew, ex) in PAPER.items():
        print(f"{m:<30}{'':>9}{'':>9}{'':>8}{ex:>9.1f}{succ:>10.1f}{tot:>9.2f}{'':>9}{rew:>9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
