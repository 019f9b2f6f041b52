"""The Axes every figure draws on, and writing a figure to a file (PNG / SVG / PDF by suffix).

Outside a notebook the Agg backend is chosen (files only, no display needed); in a notebook the
inline backend stays.
"""
from __future__ import annotations

import io
import os
import sys
from pathlib import Path
from typing import Any

import matplotlib

if os.environ.get("MPLBACKEND") is None and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from ..util import atomic_write_bytes  # noqa: E402


def new_axes(ax: Any = None, figsize: tuple[float, float] = (7.0, 4.0)) -> Any:
    """`ax` itself, or the Axes of a new figure of `figsize` inches (constrained layout)."""
    if ax is None:
        _, ax = plt.subplots(figsize=figsize, layout="constrained")
    return ax


def save(ax_or_fig: Any, path: str | os.PathLike, dpi: int = 150) -> None:
    """Write the figure of an Axes (or a Figure) to `path` atomically and close it; the format
    follows the suffix."""
    fig = ax_or_fig.figure if hasattr(ax_or_fig, "figure") and not hasattr(ax_or_fig, "savefig") else ax_or_fig
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=Path(path).suffix.lstrip(".").lower() or "png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
