"""Reading the simulator's event trace: the rows as a DataFrame, each truck's state intervals and
outcome, and each charger's ports in use and queue over time.

A trace is `Simulator(instance, trace=True).trace_rows` (tuples time_h, truck, event, node,
energy_kwh, status, ports_in_use, queue) or the CSV of `etruck simulate --trace` (with a
`scenario` column). On a row at a charger node, `ports_in_use` and `queue` are that charger's
state at that moment; `depart` rows name the trip's target, not the node left.
"""
from __future__ import annotations

from typing import Any, NamedTuple

TRACE_COLUMNS = ("time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue")
_STATE_OF_EVENT = {"depart": "routing", "charge_start": "charging", "queue": "waiting"}


class Segment(NamedTuple):
    """One interval of a truck's day: state routing | charging | waiting | unloading, or a zero-length
    failed | completed mark."""

    truck: str
    start_h: float
    end_h: float
    state: str


class Outcome(NamedTuple):
    """How a truck's episode ended: completed, stranded (battery empty on the road), stuck (no
    feasible action at `node`) or unfinished (the episode was cut by its time or step limit)."""

    truck: str
    status: str
    time_h: float
    node: str


def trace_frame(trace: Any, scenario: int | None = None) -> Any:
    """A trace as a DataFrame with TRACE_COLUMNS (one scenario of a CSV: `scenario`, else the first)."""
    import pandas as pd

    if isinstance(trace, pd.DataFrame):
        df = trace.copy()
    else:
        df = pd.DataFrame(list(trace), columns=list(TRACE_COLUMNS))
    if "scenario" in df.columns and len(df):
        pick = df["scenario"].iloc[0] if scenario is None else scenario
        df = df[df["scenario"] == pick]
    if df.empty:
        raise ValueError("the trace holds no rows" + (f" for scenario {scenario}" if scenario is not None else ""))
    df["truck"] = df["truck"].astype(str)
    df["node"] = df["node"].astype(str)
    df["time_h"] = df["time_h"].astype(float)
    for c in ("ports_in_use", "queue", "energy_kwh"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    return df.reset_index(drop=True)


def trace_scenario(trace: Any, scenario: int | None = None) -> int | None:
    """The scenario a figure of `trace` shows: `scenario`, else a CSV's first, else None."""
    if scenario is not None:
        return scenario
    cols = getattr(trace, "columns", ())
    if "scenario" in cols and len(trace):
        return int(trace["scenario"].iloc[0])
    return None


def truck_segments(trace: Any, scenario: int | None = None) -> list[Segment]:
    """Each truck's intervals, read from its events: depart → routing until arrival; charge_start →
    charging; queue → waiting until the port is given; arrive at a stop → unloading until unloaded."""
    df = trace_frame(trace, scenario)
    end_t = float(df["time_h"].max())
    segs = []
    for truck, ev in df.groupby("truck", sort=False):
        rows = list(zip(ev["time_h"], ev["event"]))
        for k, (t, e) in enumerate(rows):
            nxt = rows[k + 1] if k + 1 < len(rows) else None
            t1 = nxt[0] if nxt else end_t
            state = _STATE_OF_EVENT.get(e)
            if e == "arrive" and nxt and nxt[1] == "unloaded":
                state = "unloading"
            if state and t1 > t:
                segs.append(Segment(truck, t, t1, state))
            if e in ("failed", "completed"):
                segs.append(Segment(truck, t, t, e))
                break
    return segs


def truck_outcomes(trace: Any, scenario: int | None = None) -> dict[str, Outcome]:
    """Truck id → how its episode ended (see `Outcome`), in the order the trace first names them."""
    df = trace_frame(trace, scenario)
    end_t = float(df["time_h"].max())
    out = {}
    for truck, ev in df.groupby("truck", sort=False):
        events, times, nodes = list(ev["event"]), list(ev["time_h"]), list(ev["node"])
        last = events[-1]
        if last == "completed":
            out[truck] = Outcome(truck, "completed", times[-1], nodes[-1])
        elif last == "failed":
            on_road = len(events) > 1 and events[-2] == "depart"
            out[truck] = Outcome(truck, "stranded" if on_road else "stuck", times[-1], nodes[-1])
        else:
            out[truck] = Outcome(truck, "unfinished", end_t, nodes[-1])
    return out


def charger_occupancy(trace: Any, scenario: int | None = None,
                      ports: dict[str, int] | None = None) -> dict[str, Any]:
    """Charger node → DataFrame (time_h, in_use, queue): the state after each instant, one row per
    distinct time, from the trace's own `ports_in_use` / `queue` columns. The one change the trace
    does not record at the charger, a port freed by a truck that leaves without charging, is
    replayed as the simulator does it (the queue's head takes the port, else one fewer in use).
    A trace whose counts go negative (or above `ports`) is inconsistent: ValueError."""
    import math

    import pandas as pd

    df = trace_frame(trace, scenario)
    chargers = set(df.loc[df["ports_in_use"].notna(), "node"])
    state = {c: (0, 0) for c in chargers}
    points: dict[str, list[tuple[float, int, int]]] = {c: [(0.0, 0, 0)] for c in chargers}
    holding: dict[str, str] = {}
    last: dict[str, tuple[str, str]] = {}
    for t, truck, e, node, used, queued in zip(df["time_h"], df["truck"], df["event"], df["node"],
                                               df["ports_in_use"], df["queue"]):
        prev_e, prev_node = last.get(truck, (None, None))
        if e == "decide" and node in chargers and truck not in holding and (
                prev_e is None or (prev_e in ("arrive", "queue") and prev_node == node)):
            holding[truck] = node  # a port taken on arrival, at the start, or handed over from the queue
        elif e == "depart" and truck in holding:
            c = holding.pop(truck)  # released before the trip; the row itself is at the target
            in_use, q = state[c]
            state[c] = (in_use, q - 1) if q > 0 else (in_use - 1, 0)
            points[c].append((t, *state[c]))
        elif e in ("charged", "failed", "completed"):
            holding.pop(truck, None)  # released; the snapshots at this charger show it
        if node in chargers and not (math.isnan(used) or math.isnan(queued)):
            state[node] = (int(used), int(queued))
            points[node].append((t, *state[node]))
        last[truck] = (e, node)
    out = {}
    for c, pts in points.items():
        d = pd.DataFrame(pts, columns=["time_h", "in_use", "queue"])
        d = d.groupby("time_h", sort=False).tail(1).reset_index(drop=True)  # the state after each instant
        bad = d[(d["in_use"] < 0) | (d["queue"] < 0)]
        if ports is not None and c in ports:
            bad = pd.concat([bad, d[d["in_use"] > ports[c]]])
        if len(bad):
            r = bad.iloc[0]
            raise ValueError(f"the trace is inconsistent at charger {c}, t = {r.time_h:g} h: {int(r.in_use)} "
                             f"ports in use, {int(r.queue)} queued" + (f" of {ports[c]} ports" if ports and c in
                                                                        ports else ""))
        out[c] = d
    return out
