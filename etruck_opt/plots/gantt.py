"""The fleet Gantt chart: one row per truck, its states over time, charge sessions labelled with
the energy they added, waits with their length, and how each truck's day ended."""
from __future__ import annotations

from typing import Any

from .axes import new_axes
from .trace import trace_frame, trace_scenario, truck_outcomes, truck_segments

STATE_COLORS = {"routing": "#4C72B0", "charging": "#55A868", "waiting": "#C44E52", "unloading": "#DD8452"}
# outcome → (marker, colour, legend text)
OUTCOME_MARKS = {"completed": ("|", "black", "completed"),
                 "stranded": ("X", "#C44E52", "stranded on the road (battery empty)"),
                 "stuck": ("X", "black", "failed at a node (no feasible action)"),
                 "unfinished": (">", "0.35", "cut off by the episode limit")}


def schedule_title(policy: str | None = None, instance: Any = None, scenario: int | None = None) -> str:
    """'Fleet schedule: POLICY on INSTANCE, scenario S' with the parts that are known."""
    name = getattr(instance, "name", instance)
    parts = " on ".join(str(p) for p in (policy, name) if p)
    if scenario is not None:
        parts = f"{parts}, scenario {scenario}" if parts else f"scenario {scenario}"
    return "Fleet schedule" + (f": {parts}" if parts else "")


def _fit(ax: Any, width_h: float, span_h: float, rows: int, texts: tuple[str, ...], fontsize: float) -> tuple:
    """(text, rotation) of the first of `texts` that fits inside a bar of `width_h` hours on an axis
    spanning `span_h` hours with `rows` rows: across the bar, else along it; (None, 0) when none fits."""
    fig = ax.figure
    pos = ax.get_position()
    width_pts = 0.9 * width_h / span_h * pos.width * fig.get_figwidth() * 72.0  # the legend takes some width
    height_pts = 0.8 * pos.height * fig.get_figheight() * 72.0 / max(rows, 1)
    for text in texts:
        need = 0.62 * fontsize * len(text) + 2.0
        if width_pts >= need and height_pts >= fontsize + 1.0:
            return text, 0
        if height_pts >= need and width_pts >= fontsize + 1.0:
            return text, 90
    return None, 0


def gantt(trace: Any, ax: Any = None, scenario: int | None = None, title: str | None = None,
          policy: str | None = None, instance: Any = None, labels: bool = True) -> Any:
    """Fleet Gantt chart of a trace (one scenario): bars by state, charge bars labelled with the kWh
    they added and waits with their hours where the text fits, a mark where each truck's day ended
    (failed trucks' names in red), legend outside the axes. The title names `policy`, `instance`
    and the scenario unless `title` is given. Returns the Axes."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    df = trace_frame(trace, scenario)
    segs = truck_segments(df)
    outcomes = truck_outcomes(df)
    trucks = list(outcomes)
    ax = new_axes(ax, (10.0, min(30.0, 0.34 * len(trucks) + 1.9)))
    y = {t: k for k, t in enumerate(trucks)}
    end = max(float(df["time_h"].max()), 1e-9)
    by: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for s in segs:
        if s.end_h > s.start_h and s.state in STATE_COLORS:
            by.setdefault((s.truck, s.state), []).append((s.start_h, s.end_h - s.start_h))
    for (truck, state), spans in by.items():
        ax.broken_barh(spans, (y[truck] - 0.4, 0.8), facecolors=STATE_COLORS[state], edgecolor="white", lw=0.3)
    if labels:
        _label_bars(ax, df, segs, y, end, {o.truck: o.time_h for o in outcomes.values()})
    used_outcomes = []
    for o in outcomes.values():
        marker, color, _ = OUTCOME_MARKS[o.status]
        ax.plot([o.time_h], [y[o.truck]], marker, color=color, ms=11 if marker == "|" else 9,
                mew=0.8 if marker == "X" else 2, mec="white" if marker == "X" else color, zorder=5, clip_on=False)
        if o.status not in used_outcomes:
            used_outcomes.append(o.status)
    ax.set_yticks(range(len(trucks)), trucks, fontsize=7 if len(trucks) > 30 else 9)
    for tick, truck in zip(ax.get_yticklabels(), trucks):
        if outcomes[truck].status in ("stranded", "stuck"):
            tick.set_color("#C44E52")
    ax.set_ylim(len(trucks) - 0.5, -0.5)
    ax.set_xlim(0, end * 1.01)
    counts = {s: sum(o.status == s for o in outcomes.values()) for s in OUTCOME_MARKS}
    summary = f"{len(trucks)} trucks: " + ", ".join(f"{n} {OUTCOME_MARKS[s][2].split(' (')[0]}"
                                                  for s, n in counts.items() if n)
    head = title or schedule_title(policy, instance, trace_scenario(trace, scenario))
    ax.set_title(f"{head}\n{summary}", fontsize=10)
    ax.set_xlabel("time (h)")
    states = [s for s in STATE_COLORS if any(k[1] == s for k in by)]
    what = {"charging": "charging (+kWh added)", "waiting": "waiting for a port"} if labels else {}
    handles = [Patch(color=STATE_COLORS[s], label=what.get(s, s)) for s in states]
    for s in (s for s in OUTCOME_MARKS if s in used_outcomes):
        marker, color, text = OUTCOME_MARKS[s]
        handles.append(Line2D([], [], ls="", marker=marker, color=color, ms=8, mew=2, label=text))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8,
              borderaxespad=0.0)
    ax.grid(axis="x", color="0.9", lw=0.6)
    ax.set_axisbelow(True)
    return ax


def _label_bars(ax: Any, df: Any, segs: list, y: dict[str, int], end: float, marks: dict[str, float]) -> None:
    """Charge bars: '+N kWh' (or '+N'); waits: 'wait H h' (or 'H h'); only where the text fits, clear
    of the end-of-day mark at `marks[truck]`."""
    added: dict[tuple[str, float], float] = {}
    for truck, ev in df.groupby("truck", sort=False):
        start = None
        for t, e, b in zip(ev["time_h"], ev["event"], ev["energy_kwh"]):
            if e == "charge_start":
                start = (t, b)
            elif e == "charged" and start is not None:
                added[(truck, start[0])] = b - start[1]
                start = None
    size = 6.5
    for s in segs:
        width = s.end_h - s.start_h
        if s.state == "charging" and (s.truck, s.start_h) in added:
            kwh = added[(s.truck, s.start_h)]
            texts = (f"+{kwh:.0f} kWh", f"+{kwh:.0f}")
        elif s.state == "waiting":
            texts = (f"wait {width:.1f} h", f"{width:.1f} h")
        else:
            continue
        room = width - (0.012 * end if abs(s.end_h - marks.get(s.truck, -1.0)) < 1e-9 else 0.0)
        text, rotation = _fit(ax, room, end, len(y), texts, size)
        if text:
            ax.text(s.start_h + room / 2, y[s.truck], text, ha="center", va="center", fontsize=size,
                    color="white", rotation=rotation, clip_on=True)
