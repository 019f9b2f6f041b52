"""`etruck simulate`: run a policy over N scenarios; table of mean ± std, or one JSON object."""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import statistics
import sys
import time
from typing import Any, Callable, Iterator

from .cli_generate import nonneg_int
from .errors import InstanceError
from .sim.metrics import METRICS

TRACE_COLUMNS = ("scenario", "time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue")


def add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="run a policy in the stochastic simulator")
    p.add_argument("file", nargs="?", help="instance file (or use --setting to draw one per scenario)")
    p.add_argument("--policy", default="heuristic", help="heuristic | random | PLAN.json | path.py:Class | …")
    p.add_argument("--scenarios", type=int, default=1)
    p.add_argument("--seed", type=nonneg_int, default=0, help="first scenario seed (scenario s uses seed + s)")
    p.add_argument("--setting", help="draw a fresh instance per scenario (paper protocol), e.g. 10T3S")
    p.add_argument("--network", default="synthetic", help="with --setting: synthetic[:SEED] | DIR | FILE")
    p.add_argument("--mode", choices=["sequential", "flexible"])
    p.add_argument("--deterministic", action="store_true", help="switch the noise off")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--trace", help="write the event trace of every scenario to this CSV")
    p.set_defaults(run=run_simulate, trucks=None, stops=None)


def scenario_instances(args: argparse.Namespace) -> Callable[[int], Any]:
    """seed -> Instance: the file's instance, or a fresh draw of --setting per scenario."""
    if args.setting:
        from .cli_generate import setting_args
        from .generate import generate_instance
        from .network import resolve_network

        trucks, stops, mode = setting_args(args)
        net, ref = resolve_network(args.network)
        return lambda seed: generate_instance(net, trucks, stops, mode, seed, network_path=ref)
    if not args.file:
        raise InstanceError("simulate", "file", "give an instance file or --setting")
    from .instance import load_instance

    inst = load_instance(args.file)
    return lambda seed: inst


def run_simulate(args: argparse.Namespace) -> int:
    from .policies import load_policy
    from .sim.engine import Simulator
    from .sim.runner import run_episode

    if args.scenarios < 1:
        raise InstanceError("--scenarios", "scenarios", "must be ≥ 1")
    make = scenario_instances(args)
    rows: list[dict] = []
    trace: list[tuple] = []
    sim = policy = None
    for s in _progress(range(args.scenarios), "simulate", quiet=args.json and not sys.stderr.isatty()):
        seed = args.seed + s
        inst = make(seed)
        setup_s = 0.0
        if sim is None or inst is not sim.instance:
            # a new instance (or the first): planners plan it, so their solve time counts as exec time
            t0 = time.perf_counter()
            policy = load_policy(args.policy, inst, args.seed)  # the policy seed is the run seed; reset() gets the scenario
            setup_s = time.perf_counter() - t0
            sim = Simulator(inst, trace=bool(args.trace), deterministic=True if args.deterministic else None)
        m = run_episode(sim, policy, seed)
        rows.append({"scenario": seed, **m.row(), "exec_time_s": m.exec_time_s + setup_s})
        trace.extend((seed, *r) for r in sim.trace_rows)
    if args.trace:
        _write_trace(args.trace, trace)
    summary = summarize(rows)
    if args.json:
        json.dump({"policy": args.policy, "scenarios": args.scenarios, "summary": summary,
                   "success_rate": summary["success"]["mean"], "episodes": rows}, sys.stdout, default=float)
        sys.stdout.write("\n")
    else:
        print(format_table(summary, args.policy, args.scenarios))
    return 0


def summarize(rows: list[dict]) -> dict[str, dict[str, float]]:
    out = {}
    for name in (*METRICS, "failures", "steps", "plan_deviations"):
        vals = [float(r[name]) for r in rows]
        out[name] = {"mean": statistics.fmean(vals), "std": statistics.pstdev(vals) if len(vals) > 1 else 0.0}
    return out


def format_table(summary: dict, policy: str, n: int) -> str:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{policy}: {n} scenario(s)")
    table.add_column("metric")
    table.add_column("mean ± std", justify="right")
    for name, v in summary.items():
        if name == "success":
            table.add_row("success %", f"{100 * v['mean']:.1f}")
        else:
            table.add_row(name, f"{v['mean']:.3f} ± {v['std']:.3f}")
    buf = io.StringIO()
    Console(file=buf, width=100, force_terminal=False).print(table)
    return buf.getvalue().rstrip()


def _progress(items: range, label: str, quiet: bool) -> Iterator[int]:
    if quiet or len(items) < 2:
        yield from items
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), transient=True, console=_stderr_console()) as prog:
        task = prog.add_task(label, total=len(items))
        for x in items:
            yield x
            prog.advance(task)


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


def _write_trace(path: str, rows: list[tuple]) -> None:
    from .util import atomic_write_text

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(TRACE_COLUMNS)
    for r in rows:
        w.writerow([f"{x:.9g}" if isinstance(x, float) and math.isfinite(x) else x for x in r])
    atomic_write_text(path, buf.getvalue())
