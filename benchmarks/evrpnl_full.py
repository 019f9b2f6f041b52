"""E-VRP-NL full problems (no pre-assignment, unlimited fleet): the public 40, and a scale mode.

Default mode: for each of the 40 instances of ../shared/benchmarks/evrpnl, import it as the full
problem (every customer in the deliveries pool), plan with `--method` (milp, hgs, ortools or any
registered pool method) at `--time-limit` seconds, and compare the plan's driving + charging hours
(the benchmark's objective; service time excluded) with bks_total_hours. The benchmark's stations
are uncapacitated, so every charger gets one port per customer (the importer gives the full problem
one port). Each plan is then run in the simulator (noise off, PlanFollower) on
`assign_routes(inst, plan)`: `sim_ok` says whether every route completed within its maximum
duration and matched the prediction.

Scale mode (`--scale`): instances with `--sizes` customers (default 100 160 240 320) generated in
memory by the benchmark's rules (readme.txt: a 120 km square, customers uniform / clustered / mixed,
stations placed at random or at p-medians of the customers; the vehicle, charging functions and
service time of the public instances, read at run time), every customer reachable. Per instance a
long `hgs` run (`--long`, default 600 s) gives the reference; then each of `--methods` runs at each
of `--checkpoints` seconds and the table prints its gap to the best plan found for that instance
(the long run, or a shorter run when one beat it). Nothing generated is written to disk.

    python benchmarks/evrpnl_full.py [--time-limit 60] [--instances tc0c10s2cf1 tc1c20s3ct1 …]
                                      [--method ortools] [--seed 0] [--csv out.csv]
    python benchmarks/evrpnl_full.py --scale [--sizes 100 320] [--long 600] [--checkpoints 30 60 300]
                                      [--methods hgs ortools] [--seed 0]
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


def _pool_instance(data, source):
    """The full problem of an E-VRP-NL instance, every station with one port per customer."""
    from etruck_opt.importers.evrpnl import evrpnl_instance
    from etruck_opt.instance import instance_from_json

    inst = instance_from_json(evrpnl_instance(data, None, "sequential"), source)
    n = len(inst.deliveries_pool)
    return dataclasses.replace(inst, chargers=tuple(dataclasses.replace(c, ports=n) for c in inst.chargers))


def _template(data_dir: Path):
    """The public instances' vehicle (one instance's) and the charging function of every station type."""
    from etruck_opt.importers.evrpnl import read_evrpnl

    files = sorted((data_dir / "instances").glob("*.xml"))
    base = read_evrpnl(files[0])
    funcs: dict[str, tuple] = {}
    service: set[float] = set()
    for f in files:
        d = read_evrpnl(f)
        service |= set(d.service_time_h.values())
        for k, v in d.charging_functions.items():
            funcs.setdefault(k, v)
    return base, funcs, sorted(service)


def _generate(n: int, seed: int, data_dir: Path):
    """An E-VRP-NL-like instance with `n` customers (kind, station placement and count drawn from
    `seed`), every customer reachable from the depot with the stations; as EvrpnlData, in memory."""
    import numpy as np

    from etruck_opt.importers.evrpnl import EvrpnlData

    base, funcs, service = _template(data_dir)
    rng = np.random.default_rng(seed)
    kind = int(rng.integers(3))  # 0 uniform, 1 clustered, 2 mixed
    placement = "tf"[int(rng.integers(2))]
    n_cs = max(3, int(round(n / 10)) + int(rng.integers(-2, 3)))
    side = 120.0
    rng_km = base.battery_kwh / base.consumption_kwh_per_km

    def customers(m: int) -> np.ndarray:
        if kind == 0:
            return rng.uniform(0, side, (m, 2))
        centres = rng.uniform(15, side - 15, (int(rng.integers(3, 8)), 2))
        pts = centres[rng.integers(len(centres), size=m)] + rng.normal(0, 8.0, (m, 2))
        if kind == 2:
            half = m // 2
            pts[:half] = rng.uniform(0, side, (half, 2))
        return np.clip(pts, 0, side)

    depot = rng.uniform(0, side, 2)
    cust = customers(n)
    if placement == "f":
        cs = rng.uniform(0, side, (n_cs, 2))
    else:  # p-median by Lloyd's iterations on the customers
        cs = cust[rng.choice(n, n_cs, replace=False)].copy()
        for _ in range(20):
            lab = np.argmin(((cust[:, None, :] - cs[None]) ** 2).sum(-1), axis=1)
            for k in range(n_cs):
                if (lab == k).any():
                    cs[k] = np.median(cust[lab == k], axis=0)
    # reachability: a customer within reach of the depot or of a station reachable through the stations
    hubs = [depot]
    todo = list(cs)
    grown = True
    while grown:
        grown = False
        for c in list(todo):
            if min(np.hypot(*(c - h)) for h in hubs) <= 0.95 * rng_km:
                hubs.append(c)
                todo = [x for x in todo if x is not c]
                grown = True
    hubs_a = np.array(hubs)
    for i in range(n):
        while np.hypot(*(hubs_a - cust[i]).T).min() > 0.45 * rng_km:
            cust[i] = customers(1)[0]
    coords: list[tuple[float, float]] = []
    for p in [depot, *cust, *cs]:  # distinct points (a zero travel time is not a network)
        xy = tuple(map(float, np.round(p, 2)))
        while xy in coords:
            xy = tuple(map(float, np.round(np.clip(np.array(xy) + rng.uniform(-0.5, 0.5, 2), 0, side), 2)))
        coords.append(xy)
    ids = tuple(range(len(coords)))
    types = (0,) + (1,) * n + (2,) * n_cs
    kinds = sorted(funcs)
    cs_type = {1 + n + k: kinds[int(rng.integers(len(kinds)))] for k in range(n_cs)}
    used = {v: funcs[v] for v in set(cs_type.values())}
    name = f"gen_c{n}s{n_cs}{placement}_k{kind}_s{seed}"
    return EvrpnlData(name, ids, types, tuple(coords), cs_type, base.speed_kmh, base.consumption_kwh_per_km,
                      base.battery_kwh, base.max_travel_time_h, used,
                      {i: float(service[int(rng.integers(len(service)))]) for i in range(1, n + 1)}, "generated")


def _objective(plan) -> float:
    """Driving + charging hours of a plan (the benchmark's objective); nan without a feasible plan."""
    if plan.status not in ("optimal", "feasible") or not plan.routes:
        return math.nan
    tot = plan.predicted_totals()
    return tot["routing_time_h"] + tot["charging_time_h"]


def _scale(args, data: Path) -> int:
    """Generated large instances: each method at each checkpoint, as a gap to the best plan found."""
    from etruck_opt.solvers import solve_instance

    cps = sorted(args.checkpoints)
    print(f"scale mode: reference = hgs at {args.long:g} s; methods {', '.join(args.methods)} at "
          f"{', '.join(f'{c:g}' for c in cps)} s; seed {args.seed}; gap % to the best plan found per instance")
    cols = [(m, c) for c in cps for m in args.methods]
    hdr = "".join(f"{m + '@' + format(c, 'g'):>13}" for m, c in cols)
    print(f"{'instance':<24}{'n':>5}{'cs':>4}{'best_h':>10}{'long_h':>10}{'long_sim':>9}{hdr}", flush=True)
    gaps: dict[tuple[str, float], list[float]] = {k: [] for k in cols}
    rows = []
    for idx, n in enumerate(args.sizes):
        gen = _generate(n, 1000 * args.seed + idx, data)
        inst = _pool_instance(gen, gen.name)
        long_plan = solve_instance(inst, "hgs", time_limit=args.long, seed=args.seed)
        long_obj = _objective(long_plan)
        long_sim = _simulate(inst, long_plan)[0] if math.isfinite(long_obj) else False
        objs = {}
        for m, c in cols:
            objs[(m, c)] = _objective(solve_instance(inst, m, time_limit=c, seed=args.seed))
        found = [v for v in [long_obj, *objs.values()] if math.isfinite(v)]
        best = min(found) if found else math.nan
        cells = ""
        row = dict(instance=gen.name, n=n, stations=len(gen.stations), best_h=best, long_h=long_obj, long_sim=long_sim)
        for k in cols:
            g = 100.0 * (objs[k] / best - 1.0) if math.isfinite(objs[k]) else math.nan
            row[f"{k[0]}@{k[1]:g}_gap_pct"] = g
            if math.isfinite(g):
                gaps[k].append(g)
            cells += f"{g:>13.2f}"
        rows.append(row)
        print(f"{gen.name:<24}{n:>5}{len(gen.stations):>4}{best:>10.3f}{long_obj:>10.3f}"
              f"{'yes' if long_sim else 'NO':>9}{cells}", flush=True)
    means = "".join(f"{(sum(v) / len(v) if v else math.nan):>13.2f}" for v in gaps.values())
    print(f"{'mean gap %':<24}{'':>38}{means}")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


def _public(args, data: Path) -> int:
    """The public 40 (or `--instances`) at `--time-limit`: the table of gaps to best-known."""
    from etruck_opt.errors import InstanceError
    from etruck_opt.importers.evrpnl import read_bks, read_evrpnl
    from etruck_opt.solvers import solve_instance
    from etruck_opt.solvers.registry import check_method_fits

    bks = read_bks(data)
    names = args.instances or sorted(bks)
    rows = []
    print(f"method {args.method}, time limit {args.time_limit:g} s per instance, seed {args.seed}")
    print(f"{'instance':<14}{'status':>10}{'routes':>7}{'drive_h':>9}{'charge_h':>9}{'obj_h':>9}"
          f"{'bks_h':>9}{'gap_%':>8}{'time_s':>8}{'sim_ok':>7}{'constr_%':>9}{'ortools_%':>10}")
    for name in names:
        xml = data / "instances" / f"{name}.xml"
        inst = _pool_instance(read_evrpnl(xml), xml)
        try:
            check_method_fits(inst, args.method)
        except InstanceError as exc:
            print(f"{args.method} cannot plan these instances: {exc}", file=sys.stderr)
            return 2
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per instance (default 60)")
    ap.add_argument("--instances", nargs="*", help="instance names (default: all 40)")
    ap.add_argument("--method", default="ortools", help="milp, hgs, ortools or another pool method")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--csv", help="also write the table here")
    ap.add_argument("--scale", action="store_true", help="generated large instances instead of the public 40")
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 160, 240, 320], help="customers per instance")
    ap.add_argument("--long", type=float, default=600.0, help="seconds of the reference hgs run (default 600)")
    ap.add_argument("--checkpoints", type=float, nargs="*", default=[30.0, 60.0, 300.0], help="time limits")
    ap.add_argument("--methods", nargs="*", default=["hgs", "ortools"], help="methods compared at equal time")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not data.is_dir():
        print(f"E-VRP-NL benchmark not found at {data} (pass --data DIR); skipped.", file=sys.stderr)
        return 0
    return _scale(args, data) if args.scale else _public(args, data)


if __name__ == "__main__":
    sys.exit(main())
