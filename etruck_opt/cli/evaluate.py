"""`etruck evaluate`: every method on the same scenarios → one row per (scenario, method)."""
from __future__ import annotations

import argparse
import io
import json
import sys
import time

from .args import output_path, positive_int, seed_int


def register(sub) -> None:
    """Add the `evaluate` verb."""
    p = sub.add_parser("evaluate", help="every method on the same scenarios → one row per (scenario, method)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--setting", help="paper setting(s) drawn per scenario, e.g. 10T3S or 1T3S,5T3S,10T3S")
    src.add_argument("--instances", nargs="+", metavar="GLOB", help="instance file(s) or glob(s)")
    p.add_argument("--network", default="synthetic", help="with --setting: synthetic[:SEED] | DIR | FILE")
    p.add_argument("--mode", choices=["sequential", "flexible"], help="with --setting (default as `etruck generate`)")
    p.add_argument("--methods", required=True, help="comma-separated policy specs, e.g. milp,heuristic,graphppo")
    p.add_argument("--scenarios", type=positive_int, default=200)
    p.add_argument("--seed", type=seed_int, default=0, help="scenario s uses seed + s, for every method")
    p.add_argument("--workers", type=positive_int, default=1)
    p.add_argument("--backend", choices=["processes", "ray"], default="processes")
    p.add_argument("--ray-address", help="an existing Ray cluster (e.g. auto, ray://HOST:10001); default: local Ray")
    p.add_argument("--deterministic", action="store_true", help="switch the noise off")
    p.add_argument("-o", "--output", type=output_path, required=True,
                   help="results parquet (resumed when it exists and its rows were made by the same run: same "
                        "--seed, instances, methods, noise and etruck version; else refused)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate, then print the per (instance, method) summary as a table on stderr or JSON on stdout."""
    from ..evaluate import evaluate, summary

    source = [s.strip() for s in args.setting.split(",") if s.strip()] if args.setting else args.instances
    t0 = time.perf_counter()
    df = evaluate(source, args.methods, scenarios=args.scenarios, seed=args.seed, workers=args.workers,
                  backend=args.backend, ray_address=args.ray_address, output=args.output, network=args.network,
                  mode=args.mode, deterministic=args.deterministic)
    elapsed = time.perf_counter() - t0
    s = summary(df)
    if args.json:
        from ..plan import json_safe

        out = {"output": args.output, "rows": len(df), "elapsed_s": elapsed, "summary": s.to_dict(orient="records")}
        sys.stdout.write(json.dumps(json_safe(out), allow_nan=False, default=float) + "\n")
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
