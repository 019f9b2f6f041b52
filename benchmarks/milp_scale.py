"""MILP at scale on the California network (issue #3): the flexible 1T20S model to a 1 % gap, and
the sequential fleet model with station port capacity (10T3S, 100T3S).

Part 1 — 1T20S flexible (instance `etruck generate --setting 1T20S --seed K`, K = 0 … seeds − 1),
solved with `solve_instance(inst, "milp", time_limit=T, mip_gap=0.01)`. Targets: gap ≤ 1 % and a
median solve time ≤ 30 s (the paper's Gurobi: 233 s).

Part 2 — 10T3S and 100T3S sequential with port capacity (fleet seeds 0 … fleet_seeds − 1): status,
objective, bound (the larger of the decoupled per-truck bound and the exact components'), gap,
solve time (target 100T3S ≤ 120 s, queue-free), and planned vs realised waiting: planned = the
plan's predicted fleet waiting hours; realised = fleet waiting hours when PlanFollower executes
the plan in the simulator, noise off and the mean over --scenarios noisy scenario seeds.

    python benchmarks/milp_scale.py [--data DIR] [--seeds 10] [--first-seed 0] [--time-limit 30]
                                    [--fleet-seeds 3] [--fleet-time-limit 120] [--scenarios 20]
                                    [--parts 1 2]

The data folder is read at run time (never copied); without it the script says so and exits 0.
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
TARGET_GAP_PCT = 1.0
TARGET_1T20S_MEDIAN_S = 30.0
TARGET_100T3S_S = 120.0


def _median(xs: list[float]) -> float:
    xs = [x for x in xs if x is not None and not math.isnan(x)]
    return st.median(xs) if xs else math.nan


def _gap_pct(plan) -> float:
    return 100.0 * plan.gap if plan.gap is not None else math.nan


def _fmt(x, spec: str = ".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def part1(net, ref, seeds: list[int], time_limit: float) -> dict:
    from etruck_opt.generate import generate_instance
    from etruck_opt.solvers import solve_instance

    print(f"\n== Part 1: California 1T20S flexible, MILP (HiGHS, 1 thread), time limit {time_limit:g} s, "
          f"mip_gap 1 %")
    print(f"{'seed':>4} {'status':>9} {'objective_h':>12} {'bound_h':>9} {'gap_%':>7} {'solve_s':>8}")
    rows = []
    for k in seeds:
        inst = generate_instance(net, 1, 20, "flexible", k, network_path=ref)
        t0 = time.perf_counter()
        plan = solve_instance(inst, "milp", time_limit=time_limit, mip_gap=0.01)
        wall = time.perf_counter() - t0
        rows.append({"seed": k, "status": plan.status, "obj": plan.objective, "bound": plan.bound,
                     "gap": _gap_pct(plan), "s": wall})
        print(f"{k:>4} {plan.status:>9} {_fmt(plan.objective):>12} {_fmt(plan.bound):>9} "
              f"{_fmt(_gap_pct(plan), '.2f'):>7} {wall:>8.1f}", flush=True)
    med_gap, med_s = _median([r["gap"] for r in rows]), _median([r["s"] for r in rows])
    n_ok = sum(1 for r in rows if not math.isnan(r["gap"]) and r["gap"] <= TARGET_GAP_PCT + 1e-9)
    n_plan = sum(1 for r in rows if r["obj"] is not None)
    print(f"{'median':>4} {'':>9} {'':>12} {'':>9} {_fmt(med_gap, '.2f'):>7} {med_s:>8.1f}")
    print(f"1T20S: {n_ok}/{len(rows)} within {TARGET_GAP_PCT:g} % gap, a plan came back for {n_plan}/{len(rows)}, "
          f"median gap {_fmt(med_gap, '.2f')} %")
    return {"rows": rows, "median_gap": med_gap, "median_s": med_s, "n_ok": n_ok}


def part2(net, ref, n_trucks: int, seeds: list[int], time_limit: float, scenarios: int) -> dict:
    from etruck_opt.generate import generate_instance
    from etruck_opt.plan import PlanFollower
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode
    from etruck_opt.solvers import solve_instance

    print(f"\n== Part 2: California {n_trucks}T3S sequential with port capacity, time limit {time_limit:g} s; "
          f"waiting: planned vs realised (noise off; mean over {scenarios} noisy scenarios)")
    print(f"{'seed':>4} {'status':>9} {'objective_h':>12} {'bound_h':>10} {'gap_%':>7} {'solve_s':>8} "
          f"{'queue-free':>10} {'plan_wait_h':>11} {'sim_wait_h':>10} {'noisy_wait_h':>12} {'noisy_ok_%':>10}")
    rows = []
    for k in seeds:
        inst = generate_instance(net, n_trucks, 3, "sequential", k, network_path=ref)
        t0 = time.perf_counter()
        plan = solve_instance(inst, "milp", time_limit=time_limit)
        wall = time.perf_counter() - t0
        planned = plan.predicted_totals()["waiting_time_h"] if plan.routes else math.nan
        det = noisy = ok = math.nan
        if plan.routes:
            m = run_episode(Simulator(inst.deterministic()), PlanFollower(plan), 0)
            det = m.waiting_time_h
            ws, succ = [], []
            for s in range(scenarios):
                m = run_episode(Simulator(inst), PlanFollower(plan), s)
                ws.append(m.waiting_time_h)
                succ.append(m.success)
            noisy = st.fmean(ws) if ws else math.nan
            ok = 100.0 * st.fmean(succ) if succ else math.nan
        queue_free = plan.status in ("optimal", "feasible") and not plan.reason
        rows.append({"seed": k, "status": plan.status, "obj": plan.objective, "bound": plan.bound,
                     "gap": _gap_pct(plan), "s": wall, "qf": queue_free, "plan_w": planned, "det_w": det,
                     "noisy_w": noisy})
        print(f"{k:>4} {plan.status:>9} {_fmt(plan.objective, '.2f'):>12} {_fmt(plan.bound, '.2f'):>10} "
              f"{_fmt(_gap_pct(plan), '.2f'):>7} {wall:>8.1f} {('yes' if queue_free else 'NO'):>10} "
              f"{_fmt(planned, '.3f'):>11} {_fmt(det, '.3f'):>10} {_fmt(noisy, '.3f'):>12} {_fmt(ok, '.0f'):>10}",
              flush=True)
        if plan.reason:
            print(f"     reason: {plan.reason}")
    out = {"rows": rows, "median_gap": _median([r["gap"] for r in rows]), "median_s": _median([r["s"] for r in rows]),
           "max_s": max((r["s"] for r in rows), default=math.nan), "all_qf": all(r["qf"] for r in rows)}
    print(f"{'median':>4} {'':>9} {'':>12} {'':>10} {_fmt(out['median_gap'], '.2f'):>7} {out['median_s']:>8.1f}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(CALIFORNIA), help="California data folder")
    ap.add_argument("--seeds", type=int, default=10, help="1T20S instances (seeds FIRST … FIRST+N−1)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first 1T20S seed (fresh seeds: e.g. 1000)")
    ap.add_argument("--time-limit", type=float, default=30.0, help="1T20S seconds per instance")
    ap.add_argument("--fleet-seeds", type=int, default=3, help="10T3S / 100T3S instances each")
    ap.add_argument("--fleet-time-limit", type=float, default=120.0)
    ap.add_argument("--scenarios", type=int, default=20, help="noisy simulator runs per fleet plan")
    ap.add_argument("--parts", nargs="*", type=int, default=[1, 2], choices=[1, 2])
    args = ap.parse_args(argv)

    data = Path(args.data)
    if not (data / "station_info_dict.json").is_file():
        print(f"milp_scale: California data not found at {data} (pass --data DIR); skipped.")
        return 0
    from etruck_opt.network import resolve_network

    net, ref = resolve_network(str(data))
    t_all = time.perf_counter()
    summary = []
    if 1 in args.parts:
        r1 = part1(net, ref, list(range(args.first_seed, args.first_seed + args.seeds)), args.time_limit)
        ok = r1["n_ok"] == len(r1["rows"]) and r1["median_s"] <= TARGET_1T20S_MEDIAN_S
        summary.append(f"1T20S: {r1['n_ok']}/{len(r1['rows'])} within {TARGET_GAP_PCT:g} % gap, median gap "
                       f"{_fmt(r1['median_gap'], '.2f')} %, median {r1['median_s']:.1f} s "
                       f"(target: all ≤ {TARGET_GAP_PCT:g} %, median ≤ {TARGET_1T20S_MEDIAN_S:g} s) → "
                       f"{'MET' if ok else 'NOT MET'}")
    if 2 in args.parts:
        seeds = list(range(args.fleet_seeds))
        r10 = part2(net, ref, 10, seeds, args.fleet_time_limit, args.scenarios)
        r100 = part2(net, ref, 100, seeds, args.fleet_time_limit, args.scenarios)
        summary.append(f"10T3S: median gap {_fmt(r10['median_gap'], '.2f')} %, median {r10['median_s']:.1f} s, "
                       f"queue-free {'all' if r10['all_qf'] else 'NOT all'}")
        ok = r100["max_s"] <= TARGET_100T3S_S + 1.0 and r100["all_qf"]
        summary.append(f"100T3S: median gap {_fmt(r100['median_gap'], '.2f')} % (vs the decoupled bound), max "
                       f"{r100['max_s']:.1f} s, queue-free {'all' if r100['all_qf'] else 'NOT all'} (target: ≤ "
                       f"{TARGET_100T3S_S:g} s, queue-free) → {'MET' if ok else 'NOT MET'}")
    print(f"\n== Summary (total {time.perf_counter() - t_all:.0f} s)")
    for line in summary:
        print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
