"""Charger occupancy: ports in use and trucks queued over time (step lines, the queue stacked on the
ports in use) against the station's port capacity, for one station on one Axes or the busiest
stations one above the other."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .axes import new_axes
from .trace import charger_occupancy, trace_frame, trace_scenario

IN_USE_COLOR, QUEUE_COLOR = "#4C72B0", "#C44E52"


def charger_ports(instance: Any) -> dict[str, int]:
    """Charger node → number of ports, from an Instance (empty for None)."""
    return {c.node: c.ports for c in instance.chargers} if instance is not None else {}


def busiest_stations(occ: dict[str, Any], end_h: float) -> list[str]:
    """Stations by port-hours plus queue-hours over [0, end_h], busiest first (idle ones left out)."""
    def load(d: Any) -> float:
        t = np.append(d["time_h"].to_numpy(), end_h)
        return float(np.sum((d["in_use"].to_numpy() + d["queue"].to_numpy()) * np.diff(t)))

    loads = {c: load(d) for c, d in occ.items()}
    return [c for c in sorted(loads, key=lambda c: (-loads[c], c)) if loads[c] > 0]


def occupancy(trace: Any, ax: Any = None, scenario: int | None = None, station: str | None = None,
              instance: Any = None, ports: int | None = None, legend: bool = True,
              title: str | None = None) -> Any:
    """One station's ports in use and, stacked on them, the trucks queued, as step lines over time,
    with its port capacity
    (`ports`, else read from `instance`) as a dashed line; `station=None` draws the busiest.
    Returns the Axes."""
    from matplotlib.ticker import MaxNLocator

    ax = new_axes(ax, (8.0, 3.0))
    cap = charger_ports(instance)
    occ = charger_occupancy(trace, scenario, cap or None)
    end = max(float(trace_frame(trace, scenario)["time_h"].max()), 1e-9)
    busy = busiest_stations(occ, end)
    if station is None:
        if not busy:
            ax.text(0.5, 0.5, "no truck used a charger", ha="center", va="center", transform=ax.transAxes)
            ax.set(xlabel="time (h)", title=title or "Charger occupancy", xlim=(0, end))
            return ax
        station = busy[0]
    elif station not in occ:
        raise ValueError(f"no trace row at charger {station!r} (chargers in the trace: {', '.join(sorted(occ))})")
    ports = ports if ports is not None else cap.get(station)
    d = occ[station]
    t = np.append(d["time_h"].to_numpy(), end)
    use = np.append(d["in_use"].to_numpy(), d["in_use"].iloc[-1])
    q = np.append(d["queue"].to_numpy(), d["queue"].iloc[-1])
    ax.fill_between(t, use, step="post", color=IN_USE_COLOR, alpha=0.25, lw=0)
    ax.step(t, use, where="post", color=IN_USE_COLOR, lw=1.6, label="ports in use", zorder=3)
    if q.max() > 0:  # the queue stacked on the ports in use: the line is the station's whole demand
        ax.fill_between(t, use, use + q, step="post", color=QUEUE_COLOR, alpha=0.3, lw=0)
        ax.step(t, use + q, where="post", color=QUEUE_COLOR, lw=1.2, label="in use + queued", zorder=2)
    if ports is not None:
        ax.axhline(ports, color="black", ls="--", lw=1.2, label=f"port capacity ({ports})")
    top = max(float((use + q).max()), ports or 0)
    ax.set_ylim(0, top + 0.6)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlim(0, end)
    ax.set_ylabel("trucks")
    if title is None:
        rank = f" (busiest of {len(occ)} stations)" if busy and station == busy[0] else ""
        s = trace_scenario(trace, scenario)
        title = f"Charger {station}{rank}" + (f", scenario {s}" if s is not None else "")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time (h)")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8, borderaxespad=0.0)
    return ax


def occupancy_figure(trace: Any, axes: Sequence[Any] | None = None, instance: Any = None,
                     stations: Sequence[str] | None = None, top: int = 5, scenario: int | None = None,
                     title: str | None = None) -> Any:
    """The busiest `top` stations (or `stations`) stacked on a shared time axis, each as
    `occupancy` draws it; the title says how many of how many are shown. Returns the Figure."""
    import matplotlib.pyplot as plt

    occ = charger_occupancy(trace, scenario, charger_ports(instance) or None)
    end = max(float(trace_frame(trace, scenario)["time_h"].max()), 1e-9)
    busy = busiest_stations(occ, end)
    chosen = list(stations) if stations is not None else busy[:max(1, top)]
    n_total = len(instance.chargers) if instance is not None else len(occ)
    if axes is None:
        _, axes = plt.subplots(max(1, len(chosen)), 1, figsize=(9.0, 1.2 + 1.5 * max(1, len(chosen))),
                               sharex=True, layout="constrained", squeeze=False)
        axes = list(axes[:, 0])
    if not chosen:
        return occupancy(trace, axes[0], scenario=scenario, instance=instance).figure
    from matplotlib.lines import Line2D

    cap = charger_ports(instance)
    for k, (ax, c) in enumerate(zip(axes, chosen)):
        occupancy(trace, ax, station=c, scenario=scenario, instance=instance, legend=False, title="")
        ax.set_ylabel(c + (f"\n{cap[c]} ports" if c in cap else ""), rotation=0, ha="right", va="center",
                      fontsize=9)
        if k < len(chosen) - 1:
            ax.set_xlabel("")
    handles = [Line2D([], [], color=IN_USE_COLOR, lw=1.6, label="ports in use"),
               Line2D([], [], color=QUEUE_COLOR, lw=1.2, label="in use + queued")]
    if cap:
        handles.append(Line2D([], [], color="black", ls="--", lw=1.2, label="port capacity"))
    s = trace_scenario(trace, scenario)
    if title is None:
        what = (f"the {len(chosen)} busiest of {n_total} stations" if stations is None
                else f"{len(chosen)} of {n_total} stations")
        title = f"Charger occupancy: {what}" + (f", scenario {s}" if s is not None else "")
        if stations is None and len(busy) < n_total:
            title += f" ({n_total - len(busy)} never used)"
    fig = axes[0].figure
    fig.suptitle(title, fontsize=11)
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False, fontsize=8)
    return fig
