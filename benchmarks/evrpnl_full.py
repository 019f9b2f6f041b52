"""E-VRP-NL full problems (no pre-assignment, unlimited fleet) with the "ortools" planner.

For each of the 40 instances of ../shared/benchmarks/evrpnl: import it as the full problem
(every customer in the deliveries pool), plan with `--method` (default ortools) at `--time-limit`
seconds, and compare the plan's driving + charging hours (the benchmark's objective; service time
excluded) with bks_total_hours. The benchmark's stations are uncapacitated, so every charger gets
one port per customer (the importer gives the full problem one port). Each plan is then run in the
simulator (noise off, PlanFollower) on `assign_routes(inst, plan)`: `sim_ok` says whether every
route completed within its maximum duration and matched the prediction.

    python benchmarks/evrpnl_full.py [--time-limit 60] [--instances tc0c10s2cf1 tc1c20s3ct1 …]
                                      [--method ortools] [--seed 0] [--csv out.csv]
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "benchmarks" / "evrpnl"


def _simulate(inst, plan) -> tuple[bool, float]:
    """Run the plan (noise off): every truck succeeds, no deviation, totals as predicted."""
    from etruck_opt.plan import PlanFollower, step_decision
    from etruck_opt.policies.base import Decision
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.solvers.heuristics import assign_routes

    run = assign_routes(inst, plan).deterministic()
    sim = Simulator(run, deterministic=True)
    pol = PlanFollower(plan)
    sim.reset(0)
    pol.reset(sim, 0)
    while not sim.done:
        step_decision(sim, pol.act(Decision(sim)))
    m = sim.metrics()
    pred = plan.predicted_totals()["total_time_h"]
    got = m.total_time_h
    ok = all(sim.truck_metrics(i).success for i in range(sim.n_trucks)) and pol.deviations == 0
    return ok and abs(got - pred) < 1e-6 * max(1.0, pred), got


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per instance (default 60)")
    ap.add_argument("--instances", nargs="*", help="instance names (default: all 40)")
    ap.add_argument("--method", default="ortools")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--csv", help="also write the table here")
    args = ap.parse_args(argv)

    from etruck_opt.importers.evrpnl import evrpnl_instance, read_bks, read_evrpnl
    from etruck_opt.instance import instance_from_json
    from etruck_opt.solvers import solve_instance

    data = Path(args.data)
    if not data.is_dir():
        print(f"E-VRP-NL benchmark not found at {data} (pass --data DIR); skipped.", file=sys.stderr)
        return 0
    bks = read_bks(data)
    names = args.instances or sorted(bks)
    rows = []
    print(f"method {args.method}, time limit {args.time_limit:g} s per instance, seed {args.seed}")
    print(f"{'instance':<14}{'status':>10}{'routes':>7}{'drive_h':>9}{'charge_h':>9}{'obj_h':>9}"
          f"{'bks_h':>9}{'gap_%':>8}{'time_s':>8}{'sim_ok':>7}{'constr_%':>9}{'ortools_%':>10}")
    for name in names:
        xml = data / "instances" / f"{name}.xml"
        inst = instance_from_json(evrpnl_instance(read_evrpnl(xml), None, "sequential"), xml)
        n = len(inst.deliveries_pool)
        inst = dataclasses.replace(inst, chargers=tuple(dataclasses.replace(c, ports=n) for c in inst.chargers))
        t0 = time.perf_counter()
        plan = solve_instance(inst, args.method, time_limit=args.time_limit, seed=args.seed)
        wall = time.perf_counter() - t0
        ok_status = plan.status in ("optimal", "feasible") and plan.routes
        if ok_status:
            tot = plan.predicted_totals()
            obj = tot["routing_time_h"] + tot["charging_time_h"]
            sim_ok, _ = _simulate(inst, plan)
            row = dict(instance=name, status=plan.status, routes=len(plan.routes), drive_h=tot["routing_time_h"],
                       charge_h=tot["charging_time_h"], obj_h=obj, bks_h=bks[name],
                       gap_pct=100.0 * (obj / bks[name] - 1.0), time_s=wall, sim_ok=sim_ok)
        else:
            row = dict(instance=name, status=plan.status, routes=0, drive_h=math.nan, charge_h=math.nan,
                       obj_h=math.nan, bks_h=bks[name], gap_pct=math.nan, time_s=wall, sim_ok=False)
        # stages of the ortools planner (label-DP drive + charge hours): construction, after OR-Tools
        info = dict(plan.info)
        for key, col in (("construct_h", "construct_gap_pct"), ("ortools_dp_h", "ortools_gap_pct")):
            v = info.get(key)
            row[col] = 100.0 * (v / bks[name] - 1.0) if isinstance(v, (int, float)) and math.isfinite(v) else math.nan
        rows.append(row)
        print(f"{name:<14}{row['status']:>10}{row['routes']:>7}{row['drive_h']:>9.3f}{row['charge_h']:>9.3f}"
              f"{row['obj_h']:>9.3f}{row['bks_h']:>9.3f}{row['gap_pct']:>8.2f}{row['time_s']:>8.1f}"
              f"{'yes' if row['sim_ok'] else 'NO':>7}{row['construct_gap_pct']:>9.2f}{row['ortools_gap_pct']:>10.2f}",
              flush=True)
        if not ok_status:
            print(f"    reason: {plan.reason}", flush=True)
    gaps = [r["gap_pct"] for r in rows if not math.isnan(r["gap_pct"])]
    for col, label in (("construct_gap_pct", "construction"), ("ortools_gap_pct", "after OR-Tools")):
        xs = [r[col] for r in rows if not math.isnan(r[col])]
        if xs:
            print(f"stage {label}: average gap {sum(xs) / len(xs):.2f} % over {len(xs)} instances (label-DP cost)")
    bad = [r["instance"] for r in rows if math.isnan(r["gap_pct"])]
    avg = sum(gaps) / len(gaps) if gaps else math.nan
    print(f"average gap {avg:.2f} % over {len(gaps)} instances; max {max(gaps, default=math.nan):.2f} %; "
          f"infeasible / no plan: {len(bad)}{' (' + ', '.join(bad) + ')' if bad else ''}; "
          f"simulator mismatches: {sum(1 for r in rows if not r['sim_ok'] and r['routes'])}; "
          f"time limit {args.time_limit:g} s")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
