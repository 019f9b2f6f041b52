"""E-VRP-NL published routes: our MILP in sequential (fixed order) and flexible (free order) mode.

For every best-known route of ../shared/benchmarks/evrpnl/bks_routes.csv, one truck serves the
route's customers from and back to the depot (instance built like `etruck import evrpnl --route`);
our driving + charging hours are compared with the route's published obj_h. Both can only be as
good or better than the published value (the published plan is feasible for both models).
Targets (issue 3): no route worse than published by more than 0.05 %; sequential median solve
≤ 0.5 s; flexible median ≤ 5 s, max ≤ 60 s.

    python benchmarks/evrpnl_routes.py [--limit N] [--time-limit S] [--csv OUT.csv]
"""
from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from pathlib import Path

from etruck_opt.importers.evrpnl import evrpnl_instance, read_bks_routes, read_evrpnl
from etruck_opt.instance import instance_from_json
from etruck_opt.solvers import solve_instance

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "benchmarks" / "evrpnl"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--limit", type=int, default=None, help="only the first N routes")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--csv", type=Path, default=None, help="also write the per-route table here")
    args = ap.parse_args(argv)
    if not (args.data / "bks_routes.csv").is_file():
        print(f"E-VRP-NL benchmark not found at {args.data}", file=sys.stderr)
        return 2
    rows = read_bks_routes(args.data)[: args.limit]
    cache: dict[str, object] = {}
    out = []
    hdr = (f"{'instance':<14}{'r':>3}{'n':>3}  {'published':>10}  {'sequential':>10} {'gap':>9} {'s':>6}  "
           f"{'flexible':>10} {'gap':>9} {'s':>6}")
    print(hdr)
    print("-" * len(hdr))
    for row in rows:
        name = row["instance"]
        if name not in cache:
            cache[name] = read_evrpnl(args.data / "instances" / f"{name}.xml")
        data = cache[name]
        rec = {"instance": name, "route": row["route"], "customers": len(row["customers"]), "obj_h": row["obj_h"]}
        for mode in ("sequential", "flexible"):
            inst = instance_from_json(evrpnl_instance(data, [row["customers"]], mode), f"{name}-r{row['route']}")
            t0 = time.perf_counter()
            plan = solve_instance(inst, mode=mode, time_limit=args.time_limit, threads=args.threads)
            dt = time.perf_counter() - t0
            if plan.routes:
                tot = plan.predicted_totals()
                ours = tot["routing_time_h"] + tot["charging_time_h"]
            else:
                ours = float("nan")
            rec[f"{mode}_h"] = ours
            rec[f"{mode}_gap"] = (ours - row["obj_h"]) / row["obj_h"]
            rec[f"{mode}_s"] = dt
            rec[f"{mode}_status"] = plan.status
        out.append(rec)
        print(f"{name:<14}{row['route']:>3}{rec['customers']:>3}  {row['obj_h']:>10.6f}  "
              f"{rec['sequential_h']:>10.6f} {rec['sequential_gap']:>+9.2e} {rec['sequential_s']:>6.2f}  "
              f"{rec['flexible_h']:>10.6f} {rec['flexible_gap']:>+9.2e} {rec['flexible_s']:>6.2f}"
              + ("" if rec["sequential_status"] == rec["flexible_status"] == "optimal"
                 else f"  [{rec['sequential_status']}/{rec['flexible_status']}]"), flush=True)
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(out[0]))
            w.writeheader()
            w.writerows(out)
    print()
    print(f"summary over {len(out)} published routes ({len(cache)} instances):")
    ok = True
    for mode, med_target, max_target in (("sequential", 0.5, None), ("flexible", 5.0, 60.0)):
        gaps = [r[f"{mode}_gap"] for r in out]
        secs = [r[f"{mode}_s"] for r in out]
        worst = max(gaps)
        n_better = sum(g < -1e-6 for g in gaps)
        n_opt = sum(r[f"{mode}_status"] == "optimal" for r in out)
        med, mx = statistics.median(secs), max(secs)
        hit = worst <= 5e-4 and med <= med_target and (max_target is None or mx <= max_target)
        ok &= hit
        print(f"  {mode:<10}: worst gap vs published {worst:+.2e} (target ≤ +5.0e-04), better on {n_better}, "
              f"optimal {n_opt}/{len(out)}; solve median {med:.3f} s (target ≤ {med_target:g} s), "
              f"max {mx:.3f} s" + (f" (target ≤ {max_target:g} s)" if max_target else "")
              + ("  OK" if hit else "  MISSED"))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
