"""Port capacity: the intervals in which a charger's ports are all taken, and the re-plans around them."""
import pytest

from tests.solvers.milp.builders import queue_at_one_port


def test_blocked_intervals_count_visits_without_charge():
    from types import SimpleNamespace

    from etruck_opt.solvers.milp.ports import blocked_intervals
    from etruck_opt.solvers.milp.types import PORT_SEP, PortVisit, TruckSolution

    ctx = SimpleNamespace(ports=[1, 2])

    def sol(t, *visits):
        return TruckSolution(t, (), tuple(PortVisit(*v, (t, 0, 1)) for v in visits), 0.0)

    sols = {0: sol(0, (0, 5.0, 5.0), (1, 1.0, 3.0)), 1: sol(1, (1, 2.0, 4.0)), 2: sol(2)}
    out = blocked_intervals(ctx, sols, 2)
    assert out[0] == [(5.0, 5.0 + PORT_SEP, 5.0)]  # passing a 1-port charger holds it for an instant
    assert out[1] == [(2.0, 3.0, 2.0)]  # both ports of charger 1 busy; the last to start came at 2.0


def test_the_windowed_dp_keeps_out_of_the_windows_and_times_its_plan_as_the_model_does():
    import numpy as np

    from etruck_opt.solvers.core.deadline import Deadline
    from etruck_opt.solvers.core.windows import PortWindows, start_times
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.incumbent import Incumbents
    from etruck_opt.solvers.milp.specs import sequential_spec
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.windowed_dp import WindowedDP

    inst = queue_at_one_port(3)
    ctx = Ctx(inst, Settings(time_limit=10))
    spec, _ = sequential_spec(ctx, 0)
    builder = Incumbents(ctx, None)
    alone = builder.of(spec, Deadline(5.0)).sol
    (c, S, E, _), = alone.visits
    assert ctx.inst.chargers[c].node == "c" and S == 1.0 and E > S
    free = builder.around(spec, alone, {}, True)
    assert free.finish == alone.finish  # no windows: the same plan, timed alike
    cases = ((False, {c: [(0.9, 3.0, 0.9)]}), (True, {c: [(0.9, 3.0, 0.9)]}), (True, {c: [(1.2, 1.9, 1.2)]}))
    for wait_ok, blocked in cases:
        new = builder.around(spec, alone, blocked, wait_ok, 2)  # 2: the detour by c2 too
        assert new is not None
        for ch in (ch for leg in new.legs for ch in leg.charges):  # every start is one the rule allows
            assert start_times(np.array(ch.A), np.array(ch.E - ch.S), blocked.get(ch.charger, []), wait_ok) == ch.S
        dp = WindowedDP(ctx, spec.cap, spec.bmin, 2, True, 2)
        order = [x.node for x in spec.stops if x.kind == "delivery"]
        hours, _ = dp.plan(spec.stops[0].node, order, None, spec.b0, 200.0, PortWindows(blocked, wait_ok))
        assert hours == new.finish  # the DP's hours are the model's
        assert new.finish > alone.finish
    waited = builder.around(spec, alone, {c: [(0.5, 1.9, 0.5)]}, True)
    assert waited.visits[0][1] == 1.9  # arrived inside the window: charges when it closes
    assert builder.around(spec, alone, {c: [(0.5, 1.9, 0.5)]}, False, 2).visits[0][0] != c  # else elsewhere


def test_a_heavy_conflict_is_repaired_by_the_dp_alone_and_the_simulator_agrees(monkeypatch):
    from etruck_opt.solvers import solve_instance
    from etruck_opt.solvers.milp import ports
    from tests.solvers.milp.builders import assert_agrees

    def no_milp(*a, **k):
        raise AssertionError("the MILP re-plan was not needed")

    monkeypatch.setattr(ports, "milp_around", no_milp)
    inst = queue_at_one_port(14)
    plan = solve_instance(inst, "milp", time_limit=30)
    assert plan.status == "feasible" and not plan.unplanned and len(plan.routes) == 14
    info = dict(plan.info)
    assert info["port_repairs"] >= 8
    m = assert_agrees(inst, plan)
    used = [s.node for r in plan.routes for s in r.steps if s.kind == "charge"]
    assert "c2" in used  # some go round the queue
    # the model's times (the objective) are near what the replay predicts and the simulator does
    assert plan.objective == pytest.approx(m.total_time_h, rel=0.01)


def test_a_window_records_the_last_arrival_of_the_trucks_that_charge_in_it():
    from types import SimpleNamespace

    from etruck_opt.solvers.core.options import Option
    from etruck_opt.solvers.milp.ports import blocked_intervals
    from etruck_opt.solvers.milp.types import ChargeVisit, Leg, PortVisit, TruckSolution

    ctx = SimpleNamespace(ports=[1])

    def sol(t, A, S, E):  # one charge at charger 0: arrived at A, charging from S to E
        slot = (t, 0, 1)
        ch = ChargeVisit(0, 50.0, None, S - A, A, S, E, slot)
        leg = Leg(0, 1, Option((0,), (1.0, 1.0), (1.0, 1.0)), (ch,))
        return TruckSolution(t, (leg,), (PortVisit(0, S, E, slot),), E)

    # T0 charges 1.0–1.4 on arrival; T1 arrived at 1.05 and waits for it (1.4–1.8)
    sols = {0: sol(0, 1.0, 1.0, 1.4), 1: sol(1, 1.05, 1.4, 1.8)}
    assert blocked_intervals(ctx, sols, 2)[0] == [(1.0, 1.4, 1.0), (1.4, 1.8, 1.05)]
    # T1's wait is explained by T0's window (within a solver's tolerance), a longer one is not
    from etruck_opt.solvers.milp.ports import fits

    around_t0 = blocked_intervals(ctx, {0: sols[0]}, 1)
    assert fits(sols[1], around_t0) and fits(sol(1, 1.05, 1.4 + 1e-9, 1.8), around_t0)
    assert not fits(sol(1, 1.05, 1.45, 1.85), around_t0)
    assert not fits(sol(1, 0.9, 1.4, 1.8), around_t0)  # it arrived first: it may not wait behind T0


def test_the_port_loop_pairs_a_truck_by_the_chargers_of_its_current_options():
    """A re-plan that widens a truck's options (`milp_around`) changes which chargers its slots may
    use; the ordering pairs of a later exact component must see the new ones."""
    import time

    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.ports import PortCoupling, widen
    from etruck_opt.solvers.milp.specs import sequential_spec
    from etruck_opt.solvers.milp.types import Settings

    inst = queue_at_one_port(3)
    ctx = Ctx(inst, Settings(time_limit=10))
    by_index = {t: sequential_spec(ctx, t)[0] for t in range(3)}
    loop = PortCoupling(ctx, Settings(time_limit=10), by_index, {}, {}, None, time.perf_counter() + 10)
    c, c2 = (next(k for k, ch in enumerate(inst.chargers) if ch.node == n) for n in ("c", "c2"))

    def chargers(t):
        return set().union(*loop.slot_chargers(t).values())

    assert c2 not in chargers(0)  # the detour by c2 is dominated: not offered at first
    by_index[0] = widen(ctx, by_index[0], None)  # what a re-plan around the others does
    assert {c, c2} <= chargers(0)
    assert chargers(1) == {c}
