"""California 1T20S (one truck, 20 deliveries in free order, back to the depot): the heuristic
planners against the flexible MILP, planned and then run in the simulator with noise.

Per scenario seed s (the setting's instance for seed s, as `etruck evaluate --setting 1T20S`):
- plan with nn2opt, nn2opt+, ortools (each at --time-limit s) and the flexible MILP (at
  --milp-time-limit s, relative gap --milp-gap); plan objective = the plan's predicted total hours
  (drive + charge + wait + unload), its gap to the MILP plan's, and the planner's solve time;
- run each plan in the simulator (noise on, scenario seed s) with PlanFollower, and the paper's
  run-time policy `nn2opt-tour` directly: success %, total time, reward.
Printed next to the paper's 1T20S table (Math. Opt. / Heuristic rows).

The rows come from `etruck_opt.evaluate` (common random numbers, resumable): with
`--results paper_tables_results/1T20S.parquet` this benchmark and paper_tables' table 3 share them.

    python benchmarks/heuristics_1t20s.py [--scenarios 100] [--time-limit 10] [--milp-time-limit 30]
        [--milp-gap 0.01] [--workers 2] [--results FILE.parquet]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"
PAPER = {"Math. Opt. (paper)": (100.0, 26.8, 10473, 233.1), "Heuristic (paper)": (48.9, 58.6, 9553, 0.2)}


def method_labels(time_limit: float, milp_time_limit: float, milp_gap: float) -> dict[str, str]:
    """Policy spec → display name (the specs are the evaluation's method labels)."""
    return {f"nn2opt:time_limit={time_limit:g}": "nn2opt", f"nn2opt+:time_limit={time_limit:g}": "nn2opt+",
            f"ortools:time_limit={time_limit:g}": "ortools",
            f"milp:time_limit={milp_time_limit:g},mip_gap={milp_gap:g}": "milp (flexible)",
            "nn2opt-tour": "nn2opt-tour (run-time policy)"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--time-limit", type=float, default=10.0, help="nn2opt / nn2opt+ / ortools seconds")
    ap.add_argument("--milp-time-limit", type=float, default=30.0)
    ap.add_argument("--milp-gap", type=float, default=0.01)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--results", help="parquet of the rows (resumable; default: not kept)")
    ap.add_argument("--network", default=str(CALIFORNIA))
    args = ap.parse_args(argv)
    if not Path(args.network).is_dir():
        print(f"{args.network}: network folder not found (give --network DIR)", file=sys.stderr)
        return 0

    from etruck_opt.errors import InstanceError
    from etruck_opt.evaluate import evaluate

    labels = method_labels(args.time_limit, args.milp_time_limit, args.milp_gap)
    try:
        df = evaluate(["1T20S"], list(labels), scenarios=args.scenarios, seed=args.first_seed, workers=args.workers,
                      network=args.network, output=args.results, progress=None)
    except InstanceError as exc:
        print(str(exc).splitlines()[0], file=sys.stderr)
        return 2
    milp = next(k for k, v in labels.items() if v.startswith("milp"))
    ref = df[df["method"] == milp].set_index("scenario")["planned_total_time_h"]
    print(f"California 1T20S, {args.scenarios} scenarios from seed {args.first_seed}; heuristics "
          f"{args.time_limit:g} s, MILP {args.milp_time_limit:g} s / gap {args.milp_gap:g}; simulator with noise, "
          f"PlanFollower; {args.workers} worker(s)")
    print(f"\n{'method':<30}{'plans ok':>9}{'plan_h':>9}{'gap_%':>8}{'solve_s':>9}{'max_s':>8}{'success_%':>10}"
          f"{'total_h':>9}{'charge_h':>9}{'reward':>16}{'deviations':>11}")
    for spec, name in labels.items():
        r = df[df["method"] == spec]
        planner = "plan_status" in r and r["plan_status"].notna().any()
        if planner:
            ok = int(r["plan_status"].isin(["optimal", "feasible"]).sum())
            plan_h = r["planned_total_time_h"].mean()
            gap = 100.0 * (r["planned_total_time_h"].to_numpy() / ref.reindex(r["scenario"]).to_numpy() - 1.0)
            gap = float(np.nanmean(gap)) if np.isfinite(gap).any() else math.nan
            solve = r["plan_runtime_s"]
        else:
            ok, plan_h, gap, solve = len(r), math.nan, math.nan, r["exec_time_s"]
        print(f"{name:<30}{ok:>9}{plan_h:>9.2f}{gap:>8.2f}{solve.mean():>9.2f}{solve.max():>8.2f}"
              f"{100 * r['success'].mean():>10.1f}{r['total_time_h'].mean():>9.2f}{r['charging_time_h'].mean():>9.2f}"
              f"{r['reward'].mean():>9.0f} ± {r['reward'].std(ddof=0):<5.0f}{r['plan_deviations'].mean():>11.2f}")
    m = df[df["method"] == milp]
    if len(m):
        print(f"\nMILP: {int((m['plan_status'] == 'optimal').sum())} optimal / {len(m)}; solver gap mean "
              f"{100 * m['plan_gap'].mean():.2f} %, max {100 * m['plan_gap'].max():.2f} %")
    for name, (succ, tot, rew, ex) in PAPER.items():
        print(f"{name:<30}{'':>9}{'':>9}{'':>8}{ex:>9.1f}{'':>8}{succ:>10.1f}{tot:>9.2f}{'':>9}{rew:>9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
