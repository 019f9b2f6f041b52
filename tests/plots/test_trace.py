"""Reading the event trace: charger occupancy from the trace's own columns (never negative, equal
to the simulator's state after every instant, same-instant hand-overs included), truck outcomes."""
from __future__ import annotations

import numpy as np
import pytest

from etruck_opt import plots
from etruck_opt.sim.actions import CHARGE, NAV_DELIVERY
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode
from tests.helpers import build, queue_instance


class Recording(Simulator):
    """A simulator that also records, at every trace row, the true ports in use and queue lengths."""

    def reset(self, seed: int = 0) -> None:
        self.truth: list[tuple[float, tuple[int, ...], tuple[int, ...]]] = []
        super().reset(seed)

    def _trace(self, i: int, event: str, node: int) -> None:
        super()._trace(i, event, node)
        self.truth.append((self.t, tuple(self.in_use), tuple(len(q) for q in self.queue)))


class Handover:
    """Even trucks leave a charger at once when they can (the port is handed over in the same
    instant); odd trucks charge the shortest duration first."""

    name = "handover"

    def reset(self, sim, seed):
        self.space = sim.space

    def act(self, d):
        kinds = {a: self.space.kind(a) for a in d.actions}
        charges = [a for a in d.actions if kinds[a] == CHARGE]
        if charges and d.truck % 2 == 1:
            return charges[0]
        drives = [a for a in d.actions if kinds[a] != CHARGE]
        deliveries = [a for a in drives if kinds[a] == NAV_DELIVERY]
        return (deliveries or drives or charges)[0]


def _step_value(d, t: float) -> tuple[int, int]:
    k = int(np.searchsorted(d["time_h"].to_numpy(), t, side="right")) - 1
    return int(d["in_use"].iloc[k]), int(d["queue"].iloc[k])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_occupancy_equals_the_simulators_state_after_every_instant(seed):
    inst = build(queue_instance(6, 1, noise=seed > 0))
    sim = Recording(inst, trace=True)
    run_episode(sim, Handover(), seed)
    occ = plots.charger_occupancy(sim.trace_rows, ports={c.node: c.ports for c in inst.chargers})
    df = plots.trace_frame(sim.trace_rows)
    # the cases at stake happened: a truck got a port (on arrival or from the queue) and left it in
    # the same instant, the departure row naming its target and not the charger
    quick = 0
    for _, ev in df.groupby("truck"):
        e = list(zip(ev["event"], ev["node"], ev["time_h"]))
        quick += sum(a[0] in ("arrive", "queue") and b[:2] == ("decide", a[1]) and c[0] == "depart"
                     and a[2] == b[2] == c[2] and a[1] in occ for a, b, c in zip(e, e[1:], e[2:]))
    assert quick >= 2
    last_truth = {}
    for t, use, q in sim.truth:
        last_truth[t] = (use, q)
    for k, c in enumerate(inst.chargers):
        d = occ[c.node]
        assert (d["in_use"] >= 0).all() and (d["queue"] >= 0).all()
        assert (d["in_use"] <= c.ports).all()
        assert d["time_h"].is_unique
        for t, (use, q) in last_truth.items():
            assert _step_value(d, t) == (use[k], q[k]), (c.node, t)


def _row(t, truck, event, node, energy=100.0, status="action_pending", used="", queued=""):
    return (t, truck, event, node, energy, status, used, queued)


def test_a_port_taken_and_left_in_one_instant_never_shows_negative():
    """The case that drew −1 before: A arrives at a free port and leaves in the same instant;
    then B waits behind C and gets the port handed over as C leaves (same instant again)."""
    rows = [
        _row(0.0, "A", "decide", "s", used=""), _row(0.0, "A", "depart", "c", status="routing", used=0, queued=0),
        _row(1.0, "A", "arrive", "c", used=0, queued=0), _row(1.0, "A", "decide", "c", used=1, queued=0),
        _row(1.0, "A", "depart", "x", status="routing"),  # A left: the release is not recorded at c
        _row(2.0, "C", "arrive", "c", used=0, queued=0), _row(2.0, "C", "decide", "c", used=1, queued=0),
        _row(2.0, "C", "charge_start", "c", status="charging", used=1, queued=0),
        _row(2.5, "B", "arrive", "c", used=1, queued=0),
        _row(2.5, "B", "queue", "c", status="waiting", used=1, queued=1),
        _row(3.0, "C", "charged", "c", energy=150.0, used=1, queued=1),
        _row(3.0, "B", "decide", "c", used=1, queued=0), _row(3.0, "C", "decide", "c", energy=150.0, used=1, queued=0),
        _row(3.0, "C", "depart", "x", energy=150.0, status="routing"),
        _row(3.0, "B", "depart", "x", status="routing"),  # B leaves at once: the port is free again
        _row(4.0, "A", "arrive", "x"), _row(4.0, "A", "completed", "x", status="completed"),
    ]
    d = plots.charger_occupancy(rows, ports={"c": 1})["c"]
    assert list(zip(d["time_h"], d["in_use"], d["queue"])) == [
        (0.0, 0, 0), (1.0, 0, 0), (2.0, 1, 0), (2.5, 1, 1), (3.0, 0, 0)]
    fig = plots.occupancy_figure(rows, stations=["c"])
    ys = np.concatenate([line.get_ydata() for ax in fig.axes for line in ax.get_lines()])
    assert len(ys) and ys.min() >= 0


def test_an_inconsistent_trace_is_an_error_not_a_negative_count():
    rows = [_row(0.0, "A", "decide", "c", used=0, queued=0),  # holds no port by the snapshot …
            _row(0.0, "A", "depart", "x", status="routing")]  # … yet its departure frees one
    with pytest.raises(ValueError, match="inconsistent at charger c"):
        plots.charger_occupancy(rows)
    over = [_row(0.0, "A", "decide", "c", used=3, queued=0)]
    with pytest.raises(ValueError, match="of 2 ports"):
        plots.charger_occupancy(over, ports={"c": 2})


def test_truck_outcomes_tell_stranded_from_stuck_and_unfinished():
    rows = [_row(0.0, "A", "decide", "s"), _row(0.0, "A", "depart", "x", status="routing"),
            _row(2.0, "A", "failed", "s", status="failed"),  # failed on the road
            _row(0.0, "B", "decide", "s"), _row(1.0, "B", "failed", "s", status="failed"),
            _row(0.0, "C", "decide", "s"), _row(0.0, "C", "depart", "x", status="routing"),
            _row(3.0, "C", "arrive", "x"), _row(3.0, "C", "completed", "x", status="completed"),
            _row(0.0, "D", "decide", "s"), _row(0.0, "D", "depart", "x", status="routing")]
    out = plots.truck_outcomes(rows)
    assert {k: (o.status, o.time_h) for k, o in out.items()} == {
        "A": ("stranded", 2.0), "B": ("stuck", 1.0), "C": ("completed", 3.0), "D": ("unfinished", 3.0)}


def test_a_csv_trace_shows_its_first_scenario_unless_told(tmp_path):
    import pandas as pd

    rows = [(s, *_row(float(s), "A", "decide", "s")) for s in (4, 7)]
    df = pd.DataFrame(rows, columns=["scenario", *plots.TRACE_COLUMNS])
    assert plots.trace_frame(df)["time_h"].tolist() == [4.0]
    assert plots.trace_frame(df, 7)["time_h"].tolist() == [7.0]
    assert plots.trace_scenario(df) == 4
    with pytest.raises(ValueError, match="scenario 5"):
        plots.trace_frame(df, 5)
