"""Generalisation grid: one policy over trucks × stops settings, against a reference method.

Each cell (T trucks, S stops) is the setting "TTSS" drawn per scenario on the chosen network
(sequential order, the fleet benchmark), evaluated with `evaluate` on common random numbers, so the
grid is resumable through one results file. Per cell: the normalized reward (per scenario ratio,
then averaged, as in the report; also the paper figure's ratio of mean rewards), the win ratio
(% of scenarios where the policy's reward is strictly higher than the reference's) and both success
rates. The paper's grid is trucks {1, 25, 50, …, 200} × stops 1..8 with 50 scenarios per cell.
"""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

from .errors import InstanceError

PAPER_TRUCKS = (1, 25, 50, 75, 100, 125, 150, 175, 200)
PAPER_STOPS = tuple(range(1, 9))
GRID_COLUMNS = ("trucks", "stops", "setting", "normalized_reward", "normalized_reward_std", "reward_ratio_of_means",
                "win_ratio", "success_policy", "success_reference", "scenarios")


def generalization_grid(policy: str, reference: str, trucks: Sequence[int] = PAPER_TRUCKS,
                        stops: Sequence[int] = PAPER_STOPS, scenarios: int = 50, seed: int = 0,
                        network: str = "synthetic", workers: int = 1, backend: str = "processes",
                        ray_address: str | None = None, output: str | os.PathLike | None = None,
                        progress: bool | None = None) -> Any:
    """Evaluate `policy` and `reference` on every cell and return the grid table."""
    from .evaluate import evaluate, iter_setting_grid

    if policy == reference:
        raise InstanceError("--reference", "reference", "must differ from the policy")
    if not trucks or not stops or min(trucks) < 1 or min(stops) < 1:
        raise InstanceError("--trucks", "grid", "trucks and stops need at least one value each, all ≥ 1")
    rows = evaluate(iter_setting_grid(trucks, stops), [policy, reference], scenarios=scenarios, seed=seed,
                    workers=workers, backend=backend, ray_address=ray_address, output=output, network=network,
                    mode="sequential", progress=progress)
    return grid_table(rows, policy, reference)


def grid_table(rows: Any, policy: str, reference: str) -> Any:
    """The per-cell figures from evaluation rows (instance column = setting name, trucks, stops)."""
    import pandas as pd

    from .report import normalized_reward, pairwise_win_ratio

    for m in (policy, reference):
        if m not in set(rows["method"]):
            raise InstanceError("grid", "method", f"{m!r} has no rows")
    norm = normalized_reward(rows, reference, [policy]).set_index(["instance", "method"])
    wins = pairwise_win_ratio(rows, policy, reference).set_index("instance")
    out = []
    for inst, block in rows.groupby("instance", sort=False):
        pol, ref = block[block["method"] == policy], block[block["method"] == reference]
        mean_ref = ref["reward"].mean()
        out.append({
            "trucks": int(block["trucks"].iloc[0]), "stops": int(block["stops"].iloc[0]), "setting": inst,
            "normalized_reward": norm.loc[(inst, policy), "mean"] if (inst, policy) in norm.index else math.nan,
            "normalized_reward_std": norm.loc[(inst, policy), "std"] if (inst, policy) in norm.index else math.nan,
            "reward_ratio_of_means": pol["reward"].mean() / mean_ref if mean_ref > 0 else math.nan,
            "win_ratio": wins.loc[inst, "win_ratio"] if inst in wins.index else math.nan,
            "success_policy": 100.0 * pol["success"].mean(), "success_reference": 100.0 * ref["success"].mean(),
            "scenarios": int(min(len(pol), len(ref))),
        })
    return pd.DataFrame(out, columns=list(GRID_COLUMNS)).sort_values(["trucks", "stops"]).reset_index(drop=True)


def grid_markdown(grid: Any, value: str = "normalized_reward", decimals: int = 3) -> str:
    """The grid as a markdown matrix: rows = stops, columns = trucks."""
    piv = grid.pivot_table(index="stops", columns="trucks", values=value, aggfunc="mean").sort_index()
    head = "| stops \\ trucks | " + " | ".join(str(c) for c in piv.columns) + " |"
    sep = "|---|" + "---:|" * len(piv.columns)
    lines = [head, sep]
    for s, row in piv.iterrows():
        lines.append(f"| {s} | " + " | ".join("–" if not math.isfinite(v) else f"{v:.{decimals}f}" for v in row) + " |")
    return "\n".join(lines)


def grid_heatmaps(grid: Any, policy: str = "", reference: str = "", axes: Sequence[Any] | None = None) -> Any:
    """The paper's figure: (a) normalized reward, (b) win ratio vs the reference; returns the Figure."""
    import matplotlib.pyplot as plt

    from .plots import heatmap

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(13, 5), layout="constrained")
    who = f"{policy} vs {reference}" if policy and reference else ""
    heatmap(grid, "normalized_reward", ax=axes[0], title=f"(a) normalized reward {who}".strip())
    heatmap(grid, "win_ratio", ax=axes[1], title=f"(b) win ratio (%) {who}".strip())
    return axes[0].figure


def parse_int_list(text: str, field: str) -> list[int]:
    """'1,25,50' or '1-8' (inclusive) or a mix: '1,5-7'."""
    out: list[int] = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise InstanceError(field, field.lstrip("-"), f"{text!r} is not a list like 1,25,50 or 1-8") from None
    if not out:
        raise InstanceError(field, field.lstrip("-"), "empty list")
    return out
