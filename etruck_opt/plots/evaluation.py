"""Evaluation figures: win-ratio bars per setting and method, and the trucks × stops
generalisation heatmap."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .axes import new_axes


def winratio_bars(table: Any, ax: Any = None, title: str = "Episode-wise win ratio") -> Any:
    """Grouped bars: one group per setting (index), one bar per method (columns), values in %.
    Accepts the wide table or `report.win_ratio`'s long one (instance, method, win_ratio)."""
    ax = new_axes(ax)
    if {"instance", "method", "win_ratio"} <= set(getattr(table, "columns", [])):
        table = table.pivot(index="instance", columns="method", values="win_ratio").reindex(
            index=list(dict.fromkeys(table["instance"])), columns=list(dict.fromkeys(table["method"])))
    groups, methods = list(table.index), list(table.columns)
    width = 0.8 / max(1, len(methods))
    x = np.arange(len(groups))
    for k, m in enumerate(methods):
        vals = table[m].to_numpy(dtype=float)
        bars = ax.bar(x + (k - (len(methods) - 1) / 2) * width, vals, width, label=m)
        ax.bar_label(bars, fmt="%.1f", fontsize=7)
    ax.set_xticks(x, [str(g) for g in groups])
    ax.set(ylabel="win ratio (%)", ylim=(0, 110), title=title)
    ax.legend(fontsize=8)
    return ax


def heatmap(grid: Any, value: str = "normalized_reward", ax: Any = None, cmap: str | None = None,
            title: str | None = None, fmt: str | None = None) -> Any:
    """A trucks × stops map of `value` from a generalisation table (columns trucks, stops, value)."""
    ax = new_axes(ax, (7.0, 5.0))
    piv = grid.pivot_table(index="stops", columns="trucks", values=value, aggfunc="mean").sort_index()
    data = piv.to_numpy(dtype=float)
    if cmap is None:
        cmap = "RdYlGn"
    if value.startswith("win"):
        vmin, vmax = 0.0, 100.0
    else:
        finite = data[np.isfinite(data)]
        span = max(0.05, float(np.max(np.abs(finite - 1.0)))) if finite.size else 0.05
        vmin, vmax = 1.0 - span, 1.0 + span
    im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
    fmt = fmt or (".0f" if value.startswith("win") else ".3f")
    size = 10 if data.size <= 16 else 8 if data.size <= 48 else 6
    for i in range(data.shape[0]):
        for j in range(data.shape[1]):
            if math.isfinite(data[i, j]):
                ax.text(j, i, format(data[i, j], fmt), ha="center", va="center", fontsize=size)
    ax.set_xticks(range(len(piv.columns)), [str(c) for c in piv.columns])
    ax.set_yticks(range(len(piv.index)), [str(r) for r in piv.index])
    ax.set(xlabel="trucks", ylabel="stops per truck", title=title or value.replace("_", " "))
    ax.figure.colorbar(im, ax=ax, shrink=0.85)
    return ax
