"""Regenerate the paper's three result tables on the California network with our methods.

    python benchmarks/paper_tables.py -o paper_tables.md [--methods heuristic,random] [--scenarios 200]
        [--scenarios-1t20s 100] [--settings 1T3S,5T3S,10T3S,30T3S,50T3S,100T3S] [--scenarios-at 100T3S=20]
        [--methods-scales M,…] [--methods-1t20s M,…] [--workers 2]
        [--backend processes|ray] [--network DIR] [--results-dir DIR] [--reference milp]

Tables (markdown, each with the paper's published figures beside ours, from PAPER_FACTS.md):
  1. 10T3S in detail over `--scenarios` scenarios (mean ± std of every metric),
  2. the fleet scales: normalized reward (success %) for each setting, plus the win ratio,
  3. 1T20S (one truck, 20 deliveries, flexible order) over `--scenarios-1t20s` scenarios.
Methods default to every registered policy; a method that cannot run a table (e.g. a single-truck
tour planner on a fleet) is listed as not applicable with its error. Results are kept as parquet in
`--results-dir` (default: beside the output), so a rerun resumes instead of starting again.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from etruck_opt.errors import InstanceError, SolverError
from etruck_opt.evaluate import evaluate, split_methods
from etruck_opt.policies.registry import policy_names
from etruck_opt.report import metric_table, render, settings_table, win_table

DEFAULT_NETWORK = Path(__file__).resolve().parents[2] / "shared" / "data" / "california"
PAPER_ORDER = ("milp", "milp-replan", "ortools", "heuristic", "nn2opt", "ppo", "maskppo", "graphppo", "random")
PAPER_COLUMNS = ("Math. Opt.", "Heuristic", "PPO", "MaskPPO", "GraphPPO")
FLEET_SETTINGS = ("1T3S", "5T3S", "10T3S", "30T3S", "50T3S", "100T3S")

# The paper's published figures (PAPER_FACTS.md), in the order of PAPER_COLUMNS.
_FIGURES = json.loads((Path(__file__).with_name("paper_figures.json")).read_text(encoding="utf-8"))
PAPER_10T3S = {k: tuple(v) for k, v in _FIGURES["10T3S"].items()}
PAPER_1T20S = {k: tuple(v) for k, v in _FIGURES["1T20S"].items()}
PAPER_SCALES = {k: tuple(v) for k, v in _FIGURES["scales"].items()}  # normalized reward (success %)
LABEL_TO_METRIC = {
    "Reward (-)": "reward", "Success rate (%)": "success", "Avg. truck SoC at finish (%)": "soc_at_finish",
    "Total deliveries (-)": "deliveries", "Total charging sessions (-)": "charging_sessions",
    "Total charging time (h)": "charging_time_h", "Total waiting time (h)": "waiting_time_h",
    "Total routing time (h)": "routing_time_h", "Unloading time (h)": "unloading_time_h",
    "Total time (h)": "total_time_h", "Exec. time (s)": "exec_time_s",
}


def run_table(name: str, settings: list[str], methods: list[str], counts: dict[str, int], args: argparse.Namespace,
              log: list[str], file: str | None = None):
    """Evaluate each method on each setting with that setting's number of scenarios (`counts`), into
    one resumable results file (`file`, default the table's name: tables 1 and 2 share theirs, so
    10T3S runs once); returns the rows and the n/a notes."""
    import pandas as pd

    out = Path(args.results_dir) / f"{file or name}.parquet"
    parts, skipped, timings = [], {}, {}
    for m in methods:
        t0 = time.perf_counter()
        try:
            for s in settings:
                parts.append(evaluate([s], [m], scenarios=counts[s], seed=args.seed, workers=args.workers,
                                      backend=args.backend, network=str(args.network), output=out, progress=None))
        except (InstanceError, SolverError, RuntimeError) as exc:
            skipped[m] = str(exc).splitlines()[0][:200]
            print(f"{name}: {m}: not applicable: {skipped[m]}", file=sys.stderr)
            continue
        timings[m] = time.perf_counter() - t0
        print(f"{name}: {m}: done in {timings[m]:.1f} s", file=sys.stderr)
    log.append(f"- {name}: " + ", ".join(f"{m} {t:.1f} s" for m, t in timings.items()) +
               f" (wall time with {args.workers} worker{'s' * (args.workers > 1)}, resumed rows not re-run)")
    rows = pd.concat(parts, ignore_index=True) if parts else None
    if rows is not None and skipped:
        rows = rows[~rows["method"].isin(list(skipped))]
    return rows, skipped


def reference_in(reference: str | None, rows) -> str | None:
    """The reference method among these rows: `reference` itself, else its first variant
    ('milp' → 'milp:time_limit=30,…'); None lets the report choose (milp if run, else the first)."""
    if reference is None:
        return None
    have = list(dict.fromkeys(rows["method"]))
    if reference in have:
        return reference
    return next((m for m in have if m.partition(":")[0] == reference), reference)


def scenario_counts(settings: list[str], default: int, spec: str | None) -> dict[str, int]:
    """'30T3S=50,100T3S=10' → per-setting scenario counts (others: `default`)."""
    counts = {s: default for s in settings}
    for part in (spec or "").split(","):
        if not part.strip():
            continue
        key, _, val = part.partition("=")
        if not val.strip().isdigit() or int(val) < 1:
            print(f"--scenarios-at: {part!r} is not SETTING=N with N ≥ 1", file=sys.stderr)
            raise SystemExit(2)
        counts[key.strip()] = int(val)
    return counts


def with_paper(header: list[str], rows: list[list], paper: dict[str, tuple[str, ...]]) -> tuple[list[str], list[list]]:
    """Append the paper's columns to a metric table (rows labelled as in report.METRIC_ROWS)."""
    header = header + [f"paper: {c}" for c in PAPER_COLUMNS]
    out = []
    for r in rows:
        key = LABEL_TO_METRIC.get(r[0])
        figs = paper.get(key, ("",) * len(PAPER_COLUMNS)) if key else ("",) * len(PAPER_COLUMNS)
        out.append(r + [f or "·" for f in figs])
    return header, out


def skipped_note(skipped: dict[str, str]) -> str:
    if not skipped:
        return ""
    return "\n\nNot applicable: " + "; ".join(f"`{m}` ({why})" for m, why in skipped.items())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("-o", "--output", required=True, help="markdown file to write")
    p.add_argument("--network", default=str(DEFAULT_NETWORK), help="California-format folder")
    p.add_argument("--methods", help="comma-separated (default: every registered policy)")
    p.add_argument("--methods-1t20s", help="methods for 1T20S (default: --methods)")
    p.add_argument("--methods-scales", help="methods for the fleet scales, table 2 (default: --methods)")
    p.add_argument("--scenarios", type=int, default=200)
    p.add_argument("--scenarios-1t20s", type=int, default=100)
    p.add_argument("--scenarios-at", help="per-setting scenario counts for table 2, e.g. 50T3S=50,100T3S=20 "
                   "(the large fleets cost the MILP minutes per scenario)")
    p.add_argument("--settings", default=",".join(FLEET_SETTINGS))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=["processes", "ray"], default="processes")
    p.add_argument("--reference", help="normalized-reward reference (default: milp if run, else the first method)")
    p.add_argument("--results-dir", help="parquet results (resumable); default: OUTPUT_results/ beside the output")
    p.add_argument("--skip", default="", help="tables to skip: detail,scales,1t20s")
    args = p.parse_args(argv)
    if not Path(args.network).is_dir():
        print(f"{args.network}: network folder not found (give --network DIR)", file=sys.stderr)
        return 2
    args.results_dir = args.results_dir or str(Path(args.output).with_suffix("")) + "_results"
    known = policy_names()
    methods = split_methods(args.methods) if args.methods else \
        sorted(known, key=lambda m: (next((i for i, k in enumerate(PAPER_ORDER) if m.startswith(k)), 99), m))
    methods_1t20s = split_methods(args.methods_1t20s) if args.methods_1t20s else methods
    methods_scales = split_methods(args.methods_scales) if args.methods_scales else methods
    skip = {s.strip().lower() for s in args.skip.split(",") if s.strip()}
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    counts = scenario_counts(settings, args.scenarios, args.scenarios_at)  # bad input fails before any run
    log: list[str] = []
    t_all = time.perf_counter()
    parts = [f"# The paper's tables, regenerated\n\nNetwork `{args.network}`; seed {args.seed}; "
             f"methods {', '.join(f'`{m}`' for m in methods)}. Our columns first, the paper's published "
             "figures (its tables, as in PAPER_FACTS.md) after them (`·`: not published). "
             "Std: sample std over scenarios."]

    if "detail" not in skip:
        rows, skipped = run_table("10T3S", ["10T3S"], methods, {"10T3S": args.scenarios}, args, log, file="fleet")
        parts.append(f"## Table 1: 10T3S, {args.scenarios} scenarios")
        if rows is not None:
            header, body = with_paper(*metric_table(rows, "10T3S", reference_in(args.reference, rows)), PAPER_10T3S)
            parts.append(render(header, body) + skipped_note(skipped))

    if "scales" not in skip:
        rows, skipped = run_table("scales", settings, methods_scales, counts, args, log, file="fleet")
        per = ", ".join(f"{s} {counts[s]}" for s in settings)
        parts.append(f"## Table 2: fleet scales; scenarios per setting: {per}\n\n"
                     "Normalized reward (per scenario reward / reference reward, averaged) ± std (success %).")
        if rows is not None:
            header, body = settings_table(rows, reference_in(args.reference, rows))
            header = header + [f"paper: {c}" for c in PAPER_COLUMNS]
            body = [r + list(PAPER_SCALES.get(r[0], ("·",) * len(PAPER_COLUMNS))) for r in body]
            parts.append(render(header, body) + skipped_note(skipped))
            header, body = win_table(rows)
            parts.append("Episode-wise win ratio (% of scenarios with the best reward among our methods; "
                         "paper, in its text: 10T3S Math. Opt. 54.0, GraphPPO 26.5):\n\n" + render(header, body))

    if "1t20s" not in skip:
        rows, skipped = run_table("1T20S", ["1T20S"], methods_1t20s, {"1T20S": args.scenarios_1t20s}, args, log)
        parts.append(f"## Table 3: 1T20S (flexible order, return to depot), {args.scenarios_1t20s} scenarios")
        if rows is not None:
            header, body = with_paper(*metric_table(rows, "1T20S", reference_in(args.reference, rows)), PAPER_1T20S)
            parts.append(render(header, body) + skipped_note(skipped))

    parts.append("## Wall time\n\n" + "\n".join(log) + f"\n- total: {time.perf_counter() - t_all:.1f} s")
    from etruck_opt.util import atomic_write_text

    atomic_write_text(args.output, "\n\n".join(parts) + "\n")
    print(f"{args.output}: written", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
