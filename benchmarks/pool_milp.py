"""The pool MILP (`--method milp` on a delivery pool: set partitioning over routes) on the E-VRP-NL full problems.

For each instance of ../shared/benchmarks/evrpnl (imported as the full problem, every customer in the
pool, one port per customer at every station as in benchmarks/evrpnl_full.py), plan with the MILP at
`--time-limit` seconds and print: the plan's driving + charging hours (the benchmark's objective, service
excluded), its gap to bks_total_hours, the bound on the same objective (the plan's bound less the service
hours; "-" when none is proven), the proven gap (objective − bound) / objective, the status, the wall time,
and the heuristic start's label-DP hours (the plan may never be worse than it).

    python benchmarks/pool_milp.py [--time-limit 60] [--customers 10] [--instances tc0c10s2cf1 …] [--csv out.csv]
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


def _row(name: str, plan, bks: float, wall: float) -> dict:
    """The table row of one plan."""
    info = dict(plan.info)
    start = info.get("heuristic_dp_h", math.nan)
    row = dict(instance=name, status=plan.status, routes=len(plan.routes), obj_h=math.nan, bks_h=bks,
               gap_bks_pct=math.nan, bound_h=math.nan, proven_gap_pct=math.nan, time_s=wall,
               start_h=start if isinstance(start, float) else math.nan)
    if plan.routes and plan.status in ("optimal", "feasible"):
        tot = plan.predicted_totals()
        obj = tot["routing_time_h"] + tot["charging_time_h"]
        row.update(obj_h=obj, gap_bks_pct=100.0 * (obj / bks - 1.0))
        if plan.bound is not None:
            bound = plan.bound - tot["unloading_time_h"]
            row.update(bound_h=bound, proven_gap_pct=100.0 * max(0.0, obj - bound) / obj)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per instance (default 60)")
    ap.add_argument("--customers", type=int, choices=(10, 20), help="only the instances of this size")
    ap.add_argument("--instances", nargs="*", help="instance names (default: all 40, or those of --customers)")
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
    names = args.instances or [n for n in sorted(bks) if args.customers is None or f"c{args.customers}s" in n]
    print(f"pool MILP, time limit {args.time_limit:g} s per instance, seed {args.seed}")
    print(f"{'instance':<14}{'status':>10}{'routes':>7}{'obj_h':>10}{'bks_h':>10}{'gap_%':>8}{'bound_h':>10}"
          f"{'proven_%':>9}{'time_s':>8}{'start_h':>10}")
    rows = []
    for name in names:
        xml = data / "instances" / f"{name}.xml"
        inst = instance_from_json(evrpnl_instance(read_evrpnl(xml), None, "sequential"), xml)
        n = len(inst.deliveries_pool)
        inst = dataclasses.replace(inst, chargers=tuple(dataclasses.replace(c, ports=n) for c in inst.chargers))
        t0 = time.perf_counter()
        plan = solve_instance(inst, "milp", time_limit=args.time_limit, seed=args.seed)
        r = _row(name, plan, bks[name], time.perf_counter() - t0)
        rows.append(r)
        bound = "-" if math.isnan(r["bound_h"]) else f"{r['bound_h']:.3f}"
        proven = "-" if math.isnan(r["proven_gap_pct"]) else f"{r['proven_gap_pct']:.2f}"
        print(f"{name:<14}{r['status']:>10}{r['routes']:>7}{r['obj_h']:>10.4f}{r['bks_h']:>10.4f}"
              f"{r['gap_bks_pct']:>8.3f}{bound:>10}{proven:>9}{r['time_s']:>8.1f}{r['start_h']:>10.4f}", flush=True)
        if not plan.routes:
            print(f"    reason: {plan.reason}", flush=True)
    for size in (10, 20):
        sub = [r for r in rows if f"c{size}s" in r["instance"]]
        if not sub:
            continue
        gaps = [r["gap_bks_pct"] for r in sub if not math.isnan(r["gap_bks_pct"])]
        proven = [r["proven_gap_pct"] for r in sub if not math.isnan(r["proven_gap_pct"])]
        worse = sum(1 for r in sub if r["obj_h"] > r["start_h"] + 1e-6)
        print(f"{size} customers: {len(sub)} instances; gap to best-known mean {sum(gaps) / max(1, len(gaps)):.3f} % "
              f"max {max(gaps, default=math.nan):.3f} %; bound proven on {len(proven)}, proven gap ≤ 1 % on "
              f"{sum(1 for p in proven if p <= 1.0)}, max {max(proven, default=math.nan):.2f} %; "
              f"above the heuristic start: {worse}; max time {max(r['time_s'] for r in sub):.1f} s")
    if args.csv and rows:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
