"""The figures: every single-panel function draws on the Axes it is given and returns it; the
Gantt chart's title, outside legend, marks and labels; route maps of a plan without a silent cap;
charging curves of an instance's chargers; the occupancy capacity line."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from etruck_opt import plots
from etruck_opt.charging import ChargingCurve
from etruck_opt.plan import Plan, Step, TruckRoute
from tests.helpers import build, charger, instance_dict, line_network, truck


def _row(t, truck_id, event, node, energy=100.0, status="action_pending", used="", queued=""):
    return (t, truck_id, event, node, energy, status, used, queued)


# T0: drives, waits 3 h at charger n2, charges 4 h (+150 kWh), finishes; T1: strands on the road.
TRACE = [
    _row(0.0, "T0", "decide", "n0"), _row(0.0, "T0", "depart", "n2", status="routing", used=1, queued=0),
    _row(0.0, "T1", "decide", "n0"), _row(0.0, "T1", "depart", "n4", status="routing"),
    _row(1.0, "T0", "arrive", "n2", used=1, queued=0),
    _row(1.0, "T0", "queue", "n2", status="waiting", used=1, queued=1),
    _row(2.5, "T1", "failed", "n0", energy=20.0, status="failed"),
    _row(4.0, "T0", "decide", "n2", used=1, queued=0),
    _row(4.0, "T0", "charge_start", "n2", status="charging", used=1, queued=0),
    _row(8.0, "T0", "charged", "n2", energy=250.0, used=1, queued=0),
    _row(8.0, "T0", "decide", "n2", energy=250.0, used=0, queued=0),
    _row(8.0, "T0", "depart", "n3", energy=250.0, status="routing"),
    _row(9.0, "T0", "arrive", "n3", energy=200.0), _row(9.2, "T0", "unloaded", "n3", energy=200.0),
    _row(9.2, "T0", "completed", "n3", energy=200.0, status="completed"),
]


@pytest.fixture(scope="module")
def fleet():
    """A 5-node line, chargers at n2 (2 ports) and n4 (linear 40 kW), 12 trucks."""
    trucks = [truck(f"T{k}", "n0", ["n3", "n1"] if k % 2 else ["n1", "n3"]) for k in range(12)]
    chargers = [charger("n2", 2), charger("n4", 1, {"type": "linear", "power_kw": 40.0, "efficiency": 0.9})]
    return build(instance_dict(line_network(5), chargers, trucks))


def _plan(inst) -> Plan:
    routes = []
    for t in inst.trucks:
        a, b = t.deliveries
        steps = (Step("drive", a, 1.0, 350.0, 1.0), Step("unload", a, 0.2, 350.0, 1.2),
                 Step("drive", "n2", 1.0, 300.0, 2.2), Step("charge", "n2", 1.5, 380.0, 3.7, command_h=1.5),
                 Step("drive", b, 1.0, 330.0, 4.7), Step("unload", b, 0.2, 330.0, 4.9))
        routes.append(TruckRoute(t.id, steps))
    return Plan(method="hand", status="feasible", routes=tuple(routes), instance=inst.name)


def test_every_single_panel_function_draws_on_the_given_axes_and_returns_it(fleet):
    grid = pd.DataFrame({"trucks": [1, 1, 5, 5], "stops": [1, 2, 1, 2], "normalized_reward": [1.0, 0.9, 1.1, 0.95]})
    wins = pd.DataFrame({"instance": ["a", "a"], "method": ["x", "y"], "win_ratio": [40.0, 60.0]})
    calls = [lambda ax: plots.charging_curve(ax), lambda ax: plots.soc_over_time(ax),
             lambda ax: plots.charging_curve(ax, curve=fleet.chargers[1].curve),
             lambda ax: plots.gantt(TRACE, ax=ax), lambda ax: plots.occupancy(TRACE, ax=ax),
             lambda ax: plots.route_map(fleet, ax=ax), lambda ax: plots.route_map(fleet, ax=ax, plan=_plan(fleet)),
             lambda ax: plots.route_map(fleet, ax=ax, trace=TRACE),
             lambda ax: plots.winratio_bars(wins, ax=ax), lambda ax: plots.heatmap(grid, ax=ax)]
    for call in calls:
        fig, ax = plt.subplots()
        assert call(ax) is ax
        assert ax.has_data() or ax.images
        plt.close(fig)
    assert plots.gantt(TRACE).figure is not None  # ax=None: a new figure


def test_gantt_title_outside_legend_marks_and_labels(fleet):
    ax = plots.gantt(TRACE, policy="heuristic", instance=fleet, scenario=3)
    title = ax.get_title()
    assert "heuristic on tiny, scenario 3" in title
    assert "1 completed, 1 stranded on the road" in title
    fig = ax.figure
    fig.canvas.draw()
    legend, frame = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert legend.x0 >= frame.x1  # outside the axes, to the right
    texts = {t.get_text() for t in ax.texts}
    assert "+150 kWh" in texts and "wait 3.0 h" in texts
    xs = [(line.get_xdata()[0], line.get_ydata()[0]) for line in ax.get_lines() if line.get_marker() == "X"]
    assert xs == [(2.5, 1)]  # T1 (row 1) stranded at 2.5 h
    assert [t.get_color() for t in ax.get_yticklabels()][1] == "#C44E52"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "stranded on the road (battery empty)" in labels and "completed" in labels


def test_gantt_of_a_csv_names_the_scenario_it_shows():
    df = pd.DataFrame([(7, *r) for r in TRACE] + [(8, *r) for r in TRACE], columns=["scenario", *plots.TRACE_COLUMNS])
    assert plots.gantt(df).get_title().startswith("Fleet schedule: scenario 7\n")
    assert "scenario 8" in plots.gantt(df, scenario=8).get_title()


def test_route_map_of_a_plan_draws_every_truck_and_says_when_it_leaves_some_out(fleet):
    ax = plots.route_map(fleet, plan=_plan(fleet))
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [n for n in names if n.startswith("T")] == [f"T{k}" for k in range(12)]  # no cap at 10
    assert "plan (hand, feasible)" in ax.get_title()
    assert "node labels left out for 12 trucks" in ax.get_title()
    ax = plots.route_map(fleet, plan=_plan(fleet), max_trucks=3)
    assert "3 of 12 trucks shown" in ax.get_title()
    texts = {t.get_text() for t in ax.texts}
    assert {"T0", "T1", "T2", "n1", "n3"} <= texts  # trucks and their stops named
    assert "n2: 1.5 h, 1.5 h, 1.5 h" in texts  # the charge stops, with their hours
    stars = [c for c in ax.collections if c.get_paths() and len(c.get_offsets()) and
             np.allclose(c.get_offsets(), [[2.0, 0.0]]) and c.get_sizes()[0] == 120]
    assert len(stars) == 3


def test_route_map_of_a_trace_marks_the_stranded_trip(fleet):
    paths = {p.truck: p for p in plots.trace_paths(TRACE, fleet)}
    assert paths["T0"].nodes == ("n0", "n2", "n3")
    assert paths["T0"].charges == (("n2", 4.0),) and paths["T0"].deliveries == ("n3",)
    assert paths["T1"].nodes == ("n0",) and paths["T1"].stranded_to == "n4"
    ax = plots.route_map(fleet, trace=TRACE)
    assert "stranded on the way" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_charging_curve_of_each_kind_draws_the_simulators_power(fleet):
    lin = fleet.chargers[1].curve
    ax = plots.charging_curve(curve=lin, capacity_kwh=400.0)
    power = ax.get_lines()[0].get_ydata()
    assert np.allclose(power, 40.0 * 0.9)
    pwl = ChargingCurve("piecewise_linear", breakpoints=((0.0, 0.0), (2.0, 200.0), (6.0, 400.0)))
    ax = plots.charging_curve(curve=pwl)
    assert np.allclose(ax.get_lines()[0].get_ydata(), [100.0, 50.0, 50.0])
    ax = plots.soc_over_time(curve=pwl, soc0=0.0, hours=None)
    t, soc = ax.get_lines()[0].get_data()
    assert soc[-1] == pytest.approx(100.0) and t[-1] == pytest.approx(6.3)
    cccv = fleet.chargers[0].curve
    ax = plots.charging_curve(curve=cccv)
    assert max(ax.get_lines()[0].get_ydata()) == pytest.approx(cccv.peak_kw * cccv.efficiency)
    assert ax.get_lines()[1].get_ydata()[0] == pytest.approx(cccv.peak_kw * cccv.efficiency)  # the linear model


def test_occupancy_draws_the_port_capacity_of_the_instance(fleet):
    ax = plots.occupancy(TRACE, instance=fleet)
    assert "n2" in ax.get_title()
    caps = [line for line in ax.get_lines() if line.get_linestyle() == "--"]
    assert len(caps) == 1 and caps[0].get_ydata()[0] == 2
    in_use = [line for line in ax.get_lines() if line.get_label() == "ports in use"]
    demand = [line for line in ax.get_lines() if line.get_label() == "in use + queued"]
    assert max(in_use[0].get_ydata()) == 1 and max(demand[0].get_ydata()) == 2  # one charging, one queued
    fig = plots.occupancy_figure(TRACE, instance=fleet, top=5)
    assert "the 1 busiest of 2 stations" in fig._suptitle.get_text()
    with pytest.raises(ValueError, match="no trace row at charger 'n9'"):
        plots.occupancy(TRACE, station="n9")


def test_figures_are_written_atomically_in_the_suffixs_format(tmp_path):
    for name in ("g.png", "g.svg", "g.pdf"):
        plots.save(plots.gantt(TRACE), tmp_path / name)
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    assert b"<svg" in (tmp_path / "g.svg").read_bytes()[:500]
    assert (tmp_path / "g.pdf").read_bytes()[:4] == b"%PDF"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.pdf", "g.png", "g.svg"]
