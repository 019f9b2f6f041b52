"""`etruck plot charging-curve | gantt | occupancy | routes | winratio | heatmap … -o out.png|svg|pdf`."""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InstanceError
from .args import (
    OneLineParser,
    nonneg_float,
    nonneg_int,
    output_path,
    positive_float,
    positive_int,
    scenario_source,
    seed_int,
    unit_float,
)

FORMATS = (".png", ".svg", ".pdf")


def register(sub) -> None:
    """Add the `plot` verb and its figure kinds."""
    p = sub.add_parser("plot", help="figures: charging curve, Gantt, occupancy, routes, win ratio, heatmap")
    kinds = p.add_subparsers(dest="figure", required=True, parser_class=OneLineParser)
    fmt = argparse.ArgumentDefaultsHelpFormatter

    c = kinds.add_parser("charging-curve", formatter_class=fmt,
                         help="power over SoC and SoC over time: an instance's charger, or CCCV vs linear")
    c.add_argument("--instance", help="instance file: draw one of its chargers (with --charger, --truck)")
    c.add_argument("--charger", help="with --instance: the charger's node (default: its first charger)")
    c.add_argument("--truck", help="with --instance: the truck whose battery is charged (default: the first)")
    c.add_argument("--peak-kw", type=positive_float, default=50.0, help="without --instance: CCCV peak power")
    c.add_argument("--floor-kw", type=nonneg_float, default=25.0, help="without --instance: CCCV floor power")
    c.add_argument("--efficiency", type=unit_float, default=0.85, help="without --instance")
    c.add_argument("--linear-kw", type=positive_float,
                   help="constant power of the linear model (default peak × efficiency)")
    c.add_argument("--capacity-kwh", type=positive_float,
                   help="battery size (default: the truck's with --instance, else 400)")
    c.add_argument("--soc0", type=float, default=0.05, help="SoC at the start of charging, 0..1")
    c.add_argument("--hours", type=positive_float, help="length of the SoC-over-time axis (default: until full)")
    _out(c)
    c.set_defaults(run=_charging)

    for name, helptext, fn in (("gantt", "fleet Gantt chart of truck states over time", _gantt),
                               ("occupancy", "ports in use and queue length over time, per station", _occupancy),
                               ("routes", "route map of a saved plan or a trace (MDS layout without coordinates)",
                                _routes)):
        q = kinds.add_parser(name, help=helptext, formatter_class=fmt)
        q.add_argument("trace", nargs="?", help="trace CSV of `etruck simulate --trace` (or simulate here)")
        q.add_argument("--instance", help="instance file (to simulate; with a trace: names, ports, the map)")
        q.add_argument("--setting", help="draw an instance instead, e.g. 10T3S (with --network, --seed)")
        q.add_argument("--network", default="synthetic", help="with --setting: synthetic[:SEED] | DIR | FILE")
        q.add_argument("--policy", help="policy to simulate (default heuristic); with a trace, only its label")
        q.add_argument("--seed", type=seed_int, default=0, help="scenario seed when simulating here")
        q.add_argument("--scenario", type=int, help="which scenario of a trace CSV (default: the first)")
        q.add_argument("--title", help="replace the figure's title")
        if name == "occupancy":
            q.add_argument("--top", type=positive_int, default=5, help="how many of the busiest stations")
            q.add_argument("--stations", metavar="NODES", help="comma-separated charger nodes instead of the busiest")
        if name == "routes":
            q.add_argument("--plan", help="plan JSON of `etruck solve -o` to draw (needs --instance)")
            q.add_argument("--trucks", dest="only_trucks", metavar="IDS", help="comma-separated truck ids to draw")
            q.add_argument("--max-trucks", type=nonneg_int, default=0, help="draw the first N trucks (0: all)")
            q.add_argument("--whole-network", action="store_true", help="frame the whole network, not the routes")
        _out(q)
        q.set_defaults(run=fn, file=None, trucks=None, stops=None, mode=None)

    w = kinds.add_parser("winratio", help="episode-wise win ratio bars from evaluation results")
    w.add_argument("results", help="parquet of `etruck evaluate`")
    _out(w)
    w.set_defaults(run=_winratio)

    h = kinds.add_parser("heatmap", help="generalisation heatmap from a grid table or grid results")
    h.add_argument("table", help="grid table (.csv/.parquet from `etruck generalize --table`) or its results parquet")
    h.add_argument("--value", default="normalized_reward",
                   choices=["normalized_reward", "win_ratio", "reward_ratio_of_means", "success_policy"])
    h.add_argument("--method", help="with a results parquet: the policy")
    h.add_argument("--reference", help="with a results parquet: the reference")
    _out(h)
    h.set_defaults(run=_heatmap)


def _out(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, type=output_path, help="figure file: .png, .svg or .pdf")
    p.add_argument("--dpi", type=positive_int, default=150, help="resolution of a .png")


def _check_out(path: str, dpi: int = 150) -> None:
    if Path(path).suffix.lower() not in FORMATS:
        raise InstanceError(path, "-o", f"the figure file must end in {', '.join(FORMATS)}")
    if not 20 <= dpi <= 1200:
        raise InstanceError("--dpi", "dpi", "must be in 20..1200")


def _save(ax, args: argparse.Namespace, note: str = "") -> int:
    from ..plots import save

    save(ax, args.output, dpi=args.dpi)
    print(f"{args.output}: {args.figure}" + (f" ({note})" if note else ""), file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------- charging curve

def _charging(args: argparse.Namespace) -> int:
    from ..plots import charging_figure

    _check_out(args.output, args.dpi)
    if not 0.0 <= args.soc0 < 1.0:
        raise InstanceError("--soc0", "soc0", "must be in [0, 1)")
    common = dict(linear_kw=args.linear_kw, soc0=args.soc0, hours=args.hours)
    if args.instance is None:
        if args.charger or args.truck:
            raise InstanceError("--charger", "instance", "--charger and --truck need --instance FILE")
        fig = charging_figure(peak_kw=args.peak_kw, floor_kw=args.floor_kw, efficiency=args.efficiency,
                              capacity_kwh=args.capacity_kwh or 400.0, **common)
        return _save(fig, args)
    from ..instance import load_instance
    from ..plots import describe_curve

    inst = load_instance(args.instance)
    if not inst.chargers:
        raise InstanceError(args.instance, "chargers", "the instance has no charger to draw")
    nodes = [ch.node for ch in inst.chargers]
    if args.charger is not None and args.charger not in nodes:
        raise InstanceError(args.instance, "--charger", f"no charger at {args.charger!r} (chargers: "
                            f"{_some(nodes)})")
    charger = inst.chargers[nodes.index(args.charger)] if args.charger else inst.chargers[0]
    ids = [t.id for t in inst.trucks]
    if args.truck is not None and args.truck not in ids:
        raise InstanceError(args.instance, "--truck", f"no truck {args.truck!r} (trucks: {_some(ids)})")
    truck = inst.trucks[ids.index(args.truck)] if args.truck else (inst.trucks[0] if inst.trucks else None)
    fleet = dict(inst.fleet)
    capacity = args.capacity_kwh or (truck.battery_kwh if truck else fleet.get("battery_kwh", 400.0))
    who = f"truck {truck.id}, " if truck and not args.capacity_kwh else ""
    title = (f"{inst.name}: charger {charger.node} ({charger.ports} ports, {describe_curve(charger.curve)}), "
             f"{who}{capacity:g} kWh battery")
    fig = charging_figure(curve=charger.curve, capacity_kwh=capacity, title=title, **common)
    note = f"charger {charger.node}" + ("" if args.charger else f", the first of {len(nodes)}; --charger picks")
    return _save(fig, args, note)


def _some(names: list[str], k: int = 8) -> str:
    return ", ".join(names[:k]) + (f", … ({len(names)} in all)" if len(names) > k else "")


# ---------------------------------------------------------------------------- traces

@dataclass(frozen=True)
class Traced:
    """What a trace figure needs: the instance (None when not given), the trace, the policy's name
    (None when unknown), the scenario and where the trace came from."""

    instance: Any
    trace: Any
    policy: str | None
    scenario: int | None
    source: str


def _instance_and_trace(args: argparse.Namespace, need_instance: bool = False) -> Traced:
    """Read a trace CSV (and the instance it was run on), or simulate one episode of --policy."""
    import pandas as pd

    if args.instance and args.setting:
        raise InstanceError("--instance", "instance", "give --instance or --setting, not both")
    source = None
    if args.instance or args.setting:
        ns = argparse.Namespace(setting=args.setting, network=args.network, file=args.instance,
                                trucks=None, stops=None, mode=None)
        source = scenario_source(ns)
    if not args.trace:
        if source is None:
            raise InstanceError(args.figure, "trace", "give a trace CSV, or --instance / --setting to simulate one")
        from ..policies import load_policy
        from ..sim.engine import Simulator
        from ..sim.runner import run_episode

        policy = args.policy or "heuristic"
        inst = source.make(args.seed)
        sim = Simulator(inst, trace=True)
        run_episode(sim, load_policy(policy, inst, args.seed), args.seed)
        return Traced(inst, sim.trace_rows, policy, args.seed, "simulated")
    try:
        trace = pd.read_csv(args.trace, dtype={"truck": str, "node": str})
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InstanceError(args.trace, "(file)", f"not a readable trace CSV ({type(exc).__name__})") from None
    missing = [c for c in ("time_h", "truck", "event", "node", "energy_kwh", "ports_in_use", "queue")
               if c not in trace.columns]
    if missing:
        raise InstanceError(args.trace, missing[0], "column missing: not an `etruck simulate --trace` CSV")
    if trace.empty:
        raise InstanceError(args.trace, "(rows)", "the trace holds no rows")
    if pd.to_numeric(trace["time_h"], errors="coerce").isna().any():
        raise InstanceError(args.trace, "time_h", "must be a number on every row")
    scenario = args.scenario
    if "scenario" in trace.columns:
        if scenario is not None and scenario not in set(trace["scenario"]):
            raise InstanceError(args.trace, "--scenario", f"no scenario {scenario} in the trace")
        scenario = int(trace["scenario"].iloc[0]) if scenario is None else scenario
        trace = trace[trace["scenario"] == scenario]
    if need_instance and source is None:
        raise InstanceError(args.trace, "--instance", "a route map needs the instance too (--instance or --setting)")
    inst = source.make(scenario if scenario is not None else args.seed) if source is not None else None
    if inst is not None:
        known = {t.id for t in inst.trucks}
        stray = sorted(set(trace["truck"]) - known) if known else []
        nodes = set(inst.network.nodes)
        stray_nodes = sorted(set(trace["node"]) - nodes)
        if stray or stray_nodes:
            what = f"truck {stray[0]}" if stray else f"node {stray_nodes[0]}"
            raise InstanceError(args.trace, "truck" if stray else "node",
                                f"{what} is not in {inst.name} (a trace of another instance?)")
    return Traced(inst, trace, args.policy, scenario, Path(args.trace).name)


def _trace_error(args: argparse.Namespace, exc: ValueError) -> InstanceError:
    return InstanceError(args.trace or args.figure, "ports_in_use", str(exc))


def _gantt(args: argparse.Namespace) -> int:
    from ..plots import gantt

    _check_out(args.output, args.dpi)
    tr = _instance_and_trace(args)
    label = tr.instance if tr.instance is not None else (tr.source if args.trace else None)
    return _save(gantt(tr.trace, scenario=tr.scenario, policy=tr.policy, instance=label, title=args.title), args)


def _occupancy(args: argparse.Namespace) -> int:
    from ..plots import occupancy_figure

    _check_out(args.output, args.dpi)
    tr = _instance_and_trace(args)
    stations = [s.strip() for s in args.stations.split(",") if s.strip()] if args.stations else None
    if stations is not None:
        from ..plots import trace_frame

        df = trace_frame(tr.trace, tr.scenario)
        seen = set(df.loc[df["ports_in_use"].notna(), "node"])
        known = {c.node for c in tr.instance.chargers} if tr.instance is not None else seen
        for s in stations:
            if s not in known:
                where = tr.instance.name if tr.instance is not None else "the trace"
                raise InstanceError("--stations", "stations", f"{s} is not a charger of {where}")
            if s not in seen:
                raise InstanceError("--stations", "stations", f"no truck came to charger {s} in this trace")
    try:
        fig = occupancy_figure(tr.trace, instance=tr.instance, stations=stations, top=args.top,
                               scenario=tr.scenario, title=args.title)
    except ValueError as exc:
        raise _trace_error(args, exc) from None
    notes = []
    if tr.instance is None:
        notes.append("no --instance: the port-capacity line is left out")
    return _save(fig, args, "; ".join(notes))


def _routes(args: argparse.Namespace) -> int:
    from ..plots import route_map

    _check_out(args.output, args.dpi)
    if not (args.instance or args.setting):
        raise InstanceError("routes", "--instance", "a route map needs --instance FILE or --setting")
    plan = None
    if args.plan:
        if args.trace:
            raise InstanceError(args.plan, "--plan", "give a plan or a trace, not both")
        from ..plan import Plan

        plan = Plan.load(args.plan)
        ns = argparse.Namespace(setting=args.setting, network=args.network, file=args.instance,
                                trucks=None, stops=None, mode=None)
        inst = scenario_source(ns).make(args.seed)
        _check_plan(plan, inst, args.plan)
        trace, scenario = None, None
    else:
        tr = _instance_and_trace(args, need_instance=True)
        inst, trace, scenario = tr.instance, tr.trace, tr.scenario
    only = [t.strip() for t in args.only_trucks.split(",") if t.strip()] if args.only_trucks else None
    try:
        ax = route_map(inst, trace=trace, plan=plan, scenario=scenario, trucks=only,
                       max_trucks=args.max_trucks or None, title=args.title, zoom=not args.whole_network)
    except ValueError as exc:
        raise InstanceError(args.plan or args.trace or args.instance, "--trucks", str(exc)) from None
    if plan is not None:
        total = len(plan.routes)
    else:
        from ..plots import trace_frame

        total = trace_frame(trace, scenario)["truck"].nunique()
    drawn = len(only) if only else min(total, args.max_trucks or total)
    notes = [f"{drawn} of {total} trucks drawn"] if drawn < total else []
    if plan is not None and plan.instance and plan.instance != inst.name:
        notes.append(f"the plan names instance {plan.instance!r}, drawn on {inst.name!r}")
    return _save(ax, args, "; ".join(notes))


def _check_plan(plan, inst, path: str) -> None:
    """A plan drawn on an instance must name its trucks and nodes."""
    trucks = {t.id for t in inst.trucks}
    nodes = inst.network.index
    for k, r in enumerate(plan.routes):
        if trucks and r.truck not in trucks:
            raise InstanceError(path, f"routes[{k}].truck", f"{r.truck!r} is not a truck of {inst.name} "
                                "(a plan of another instance?)")
        for j, s in enumerate(r.steps):
            if s.node not in nodes:
                raise InstanceError(path, f"routes[{k}].steps[{j}].node", f"{s.node!r} is not a node of {inst.name}")
    if not plan.routes:
        raise InstanceError(path, "routes", f"the plan has no routes (status {plan.status}"
                            + (f": {plan.reason}" if plan.reason else "") + ")")


# ---------------------------------------------------------------------------- evaluation figures

def _winratio(args: argparse.Namespace) -> int:
    from ..evaluate import read_results
    from ..plots import winratio_bars
    from ..report import win_ratio

    _check_out(args.output, args.dpi)
    df, _ = read_results(args.results)
    return _save(winratio_bars(win_ratio(df)), args)


def _heatmap(args: argparse.Namespace) -> int:
    import pandas as pd

    from ..plots import heatmap

    _check_out(args.output, args.dpi)
    path = args.table
    if not Path(path).is_file():
        raise InstanceError(path, "(file)", "no such file")
    if path.endswith(".parquet"):
        from ..evaluate import KEY_COLUMNS

        try:
            table = pd.read_parquet(path)
        except Exception as exc:  # noqa: BLE001
            raise InstanceError(path, "(file)", f"not a readable parquet file ({type(exc).__name__})") from None
        if set(KEY_COLUMNS) <= set(table.columns):  # raw results of `etruck generalize -o`
            from ..generalization import grid_table

            methods = list(dict.fromkeys(table["method"]))
            if not (args.method and args.reference) and len(methods) != 2:
                raise InstanceError(path, "--method", "give --method and --reference (the results hold "
                                    f"{', '.join(methods)})")
            table = grid_table(table, args.method or methods[0], args.reference or methods[1])
    else:
        try:
            table = pd.read_csv(path)
        except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise InstanceError(path, "(file)", f"not a readable CSV ({type(exc).__name__})") from None
    for col in ("trucks", "stops", args.value):
        if col not in table.columns:
            raise InstanceError(path, col, "column missing: not a generalisation table")
    return _save(heatmap(table, args.value), args)
