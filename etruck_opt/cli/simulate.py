"""`etruck simulate`: run a policy over N scenarios; table of mean ± std, or one JSON object."""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from dataclasses import asdict
from typing import Iterator

from ..errors import InstanceError
from .args import output_path, positive_int, scenario_source, seed_int

TRACE_COLUMNS = ("scenario", "time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue")


def register(sub) -> None:
    """Add the `simulate` verb."""
    p = sub.add_parser("simulate", help="run a policy in the stochastic simulator")
    p.add_argument("file", nargs="?", help="instance file (or use --setting to draw one per scenario)")
    p.add_argument("--policy", default="heuristic", help="heuristic | random | PLAN.json | path.py:Class | …")
    p.add_argument("--scenarios", type=positive_int, default=1)
    p.add_argument("--seed", type=seed_int, default=0, help="first scenario seed (scenario s uses seed + s)")
    p.add_argument("--setting", help="draw a fresh instance per scenario (paper protocol), e.g. 10T3S")
    p.add_argument("--network", default="synthetic", help="with --setting: synthetic[:SEED] | DIR | FILE")
    p.add_argument("--mode", choices=["sequential", "flexible"])
    p.add_argument("--deterministic", action="store_true", help="switch the noise off")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--trace", type=output_path, help="write the event trace of every scenario to this CSV")
    p.add_argument("--force", action="store_true",
                   help="follow a saved plan even if it was made for another instance")
    p.set_defaults(run=run, trucks=None, stops=None)


def run(args: argparse.Namespace) -> int:
    """Simulate the scenarios and print their summary (and write the trace)."""
    from ..policies import load_policy
    from ..policies.planned import follow_saved_plan, instance_to_run, saved_plan_path
    from ..sim.engine import Simulator
    from ..sim.metrics import summarize
    from ..sim.runner import run_episode

    if args.scenarios < 1:
        raise InstanceError("--scenarios", "scenarios", "must be ≥ 1")
    source = scenario_source(args)
    rows: list[dict] = []
    trace: list[tuple] = []
    sim = policy = planned_for = None
    warned: set[str] = set()
    for s in _progress(range(args.scenarios), "simulate", quiet=args.json and not sys.stderr.isatty()):
        seed = args.seed + s
        inst = source.make(seed)
        setup_s = 0.0
        if sim is None or inst is not planned_for:
            # a new instance (or the first): planners plan it, so their solve time counts as exec time
            t0 = time.perf_counter()
            # the policy seed is the run seed; reset() gets the scenario
            plan_path = saved_plan_path(args.policy)
            if plan_path is not None and args.force:
                policy = follow_saved_plan(plan_path, inst, force=True)
            else:
                policy = load_policy(args.policy, inst, args.seed)
            setup_s = time.perf_counter() - t0
            _say_if_planless(policy, args.policy, warned)
            sim = Simulator(instance_to_run(inst, policy, args.policy), trace=bool(args.trace),
                            deterministic=True if args.deterministic else None)
            planned_for = inst
        m = run_episode(sim, policy, seed)
        rows.append({"scenario": seed, **m.row(), "exec_time_s": m.exec_time_s + setup_s})
        trace.extend((seed, *r) for r in sim.trace_rows)
    if args.trace:
        _write_trace(args.trace, trace)
    summary = {name: asdict(spread) for name, spread in summarize(rows).items()}
    if args.json:
        from ..plan import json_safe

        out = {"policy": args.policy, "scenarios": args.scenarios, "summary": summary,
               "success_rate": summary["success"]["mean"], "episodes": rows}
        sys.stdout.write(json.dumps(json_safe(out), allow_nan=False, default=float) + "\n")
    else:
        print(format_table(summary, args.policy, args.scenarios))
    return 0


def _say_if_planless(policy: object, spec: str, warned: set[str]) -> None:
    """One stderr line when a plan-following policy got no plan (its decisions are then improvised,
    not the planner's) or a partial one (the trucks it leaves out are not run)."""
    plan = getattr(policy, "plan", None)
    left_out = getattr(plan, "unplanned", ())
    if left_out and plan.routes:
        names = ", ".join(t for t, _ in left_out[:5]) + (" …" if len(left_out) > 5 else "")
        text = (f"{spec}: plan: partial: {len(left_out)} truck(s) have no route and are not run ({names}); "
                f"the results below are those of the {len(plan.routes)} planned")
        if text not in warned:
            warned.add(text)
            sys.stderr.write(text + "\n")
        return
    if plan is None or getattr(plan, "routes", True) or not hasattr(plan, "status"):
        return
    text = (f"{spec}: plan: the planner returned no plan ({plan.status}: {plan.reason or 'no reason given'}); "
            "the results below are the follower's fallback decisions, not a plan's")
    if text not in warned:
        warned.add(text)
        sys.stderr.write(text + "\n")


def format_table(summary: dict[str, dict[str, float]], policy: str, n: int) -> str:
    """The simulate table: one row per metric, mean ± std (success as a percentage)."""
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
    from ..util import atomic_write_text

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(TRACE_COLUMNS)
    for r in rows:
        w.writerow([f"{x:.9g}" if isinstance(x, float) and math.isfinite(x) else x for x in r])
    atomic_write_text(path, buf.getvalue())
