"""Route maps: each truck's path on the network (a saved plan, a simulated trace, or the instance's
delivery order), with its start, deliveries and charge stops marked and the nodes named."""
from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

from .axes import new_axes
from .trace import trace_frame, truck_outcomes

LABEL_TRUCKS = 10  # more trucks than this: node labels left out (said on the figure)
LEGEND_TRUCKS = 20  # more trucks than this: no legend entry per truck (said on the figure)


class TruckPath(NamedTuple):
    """The nodes one truck passes in order, where it delivered, where it charged (node, hours) and,
    for a truck stranded on the road, the node it was driving to."""

    truck: str
    nodes: tuple[str, ...]
    deliveries: tuple[str, ...]
    charges: tuple[tuple[str, float], ...] = ()
    stranded_to: str | None = None


def layout(network: Any) -> tuple[np.ndarray, bool]:
    """Node positions: the network's coordinates, else a classical MDS embedding of the symmetrised
    travel times (for networks without coordinates, e.g. California). Returns (xy, from_coordinates)."""
    if network.coordinates is not None:
        return np.asarray(network.coordinates, dtype=float), True
    t = np.array(network.time_h, dtype=float)
    d = np.fmin(t, t.T)
    fill = np.nanmax(d) if np.isfinite(np.nanmax(d)) else 1.0
    d = np.nan_to_num(d, nan=fill)
    np.fill_diagonal(d, 0.0)
    n = len(d)
    j = np.eye(n) - 1.0 / n
    b = -0.5 * j @ (d**2) @ j
    w, v = np.linalg.eigh(b)
    order = np.argsort(w)[::-1][:2]
    return v[:, order] * np.sqrt(np.maximum(w[order], 0.0)), False


def plan_paths(plan: Any, instance: Any) -> list[TruckPath]:
    """Each routed truck of a `Plan`: its start, then every node it drives to."""
    start = {t.id: t.start for t in instance.trucks}
    fleet = dict(instance.fleet)
    out = []
    for r in plan.routes:
        s = start.get(r.truck, fleet.get("start"))
        nodes = ([s] if s else []) + [st.node for st in r.steps if st.kind == "drive"]
        out.append(TruckPath(r.truck, tuple(nodes), tuple(st.node for st in r.steps if st.kind == "unload"),
                             tuple((st.node, st.hours) for st in r.steps if st.kind == "charge" and st.hours > 0)))
    return out


def trace_paths(trace: Any, instance: Any, scenario: int | None = None) -> list[TruckPath]:
    """Each truck of a trace: its start, then every node it arrived at; deliveries, charge
    sessions and (for a stranded truck) the trip it did not finish."""
    df = trace_frame(trace, scenario)
    start = {t.id: t.start for t in instance.trucks}
    outcomes = truck_outcomes(df)
    out = []
    for truck, ev in df.groupby("truck", sort=False):
        nodes = [start[truck]] if truck in start else []
        charges, dels, since, target = [], [], None, None
        for t, e, node in zip(ev["time_h"], ev["event"], ev["node"]):
            if e == "arrive":
                nodes.append(node)
            elif e == "depart":
                target = node
            elif e == "unloaded":
                dels.append(node)
            elif e == "charge_start":
                since = t
            elif e == "charged" and since is not None:
                charges.append((node, t - since))
                since = None
        stranded = target if outcomes[truck].status == "stranded" else None
        out.append(TruckPath(truck, tuple(nodes), tuple(dels), tuple(charges), stranded))
    return out


def instance_paths(instance: Any) -> list[TruckPath]:
    """Each truck's start → deliveries (→ end) in the instance's order: a view of the input, not a plan."""
    return [TruckPath(t.id, tuple([t.start, *t.deliveries] + ([t.end] if t.end else [])), t.deliveries)
            for t in instance.trucks]


def route_map(instance: Any, ax: Any = None, trace: Any = None, scenario: int | None = None,
              trucks: Sequence[str] | None = None, max_trucks: int | None = None, plan: Any = None,
              title: str | None = None, zoom: bool = True) -> Any:
    """Each truck's path on the network: from `plan`, else from `trace`, else the instance's delivery
    order. Arrows give the direction; ■ start, ● delivery, ★ charge stop (chargers named with the hours
    charged there), ▲ chargers by ports. `trucks` / `max_trucks` pick which; the title says when
    trucks or labels are left out; `zoom` frames the drawn routes rather than the whole network.
    Returns the Axes."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyArrowPatch

    net = instance.network
    xy, real = layout(net)
    idx = net.index
    if plan is not None:
        paths, source = plan_paths(plan, instance), f"plan ({plan.method}, {plan.status})"
    elif trace is not None:
        paths, source = trace_paths(trace, instance, scenario), "simulated"
    else:
        paths, source = instance_paths(instance), "delivery order of the instance, not a plan"
    by_truck = {p.truck: p for p in paths}
    if trucks is not None:
        unknown = [t for t in trucks if t not in by_truck]
        if unknown:
            raise ValueError(f"no route for truck(s) {', '.join(unknown)}")
        chosen = [by_truck[t] for t in trucks]
    else:
        chosen = paths[:max_trucks] if max_trucks else paths
    n = len(chosen)
    labels = n <= LABEL_TRUCKS
    box = _frame(xy, chosen, idx) if zoom else None
    w, h = (box[1] - box[0]) if box is not None else np.ptp(xy, axis=0)
    ax = new_axes(ax, (10.0, float(np.clip(6.6 * h / max(w, 1e-9) + 1.0, 3.5, 9.0))))
    ax.scatter(xy[:, 0], xy[:, 1], s=5, color="0.8", zorder=1)
    if instance.chargers:
        cxy = np.array([xy[idx[c.node]] for c in instance.chargers])
        ports = np.array([c.ports for c in instance.chargers], dtype=float)
        ax.scatter(cxy[:, 0], cxy[:, 1], s=30 + 25 * np.sqrt(ports), marker="^", color="#B8DDB9",
                   edgecolor="0.3", lw=0.6, zorder=2)
    colors = _colors(n)
    charged_at: dict[str, list[float]] = {}
    for k, p in enumerate(chosen):
        color = colors[k]
        pts = np.array([xy[idx[v]] for v in p.nodes if v in idx])
        for a, b in zip(pts[:-1], pts[1:]):
            ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=9, color=color, lw=1.3,
                                         alpha=0.85, shrinkA=3, shrinkB=3, zorder=3))
        if p.stranded_to is not None and p.stranded_to in idx and len(pts):
            b = xy[idx[p.stranded_to]]
            ax.plot([pts[-1][0], b[0]], [pts[-1][1], b[1]], ls=":", color=color, lw=1.3, zorder=3)
            ax.plot(*(0.5 * (pts[-1] + b)), "X", color="#C44E52", mec="white", ms=9, zorder=6)
        if len(pts):
            ax.plot(*pts[0], "s", ms=8, color=color, mec="black", mew=0.7, zorder=5)
        d = np.array([xy[idx[v]] for v in p.deliveries if v in idx])
        if len(d):
            ax.scatter(d[:, 0], d[:, 1], s=34, marker="o", color=color, edgecolor="black", lw=0.6, zorder=5)
        c = np.array([xy[idx[v]] for v, _ in p.charges if v in idx])
        if len(c):
            ax.scatter(c[:, 0], c[:, 1], s=120, marker="*", color=color, edgecolor="black", lw=0.6, zorder=6)
        for v, h in p.charges:
            charged_at.setdefault(v, []).append(h)
        if labels and len(pts):
            _label(ax, pts[0], p.truck, color, "left")
            for v in dict.fromkeys(p.deliveries):
                if v in idx:
                    _label(ax, xy[idx[v]], v, "0.25")
    if labels:
        for v, hours in charged_at.items():
            if v in idx:
                _label(ax, xy[idx[v]], f"{v}: " + ", ".join(f"{h:.1f} h" for h in hours), "#2E6B31", "below")
    notes = []
    if n < len(paths):
        notes.append(f"{n} of {len(paths)} trucks shown")
    if not labels and n:
        notes.append(f"node labels left out for {n} trucks (pick ≤ {LABEL_TRUCKS} with trucks=)")
    head = title or f"Routes on {instance.name}: {source}"
    ax.set_title(head + ("\n" + "; ".join(notes) if notes else ""), fontsize=10)
    if real:
        ax.set(xlabel="x (km)", ylabel="y (km)")
    else:
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("layout: MDS of travel times (no coordinates)")
    if box is not None:
        ax.set_xlim(box[0][0], box[1][0])
        ax.set_ylim(box[0][1], box[1][1])
        ax.set_aspect("equal", adjustable="box")
    else:
        ax.set_aspect("equal", adjustable="datalim")
    handles = [Line2D([], [], color=colors[k], lw=2, label=p.truck) for k, p in enumerate(chosen)] \
        if n <= LEGEND_TRUCKS else []
    handles += [Line2D([], [], ls="", marker="s", color="0.6", mec="black", label="start"),
                Line2D([], [], ls="", marker="o", color="0.6", mec="black", label="delivery"),
                Line2D([], [], ls="", marker="*", ms=11, color="0.6", mec="black", label="charge stop"),
                Line2D([], [], ls="", marker="^", ms=8, color="#B8DDB9", mec="0.3", label="charger (size: ports)")]
    if any(p.stranded_to for p in chosen):
        handles.append(Line2D([], [], ls=":", marker="X", color="#C44E52", label="stranded on the way"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8,
              borderaxespad=0.0, ncol=2 if len(handles) > 24 else 1)
    return ax


def _frame(xy: np.ndarray, paths: Sequence[TruckPath], idx: dict[str, int]) -> np.ndarray | None:
    """[[x0, y0], [x1, y1]]: the drawn routes' bounding box with a margin (None without routes)."""
    drawn = [xy[idx[v]] for p in paths for v in (*p.nodes, *([p.stranded_to] if p.stranded_to else [])) if v in idx]
    if not drawn:
        return None
    pts = np.array(drawn)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = np.maximum(0.08 * (hi - lo), 0.04 * np.ptp(xy, axis=0))
    pad = np.where(pad > 0, pad, max(float(pad.max()) * 3.0, 1.0))  # a flat extent (nodes on a line)
    return np.array([lo - pad, hi + pad])


def _colors(n: int) -> list[Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(k % cmap.N) for k in range(n)]


def _label(ax: Any, at: Any, text: str, color: Any, where: str = "right") -> None:
    """A node's name beside it: right-above (stops), right-below (charge stops) or left-above, bold
    and on top (a truck at its start)."""
    dx, dy, ha = {"right": (4, 4, "left"), "below": (4, -9, "left"), "left": (-5, 5, "right")}[where]
    ax.annotate(text, at, xytext=(dx, dy), textcoords="offset points", fontsize=7 if where == "left" else 6.5,
                color=color, ha=ha, weight="bold" if where == "left" else "normal", zorder=8 if where == "left" else 7,
                bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.6))
