"""Hand-made MILP test instances as JSON-like dicts, and the check that a plan's predictions are
exactly what the deterministic simulator does."""
import pytest

from etruck_opt.instance import instance_from_json
from tests.helpers import follow_plan


def network(names, time, energy):
    """A network dict from node names and the travel-time and energy matrices."""
    return {"nodes": names, "travel_time_h": time, "energy_kwh": energy}


def instance(net, chargers, trucks, *, alpha=1.0, unloading=0.5, durations=None, require=False, name="tiny"):
    """A noise-free `Instance` over `net`, loaded through the package's own validation."""
    dec = {"alpha": alpha, "k_chg": 5, "require_reachable_charger": require}
    if durations is not None:
        dec["charge_durations_h"] = durations
    return instance_from_json({
        "format": "etruck-opt/instance", "version": 1, "name": name, "network": net, "chargers": chargers,
        "trucks": trucks, "unloading_h": unloading, "uncertainty": {"enabled": False}, "decision": dec})


def truck(tid, start, deliveries, *, battery=100.0, bmin=0.0, order="sequential", end=None, max_h=None, b0=None):
    """A truck dict; full battery at the start unless `b0` is given."""
    return {"id": tid, "battery_kwh": battery, "min_energy_kwh": bmin,
            "initial_energy_kwh": battery if b0 is None else b0, "start": start, "deliveries": deliveries,
            "order": order, "end": end, "max_duration_h": max_h}


def linear(node, ports=1, kw=50.0):
    """A charger dict with a linear curve (constant power, efficiency 1)."""
    return {"node": node, "ports": ports, "curve": {"type": "linear", "power_kw": kw, "efficiency": 1.0}}


def assert_agrees(inst, plan, tol=1e-6):
    """Every predicted arrival / end of charge / end of unloading (time and energy) and every
    truck total equals what the simulator does."""
    sim, fol = follow_plan(inst, plan, trace=True)
    assert fol.deviations == 0
    m = sim.metrics()
    assert m.success
    tot = plan.predicted_totals()
    for k in ("routing_time_h", "charging_time_h", "waiting_time_h", "unloading_time_h", "total_time_h"):
        assert getattr(m, k) == pytest.approx(tot[k], abs=tol), k
    assert m.charging_sessions == tot["charging_sessions"]
    for r in plan.routes:
        ev = [row for row in sim.trace_rows if row[1] == r.truck and row[2] in ("arrive", "charged", "unloaded")]
        steps = [s for s in r.steps if s.kind != "charge" or s.hours > 1e-9]
        assert len(ev) == len(steps), r.truck
        for row, s in zip(ev, steps):
            assert row[2] == {"drive": "arrive", "charge": "charged", "unload": "unloaded"}[s.kind]
            assert row[3] == s.node
            assert row[0] == pytest.approx(s.time_h, abs=tol)
            assert row[4] == pytest.approx(s.energy_after_kwh, abs=tol)
    return m


def queue_at_one_port(n: int = 14, max_h: float | None = None):
    """n trucks from staggered starts (1 h + 0.05 h·i to the charger c) must all charge at the
    one-port charger c (0.4 h each) on their way to d: a heavy conflict (more than 2·max_exact
    trucks), re-planned in order; a second station c2 is a 0.5 h detour."""
    from tests.solvers.milp.builders import instance, linear, network, truck

    starts = [f"s{i}" for i in range(n)]
    names = starts + ["c", "c2", "d"]
    N = len(names)
    t = [[50.0] * N for _ in range(N)]
    e = [[500.0] * N for _ in range(N)]
    for a in range(N):
        t[a][a], e[a][a] = 0.0, 0.0
    ix = {v: k for k, v in enumerate(names)}

    def edge(u, v, hours, kwh):
        t[ix[u]][ix[v]] = t[ix[v]][ix[u]] = hours
        e[ix[u]][ix[v]] = e[ix[v]][ix[u]] = kwh

    for i, s in enumerate(starts):
        edge(s, "c", 1.0 + 0.05 * i, 60.0)
        edge(s, "c2", 1.25 + 0.05 * i, 60.0)
    edge("c", "d", 1.0, 60.0)
    edge("c2", "d", 1.25, 60.0)
    edge("c", "c2", 0.25, 5.0)
    trucks = [truck(f"T{i}", s, ["d"], max_h=max_h) for i, s in enumerate(starts)]
    return instance(network(names, t, e), [linear("c"), linear("c2")], trucks, name="one-port-queue")
