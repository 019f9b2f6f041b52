"""Figures (matplotlib): charging curves, the fleet Gantt chart, charger occupancy, route maps,
win ratios and the generalisation heatmap. Each single-panel function draws on `ax` (a new
figure when None) and returns the Axes; the multi-panel ones take `axes` and return the Figure;
`save(ax_or_fig, path)` writes PNG / SVG / PDF by the suffix."""
from .axes import new_axes, save
from .curves import charging_curve, charging_figure, describe_curve, soc_over_time
from .evaluation import heatmap, winratio_bars
from .gantt import OUTCOME_MARKS, STATE_COLORS, gantt, schedule_title
from .occupancy import busiest_stations, charger_ports, occupancy, occupancy_figure
from .routes import TruckPath, instance_paths, layout, plan_paths, route_map, trace_paths
from .trace import (
    TRACE_COLUMNS,
    Outcome,
    Segment,
    charger_occupancy,
    trace_frame,
    trace_scenario,
    truck_outcomes,
    truck_segments,
)

__all__ = ["OUTCOME_MARKS", "STATE_COLORS", "TRACE_COLUMNS", "Outcome", "Segment", "TruckPath", "busiest_stations",
           "charger_occupancy", "charger_ports", "charging_curve", "charging_figure", "describe_curve", "gantt",
           "heatmap", "instance_paths", "layout", "new_axes", "occupancy", "occupancy_figure", "plan_paths",
           "route_map", "save", "schedule_title", "soc_over_time", "trace_frame", "trace_paths", "trace_scenario",
           "truck_outcomes", "truck_segments", "winratio_bars"]
