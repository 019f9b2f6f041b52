"""`etruck plot charging-curve | gantt | occupancy | winratio | heatmap | routes … -o out.png|svg`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import InstanceError
from .args import OneLineParser, scenario_source

FORMATS = (".png", ".svg", ".pdf")


def register(sub) -> None:
    """Add the `plot` verb and its figure kinds."""
    p = sub.add_parser("plot", help="figures: charging curve, Gantt, occupancy, win ratio, heatmap, routes")
    kinds = p.add_subparsers(dest="figure", required=True, parser_class=OneLineParser)

    c = kinds.add_parser("charging-curve", help="CCCV vs linear: power over SoC and SoC over time (paper fig. 3)")
    c.add_argument("--peak-kw", type=float, default=50.0)
    c.add_argument("--floor-kw", type=float, default=25.0)
    c.add_argument("--efficiency", type=float, default=0.85)
    c.add_argument("--linear-kw", type=float, help="constant power of the linear model (default peak × efficiency)")
    c.add_argument("--capacity-kwh", type=float, default=400.0)
    c.add_argument("--soc0", type=float, default=0.05, help="SoC at the start of charging, 0..1")
    c.add_argument("--hours", type=float, default=12.0)
    _out(c)
    c.set_defaults(run=_charging)

    for name, helptext, fn in (("gantt", "fleet Gantt chart of truck states over time", _gantt),
                               ("occupancy", "ports in use and queue length over time", _occupancy),
                               ("routes", "route map on the network (MDS layout without coordinates)", _routes)):
        q = kinds.add_parser(name, help=helptext)
        q.add_argument("trace", nargs="?", help="trace CSV of `etruck simulate --trace` (or simulate here)")
        q.add_argument("--instance", help="instance file (to simulate, and for routes)")
        q.add_argument("--setting", help="draw an instance instead, e.g. 10T3S (with --network, --seed)")
        q.add_argument("--network", default="synthetic")
        q.add_argument("--policy", default="heuristic")
        q.add_argument("--seed", type=int, default=0, help="scenario seed (and, with --setting, instance seed)")
        q.add_argument("--scenario", type=int, help="which scenario of a trace CSV (default: the first)")
        if name == "occupancy":
            q.add_argument("--top", type=int, default=5, help="how many of the busiest stations")
        _out(q)
        q.set_defaults(run=fn, trucks=None, stops=None, mode=None)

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
    p.add_argument("-o", "--output", required=True, help="figure file: .png, .svg or .pdf")


def _check_out(path: str) -> None:
    if Path(path).suffix.lower() not in FORMATS:
        raise InstanceError(path, "-o", f"the figure file must end in {', '.join(FORMATS)}")


def _save(ax, args: argparse.Namespace) -> int:
    from ..plots import save

    save(ax, args.output)
    print(f"{args.output}: {args.figure}", file=sys.stderr)
    return 0


def _charging(args: argparse.Namespace) -> int:
    from ..plots import charging_figure

    _check_out(args.output)
    if not 0.0 <= args.soc0 < 1.0:
        raise InstanceError("--soc0", "soc0", "must be in [0, 1)")
    if (args.peak_kw <= 0 or args.floor_kw < 0 or not 0 < args.efficiency <= 1 or args.capacity_kwh <= 0
            or args.hours <= 0):
        raise InstanceError("--peak-kw", "charging", "powers, capacity and hours must be > 0 and efficiency in (0, 1]")
    fig = charging_figure(peak_kw=args.peak_kw, floor_kw=args.floor_kw, efficiency=args.efficiency,
                          linear_kw=args.linear_kw, capacity_kwh=args.capacity_kwh, soc0=args.soc0, hours=args.hours)
    return _save(fig, args)


def _instance_and_trace(args: argparse.Namespace, need_instance: bool = False):
    """(instance or None, trace): read a trace CSV, or simulate one episode of --policy."""
    import pandas as pd

    inst = None
    if args.instance or args.setting:
        ns = argparse.Namespace(setting=args.setting, network=args.network, file=args.instance,
                                trucks=None, stops=None, mode=None)
        inst = scenario_source(ns).make(args.seed)
    if args.trace:
        try:
            trace = pd.read_csv(args.trace, dtype={"truck": str, "node": str})
        except (OSError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            raise InstanceError(args.trace, "(file)", f"not a readable trace CSV ({type(exc).__name__})") from None
        missing = {"time_h", "truck", "event", "node"} - set(trace.columns)
        if missing:
            raise InstanceError(args.trace, sorted(missing)[0], "column missing: not an `etruck simulate --trace` CSV")
        if args.scenario is not None and "scenario" in trace.columns and args.scenario not in set(trace["scenario"]):
            raise InstanceError(args.trace, "--scenario", f"no scenario {args.scenario} in the trace")
        if need_instance and inst is None:
            raise InstanceError(args.trace, "--instance",
                                "a route map needs the instance too (--instance or --setting)")
        return inst, trace
    if inst is None:
        raise InstanceError(args.figure, "trace", "give a trace CSV, or --instance / --setting to simulate one")
    from ..policies import load_policy
    from ..sim.engine import Simulator
    from ..sim.runner import run_episode

    sim = Simulator(inst, trace=True)
    run_episode(sim, load_policy(args.policy, inst, args.seed), args.seed)
    args.scenario = None
    return inst, sim.trace_rows


def _gantt(args: argparse.Namespace) -> int:
    from ..plots import gantt

    _check_out(args.output)
    _, trace = _instance_and_trace(args)
    return _save(gantt(trace, scenario=args.scenario), args)


def _occupancy(args: argparse.Namespace) -> int:
    from ..plots import occupancy

    _check_out(args.output)
    _, trace = _instance_and_trace(args)
    return _save(occupancy(trace, scenario=args.scenario, top=args.top), args)


def _routes(args: argparse.Namespace) -> int:
    from ..plots import route_map

    _check_out(args.output)
    if not (args.instance or args.setting):
        raise InstanceError("routes", "--instance", "a route map needs --instance FILE or --setting")
    inst, trace = _instance_and_trace(args, need_instance=True)
    return _save(route_map(inst, trace=trace, scenario=args.scenario), args)


def _winratio(args: argparse.Namespace) -> int:
    from ..evaluate import read_results
    from ..plots import winratio_bars
    from ..report import win_ratio

    _check_out(args.output)
    df, _ = read_results(args.results)
    return _save(winratio_bars(win_ratio(df)), args)


def _heatmap(args: argparse.Namespace) -> int:
    import pandas as pd

    from ..plots import heatmap

    _check_out(args.output)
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
