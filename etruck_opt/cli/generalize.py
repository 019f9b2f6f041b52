"""`etruck generalize`: one policy over a trucks × stops grid vs a reference."""
from __future__ import annotations

import argparse
import io

from .args import output_path, positive_int, seed_int


def register(sub) -> None:
    """Add the `generalize` verb."""
    g = sub.add_parser("generalize", help="one policy over a trucks × stops grid vs a reference")
    g.add_argument("--method", required=True, help="the policy to test")
    g.add_argument("--reference", required=True, help="the method it is compared to (e.g. milp, heuristic)")
    g.add_argument("--trucks", default="1,25,50,75,100,125,150,175,200", help="e.g. 1,25,50 or 1-5")
    g.add_argument("--stops", default="1-8")
    g.add_argument("--scenarios", type=positive_int, default=50)
    g.add_argument("--seed", type=seed_int, default=0)
    g.add_argument("--network", default="synthetic")
    g.add_argument("--workers", type=positive_int, default=1)
    g.add_argument("--backend", choices=["processes", "ray"], default="processes")
    g.add_argument("--ray-address")
    g.add_argument("-o", "--output", type=output_path, required=True, help="results parquet of all cells (resumable)")
    g.add_argument("--table", type=output_path, help="also write the grid table (.csv, .parquet or .md)")
    g.add_argument("--heatmap", type=output_path, help="also write the two heatmaps (.png / .svg)")
    g.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate the grid, write the table and heatmaps if asked, print the two grids as markdown."""
    from ..generalization import generalization_grid, grid_heatmaps, grid_markdown, parse_int_list

    grid = generalization_grid(args.method, args.reference, parse_int_list(args.trucks, "--trucks"),
                               parse_int_list(args.stops, "--stops"), scenarios=args.scenarios, seed=args.seed,
                               network=args.network, workers=args.workers, backend=args.backend,
                               ray_address=args.ray_address, output=args.output)
    if args.table:
        _write_table(grid, args.table)
    if args.heatmap:
        from ..plots import save

        save(grid_heatmaps(grid, args.method, args.reference), args.heatmap)
    print(f"## {args.method} vs {args.reference}: normalized reward\n\n{grid_markdown(grid)}\n\n"
          f"## win ratio (%)\n\n{grid_markdown(grid, 'win_ratio', 1)}")
    return 0


def _write_table(grid, path: str) -> None:
    from ..util import atomic_write_bytes, atomic_write_text

    if path.endswith(".parquet"):
        buf = io.BytesIO()
        grid.to_parquet(buf, index=False)
        atomic_write_bytes(path, buf.getvalue())
    elif path.endswith(".md"):
        from ..generalization import grid_markdown

        atomic_write_text(path, grid_markdown(grid) + "\n\n" + grid_markdown(grid, "win_ratio", 1) + "\n")
    else:
        atomic_write_text(path, grid.to_csv(index=False))
