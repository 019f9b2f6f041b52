"""`etruck evaluate`, `etruck report`, `etruck generalize`."""
from __future__ import annotations

import argparse
import io
import json
import sys
import time

from .errors import InstanceError


def add(sub) -> None:
    p = sub.add_parser("evaluate", help="every method on the same scenarios → one row per (scenario, method)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--setting", help="paper setting(s) drawn per scenario, e.g. 10T3S or 1T3S,5T3S,10T3S")
    src.add_argument("--instances", nargs="+", metavar="GLOB", help="instance file(s) or glob(s)")
    p.add_argument("--network", default="synthetic", help="with --setting: synthetic[:SEED] | DIR | FILE")
    p.add_argument("--mode", choices=["sequential", "flexible"], help="with --setting (default as `etruck generate`)")
    p.add_argument("--methods", required=True, help="comma-separated policy specs, e.g. milp,heuristic,graphppo")
    p.add_argument("--scenarios", type=int, default=200)
    p.add_argument("--seed", type=int, default=0, help="scenario s uses seed + s, for every method")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--backend", choices=["processes", "ray"], default="processes")
    p.add_argument("--ray-address", help="an existing Ray cluster (e.g. auto, ray://HOST:10001); default: local Ray")
    p.add_argument("--deterministic", action="store_true", help="switch the noise off")
    p.add_argument("-o", "--output", required=True, help="results parquet (resumed when it exists)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(run=run_evaluate)

    r = sub.add_parser("report", help="the paper's tables from evaluation results")
    r.add_argument("results", help="parquet written by `etruck evaluate`")
    r.add_argument("--reference", help="method for the normalized reward (default: milp if present, else the first)")
    r.add_argument("--format", choices=["markdown", "latex", "csv"], default="markdown")
    r.add_argument("--methods", help="comma-separated subset of methods (in this order)")
    r.add_argument("-o", "--output", help="write the report here instead of stdout")
    r.set_defaults(run=run_report)

    g = sub.add_parser("generalize", help="one policy over a trucks × stops grid vs a reference")
    g.add_argument("--method", required=True, help="the policy to test")
    g.add_argument("--reference", required=True, help="the method it is compared to (e.g. milp, heuristic)")
    g.add_argument("--trucks", default="1,25,50,75,100,125,150,175,200", help="e.g. 1,25,50 or 1-5")
    g.add_argument("--stops", default="1-8")
    g.add_argument("--scenarios", type=int, default=50)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--network", default="synthetic")
    g.add_argument("--workers", type=int, default=1)
    g.add_argument("--backend", choices=["processes", "ray"], default="processes")
    g.add_argument("--ray-address")
    g.add_argument("-o", "--output", required=True, help="results parquet of all cells (resumable)")
    g.add_argument("--table", help="also write the grid table (.csv, .parquet or .md)")
    g.add_argument("--heatmap", help="also write the two heatmaps (.png / .svg)")
    g.set_defaults(run=run_generalize)


def run_evaluate(args: argparse.Namespace) -> int:
    from .evaluate import evaluate, summary

    source = [s.strip() for s in args.setting.split(",") if s.strip()] if args.setting else args.instances
    t0 = time.perf_counter()
    df = evaluate(source, args.methods, scenarios=args.scenarios, seed=args.seed, workers=args.workers,
                  backend=args.backend, ray_address=args.ray_address, output=args.output, network=args.network,
                  mode=args.mode, deterministic=args.deterministic)
    elapsed = time.perf_counter() - t0
    s = summary(df)
    if args.json:
        json.dump({"output": args.output, "rows": len(df), "elapsed_s": elapsed,
                   "summary": s.to_dict(orient="records")}, sys.stdout, default=float)
        sys.stdout.write("\n")
    else:
        from rich.console import Console
        from rich.table import Table

        table = Table(title=f"{args.output}: {len(df)} rows in {elapsed:.1f} s")
        for col in ("instance", "method", "rows", "reward", "success %", "exec s (mean)", "wall s (sum)"):
            table.add_column(col, justify="left" if col in ("instance", "method") else "right")
        for r in s.itertuples():
            table.add_row(r.instance, r.method, str(r.rows), f"{r.reward:.1f}", f"{r.success:.1f}",
                          f"{r.exec_time_s:.4f}", f"{r.wall_time_s:.2f}")
        buf = io.StringIO()
        Console(file=buf, width=110, force_terminal=False).print(table)
        sys.stderr.write(buf.getvalue())
    return 0


def run_report(args: argparse.Namespace) -> int:
    from .evaluate import read_results
    from .report import report
    from .util import atomic_write_text

    df, _ = read_results(args.results)
    if args.methods:
        from .evaluate import split_methods

        wanted = split_methods(args.methods)
        missing = [m for m in wanted if m not in set(df["method"])]
        if missing:
            raise InstanceError(args.results, "--methods", f"no rows for {', '.join(missing)}")
        df = df[df["method"].isin(wanted)]
        # a stable sort by method keeps the instances in their order and puts the methods in this one
        df = df.assign(_o=df["method"].map(wanted.index)).sort_values("_o", kind="mergesort").drop(columns="_o")
    text = report(df, args.reference, args.format)
    if args.output:
        atomic_write_text(args.output, text + "\n")
        print(f"{args.output}: report of {len(df)} rows", file=sys.stderr)
    else:
        print(text)
    return 0


def run_generalize(args: argparse.Namespace) -> int:
    from .generalization import generalization_grid, grid_heatmaps, grid_markdown, parse_int_list

    grid = generalization_grid(args.method, args.reference, parse_int_list(args.trucks, "--trucks"),
                               parse_int_list(args.stops, "--stops"), scenarios=args.scenarios, seed=args.seed,
                               network=args.network, workers=args.workers, backend=args.backend,
                               ray_address=args.ray_address, output=args.output)
    if args.table:
        _write_table(grid, args.table)
    if args.heatmap:
        from .plots import save

        save(grid_heatmaps(grid, args.method, args.reference), args.heatmap)
    print(f"## {args.method} vs {args.reference}: normalized reward\n\n{grid_markdown(grid)}\n\n"
          f"## win ratio (%)\n\n{grid_markdown(grid, 'win_ratio', 1)}")
    return 0


def _write_table(grid, path: str) -> None:
    from .util import atomic_write_bytes, atomic_write_text

    if path.endswith(".parquet"):
        buf = io.BytesIO()
        grid.to_parquet(buf, index=False)
        atomic_write_bytes(path, buf.getvalue())
    elif path.endswith(".md"):
        from .generalization import grid_markdown

        atomic_write_text(path, grid_markdown(grid) + "\n\n" + grid_markdown(grid, "win_ratio", 1) + "\n")
    else:
        atomic_write_text(path, grid.to_csv(index=False))
