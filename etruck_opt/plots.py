"""Figures (matplotlib, Agg): charging curves, fleet Gantt, charger occupancy, win ratios, the
generalisation heatmap, route maps. Every function draws on `ax` (a new figure when None) and
returns the Axes; `save(ax, path)` writes PNG / SVG / PDF by the file's suffix.

Traces are `Simulator(instance, trace=True).trace_rows` (tuples time_h, truck, event, node,
energy_kwh, status, ports_in_use, queue) or the CSV of `etruck simulate --trace` as a DataFrame.
"""
from __future__ import annotations

import math
import os
import sys
from typing import Any, Sequence

import matplotlib

if os.environ.get("MPLBACKEND") is None and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")  # files only; in a notebook the inline backend stays

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

TRACE_COLUMNS = ("time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue")
STATE_COLORS = {"routing": "#4C72B0", "charging": "#55A868", "waiting": "#C44E52", "unloading": "#DD8452",
                "failed": "#000000", "completed": "#8C8C8C"}


def _ax(ax: Any, figsize: tuple[float, float] = (7.0, 4.0)) -> Any:
    if ax is None:
        _, ax = plt.subplots(figsize=figsize, layout="constrained")
    return ax


def save(ax_or_fig: Any, path: str | os.PathLike, dpi: int = 150) -> None:
    """Write the figure of an Axes (or a Figure) to `path`; the format follows the suffix."""
    fig = ax_or_fig.figure if hasattr(ax_or_fig, "figure") and not hasattr(ax_or_fig, "savefig") else ax_or_fig
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


# ---------------------------------------------------------------------------- charging (paper fig. 3)

def charging_curve(ax: Any = None, peak_kw: float = 50.0, floor_kw: float = 25.0, efficiency: float = 0.85,
                   linear_kw: float | None = None) -> Any:
    """Power delivered to the battery over SoC: CCCV (the paper's profile × efficiency) vs linear."""
    from .charging import cccv_power_kw

    ax = _ax(ax)
    soc = np.linspace(0.0, 1.0, 501)
    p = np.array([cccv_power_kw(s, peak_kw, floor_kw) for s in soc]) * efficiency
    lin = linear_kw if linear_kw is not None else peak_kw * efficiency
    ax.plot(100 * soc, p, label=f"CCCV (peak {peak_kw:g} kW, floor {floor_kw:g} kW, η {efficiency:g})", lw=2)
    ax.plot(100 * soc, np.full_like(soc, lin), "--", label=f"linear {lin:g} kW", lw=2)
    ax.axvspan(80, 100, color="0.9", zorder=0)
    ax.text(90, 0.05 * lin, "taper", ha="center", fontsize=8, color="0.4")
    ax.set(xlabel="state of charge (%)", ylabel="charging power into the battery (kW)", xlim=(0, 100),
           ylim=(0, 1.15 * max(p.max(), lin)), title="Charging power")
    ax.legend(loc="lower left", fontsize=8)
    return ax


def soc_over_time(ax: Any = None, capacity_kwh: float = 400.0, soc0: float = 0.05, hours: float = 12.0,
                  peak_kw: float = 50.0, floor_kw: float = 25.0, efficiency: float = 0.85,
                  linear_kw: float | None = None, euler: bool = True) -> Any:
    """SoC over charging time from `soc0`: CCCV (our exact table, and the paper's Euler dt = 0.01 h)
    vs linear charging at `linear_kw` (default peak × efficiency)."""
    from .charging import ChargingCurve, cccv_euler

    ax = _ax(ax)
    table = ChargingCurve("cccv", peak_kw=peak_kw, floor_kw=floor_kw, efficiency=efficiency).table(capacity_kwh)
    t = np.linspace(0.0, hours, 241)
    b0 = soc0 * capacity_kwh
    cccv = np.array([table.energy_after(b0, h) for h in t]) / capacity_kwh
    lin_kw = linear_kw if linear_kw is not None else peak_kw * efficiency
    lin = np.minimum(1.0, soc0 + lin_kw * t / capacity_kwh)
    ax.plot(t, 100 * cccv, lw=2, label="CCCV")
    if euler:
        te = t[::12]
        e = [cccv_euler(b0, h, capacity_kwh, peak_kw, floor_kw, efficiency) / capacity_kwh for h in te]
        ax.plot(te, 100 * np.array(e), "o", ms=3, color="C0", alpha=0.6, label="CCCV, Euler dt = 0.01 h")
    ax.plot(t, 100 * lin, "--", lw=2, label=f"linear {lin_kw:g} kW")
    ax.axhline(80, color="0.7", lw=0.8, ls=":")
    ax.set(xlabel="charging time (h)", ylabel="state of charge (%)", xlim=(0, hours), ylim=(0, 102),
           title=f"SoC while charging a {capacity_kwh:g} kWh battery")
    ax.legend(loc="lower right", fontsize=8)
    return ax


def charging_figure(axes: Sequence[Any] | None = None, **kw: Any) -> Any:
    """The paper's figure 3: power over SoC and SoC over time side by side; returns the Figure."""
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    curve_kw = {k: kw[k] for k in ("peak_kw", "floor_kw", "efficiency", "linear_kw") if k in kw}
    charging_curve(axes[0], **curve_kw)
    soc_over_time(axes[1], **kw)
    return axes[0].figure


# ---------------------------------------------------------------------------- traces

def trace_frame(trace: Any, scenario: int | None = None) -> Any:
    """A trace as a DataFrame with TRACE_COLUMNS (one scenario: `scenario`, else the first)."""
    import pandas as pd

    if isinstance(trace, pd.DataFrame):
        df = trace.copy()
    else:
        df = pd.DataFrame(list(trace), columns=list(TRACE_COLUMNS))
    if "scenario" in df.columns:
        pick = df["scenario"].iloc[0] if scenario is None else scenario
        df = df[df["scenario"] == pick]
    if df.empty:
        raise ValueError("the trace holds no rows" + (f" for scenario {scenario}" if scenario is not None else ""))
    df["truck"] = df["truck"].astype(str)
    df["node"] = df["node"].astype(str)
    for c in ("ports_in_use", "queue"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    return df.reset_index(drop=True)


def truck_segments(trace: Any, scenario: int | None = None) -> list[tuple[str, float, float, str]]:
    """(truck, start_h, end_h, state) intervals of routing / charging / waiting / unloading, read
    from the events: depart → routing until arrival; charge_start → charging; queue → waiting until
    the port is given (the next decision); arrive at a stop → unloading until unloaded."""
    df = trace_frame(trace, scenario)
    end_t = float(df["time_h"].max())
    segs = []
    for truck, ev in df.groupby("truck", sort=False):
        rows = list(zip(ev["time_h"].astype(float), ev["event"]))
        for k, (t, e) in enumerate(rows):
            nxt = rows[k + 1] if k + 1 < len(rows) else None
            t1 = nxt[0] if nxt else end_t
            state = {"depart": "routing", "charge_start": "charging", "queue": "waiting"}.get(e)
            if e == "arrive" and nxt and nxt[1] == "unloaded":
                state = "unloading"
            if state and t1 > t:
                segs.append((truck, t, t1, state))
            if e in ("failed", "completed"):
                segs.append((truck, t, t, e))
                break
    return segs


def gantt(trace: Any, ax: Any = None, scenario: int | None = None, title: str | None = None) -> Any:
    """Fleet Gantt chart: one row per truck, coloured by state over time; × a failure, | the finish."""
    from matplotlib.patches import Patch

    segs = truck_segments(trace, scenario)
    trucks = list(dict.fromkeys(s[0] for s in segs)) or list(dict.fromkeys(trace_frame(trace, scenario)["truck"]))
    ax = _ax(ax, (9.0, min(30.0, 0.3 * len(trucks) + 2.0)))
    y = {t: k for k, t in enumerate(trucks)}
    by: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for truck, t0, t1, state in segs:
        if t1 > t0:
            by.setdefault((truck, state), []).append((t0, t1 - t0))
        elif state == "failed":
            ax.plot([t0], [y[truck]], "x", color="black", ms=8, mew=2)
        elif state == "completed":
            ax.plot([t0], [y[truck]], "|", color="black", ms=10)
    used = []
    for (truck, state), spans in by.items():
        ax.broken_barh(spans, (y[truck] - 0.4, 0.8), facecolors=STATE_COLORS[state])
        if state not in used:
            used.append(state)
    ax.set_yticks(range(len(trucks)), trucks, fontsize=7 if len(trucks) > 30 else None)
    ax.set_ylim(len(trucks) - 0.5, -0.5)
    ax.set(xlabel="time (h)", title=title or "Fleet schedule")
    order = [s for s in STATE_COLORS if s in used]
    ax.legend([Patch(color=STATE_COLORS[s]) for s in order], order, loc="upper center", fontsize=8,
              ncol=len(order) or 1, bbox_to_anchor=(0.5, -0.12 if len(trucks) < 15 else -0.05), frameon=False)
    return ax


def charger_occupancy(trace: Any, scenario: int | None = None) -> dict[str, Any]:
    """Per charger node: DataFrame (time_h, in_use, queue) as step functions, rebuilt from the
    truck events (a port is held from arrival or the end of waiting until charged / departure)."""
    import pandas as pd

    df = trace_frame(trace, scenario)
    chargers = set(df.loc[df["ports_in_use"].notna(), "node"])
    changes: dict[str, list[tuple[float, int, int]]] = {c: [] for c in chargers}
    for truck, ev in df.groupby("truck", sort=False):
        holding = queued = None
        where = None
        prev = None
        for t, e, node in zip(ev["time_h"].astype(float), ev["event"], ev["node"]):
            if e == "queue":
                queued = node
                changes[node].append((t, 0, +1))
            elif e == "decide" and node in chargers and holding is None and (prev in (None, "arrive", "queue")):
                if queued is not None:
                    changes[queued].append((t, 0, -1))
                    queued = None
                holding = node
                changes[node].append((t, +1, 0))
            elif e in ("charged", "depart", "completed", "failed"):
                if holding is not None:
                    changes[holding].append((t, -1, 0))
                    holding = None
                if queued is not None and e in ("completed", "failed"):
                    changes[queued].append((t, 0, -1))
                    queued = None
            if e == "arrive":
                where = node
            prev = e
        del where
    out = {}
    for c, ch in changes.items():
        ch.sort(key=lambda x: (x[0], x[1] + x[2] >= 0))  # releases before acquisitions at one instant
        t = [0.0]
        use, q = [0], [0]
        for time_h, du, dq in ch:
            t.append(time_h)
            use.append(use[-1] + du)
            q.append(q[-1] + dq)
        out[c] = pd.DataFrame({"time_h": t, "in_use": use, "queue": q})
    return out


def occupancy(trace: Any, ax: Any = None, scenario: int | None = None, stations: Sequence[str] | None = None,
              top: int = 5) -> Any:
    """Ports in use (solid) and queue length (dashed) over time at the busiest `top` stations
    (or at `stations`); the total over all stations in grey."""
    ax = _ax(ax)
    occ = charger_occupancy(trace, scenario)
    end = float(trace_frame(trace, scenario)["time_h"].max())
    if stations is None:
        busy = sorted(occ, key=lambda c: -(occ[c]["in_use"].max() + occ[c]["queue"].max()))
        stations = [c for c in busy if occ[c]["in_use"].max() > 0][:top]
    if occ:
        grid = np.linspace(0.0, end, 400)
        total = np.zeros_like(grid)
        for d in occ.values():
            idx = np.searchsorted(d["time_h"].to_numpy(), grid, side="right") - 1
            total += d["in_use"].to_numpy()[np.clip(idx, 0, None)]
        ax.plot(grid, total, color="0.6", lw=1, label="all stations, ports in use")
    for k, c in enumerate(stations):
        d = occ[c]
        t = np.append(d["time_h"].to_numpy(), end)
        ax.step(t, np.append(d["in_use"].to_numpy(), d["in_use"].iloc[-1]), where="post", color=f"C{k}",
                label=f"{c}: in use")
        if d["queue"].max() > 0:
            ax.step(t, np.append(d["queue"].to_numpy(), d["queue"].iloc[-1]), where="post", color=f"C{k}",
                    ls="--", label=f"{c}: queue")
    ax.set(xlabel="time (h)", ylabel="trucks", title="Charger occupancy and queues", xlim=(0, max(end, 1e-9)))
    ax.legend(loc="upper right", fontsize=7)
    return ax


# ---------------------------------------------------------------------------- evaluation figures

def winratio_bars(table: Any, ax: Any = None, title: str = "Episode-wise win ratio") -> Any:
    """Grouped bars: one group per setting (index), one bar per method (columns), values in %.
    Accepts the wide table or `report.win_ratio`'s long one (instance, method, win_ratio)."""
    ax = _ax(ax)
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
    ax = _ax(ax, (7.0, 5.0))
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


# ---------------------------------------------------------------------------- route map

def layout(network: Any) -> tuple[np.ndarray, bool]:
    """Node positions: the network's coordinates, else a classical MDS embedding of the symmetrised
    travel times (a faithful-looking layout for networks without coordinates, e.g. California).
    Returns (xy, from_coordinates)."""
    if network.coordinates is not None:
        return np.asarray(network.coordinates, dtype=float), True
    t = np.array(network.time_h, dtype=float)
    t = np.where(np.isnan(t), np.nan, t)
    d = np.fmin(t, t.T)
    fill = np.nanmax(d) if np.isfinite(np.nanmax(d)) else 1.0
    d = np.nan_to_num(d, nan=fill)
    np.fill_diagonal(d, 0.0)
    n = len(d)
    j = np.eye(n) - 1.0 / n
    b = -0.5 * j @ (d**2) @ j
    w, v = np.linalg.eigh(b)
    order = np.argsort(w)[::-1][:2]
    xy = v[:, order] * np.sqrt(np.maximum(w[order], 0.0))
    return xy, False


def route_map(instance: Any, ax: Any = None, trace: Any = None, scenario: int | None = None,
              trucks: Sequence[str] | None = None, max_trucks: int = 10) -> Any:
    """Nodes, chargers (▲, size by ports) and each truck's path: the visited nodes of a trace, or
    else the planned start → deliveries (→ end) order of the instance."""
    ax = _ax(ax, (8.0, 6.5))
    net = instance.network
    xy, real = layout(net)
    idx = net.index
    ax.scatter(xy[:, 0], xy[:, 1], s=6, color="0.75", zorder=1, label="nodes")
    cxy = np.array([xy[idx[c.node]] for c in instance.chargers]) if instance.chargers else np.empty((0, 2))
    if len(cxy):
        ports = np.array([c.ports for c in instance.chargers], dtype=float)
        ax.scatter(cxy[:, 0], cxy[:, 1], s=25 + 4 * np.sqrt(ports) * 6, marker="^", color="#55A868",
                   edgecolor="black", lw=0.5, zorder=3, label="chargers")
    paths: dict[str, list[str]] = {}
    if trace is not None:
        df = trace_frame(trace, scenario)
        for truck, ev in df.groupby("truck", sort=False):
            start = instance.trucks[[t.id for t in instance.trucks].index(truck)].start if truck in \
                {t.id for t in instance.trucks} else None
            nodes = ([start] if start else []) + list(ev.loc[ev["event"] == "arrive", "node"])
            paths[truck] = nodes
    else:
        for t in instance.trucks:
            paths[t.id] = [t.start, *t.deliveries] + ([t.end] if t.end else [])
    chosen = list(trucks) if trucks is not None else list(paths)[:max_trucks]
    for k, truck in enumerate(chosen):
        nodes = [n for n in paths.get(truck, []) if n in idx]
        if not nodes:
            continue
        p = np.array([xy[idx[n]] for n in nodes])
        color = f"C{k % 10}"
        ax.plot(p[:, 0], p[:, 1], "-", color=color, lw=1.5, alpha=0.85, zorder=2, label=truck)
        ax.scatter(p[:1, 0], p[:1, 1], s=50, marker="s", color=color, edgecolor="black", zorder=4)
        spec = next((t for t in instance.trucks if t.id == truck), None)
        if spec is not None:
            d = np.array([xy[idx[n]] for n in spec.deliveries])
            if len(d):
                ax.scatter(d[:, 0], d[:, 1], s=30, marker="o", color=color, edgecolor="black", zorder=4)
    ax.set(title=f"Routes on {instance.name}" + ("" if real else " (layout: MDS of travel times)"),
           xlabel="x (km)" if real else "", ylabel="y (km)" if real else "")
    if not real:
        ax.set_xticks([])
        ax.set_yticks([])
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best", ncol=2)
    return ax
