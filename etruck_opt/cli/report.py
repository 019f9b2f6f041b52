"""`etruck report RESULTS`: the paper's tables from evaluation results."""
from __future__ import annotations

import argparse
import sys

from ..errors import InstanceError
from .args import output_path


def register(sub) -> None:
    """Add the `report` verb."""
    r = sub.add_parser("report", help="the paper's tables from evaluation results")
    r.add_argument("results", help="parquet written by `etruck evaluate`")
    r.add_argument("--reference", help="method for the normalized reward (default: milp if present, else the first)")
    r.add_argument("--format", choices=["markdown", "latex", "csv"], default="markdown")
    r.add_argument("--methods", help="comma-separated subset of methods (in this order)")
    r.add_argument("-o", "--output", type=output_path, help="write the report here instead of stdout")
    r.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Write the report of the results (the --methods subset, in that order) to --output or stdout."""
    from ..evaluate import read_results
    from ..report import report
    from ..util import atomic_write_text

    df, _ = read_results(args.results)
    if args.methods:
        from ..evaluate import split_methods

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
