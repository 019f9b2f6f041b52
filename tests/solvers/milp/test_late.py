"""Trucks late in the fleet's replay: re-planned around the ports as the others hold them, delaying nobody."""
from etruck_opt.solvers.core.deadline import Deadline
from etruck_opt.solvers.milp.actions import fleet_replay, make_safe, plan_actions
from etruck_opt.solvers.milp.context import Ctx
from etruck_opt.solvers.milp.incumbent import Incumbents
from etruck_opt.solvers.milp.late import replan_late, replay_in_time
from etruck_opt.solvers.milp.specs import sequential_spec
from etruck_opt.solvers.milp.types import Settings
from tests.solvers.milp.builders import queue_at_one_port


def test_late_trucks_are_replanned_around_the_replayed_ports_and_delay_nobody():
    """Eight trucks planned alone all charge at the one-port c; with a 4 h limit the queue makes
    trucks 3–7 late. Around the replayed holds of trucks 0–2, trucks 3 and 4 fit through c2 (truck 4
    waiting behind 3, who arrived first), and the others still do not."""
    inst = queue_at_one_port(8, max_h=4.0)
    ctx = Ctx(inst, Settings(time_limit=10))
    specs = [sequential_spec(ctx, i)[0] for i in range(8)]
    dp = Incumbents(ctx, None)
    sols = {s.index: dp.of(s, Deadline(5.0)).sol for s in specs}
    acts_by = {}
    for s in specs:
        acts = plan_actions(ctx, s, sols[s.index])
        assert not make_safe(ctx, s, acts, False)
        acts_by[s.index] = acts
    assert {ctx.inst.chargers[c].node for s in sols.values() for c, *_ in s.visits} == {"c"}
    steps, late = replay_in_time(ctx, specs, acts_by, Deadline(10.0))
    assert sorted(late) == [3, 4, 5, 6, 7]
    before = {i: st[-1].time_h for i, st in steps.items()}
    steps = replan_late(ctx, specs, late, acts_by, steps, sols, dp, False, Deadline(10.0))
    assert sorted(late) == [5, 6, 7]
    assert all("finds no plan around the other trucks' port use" in late[i] for i in late)
    assert sorted(steps) == [0, 1, 2, 3, 4]
    assert all(steps[i][-1].time_h == before[i] for i in before)  # nobody kept before is delayed
    assert all(st[-1].time_h <= 4.0 + 1e-9 for st in steps.values())
    assert [s.node for i in (3, 4) for s in steps[i] if s.kind == "charge"] == ["c2", "c2"]
    assert [s.wait_h > 0 for s in steps[4] if s.kind == "charge"] == [True]  # behind truck 3 at c2
    kept = [s for s in specs if s.index not in late]
    again = fleet_replay(ctx, kept, acts_by)  # the steps returned are the replay of what is kept
    assert {i: [(x.kind, x.node, x.time_h) for x in st] for i, st in again.items()} == \
        {i: [(x.kind, x.node, x.time_h) for x in st] for i, st in steps.items()}
