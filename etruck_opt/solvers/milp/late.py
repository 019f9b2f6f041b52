"""Trucks late in the fleet's nominal replay: left out, offered back, re-planned around the others.

When the port loop ends with stations still over capacity, the replay's FCFS queues push some
trucks past their limits. Leaving a truck out never delays another, so the late ones are left
out; then each is offered back with its own plan, and else re-planned by the label DP around the
ports as the kept trucks hold them in the replay (charging in free time, or waiting only behind
trucks that arrived before it), so that it delays nobody. A truck is kept only when the whole
replay stays in time.
"""
from __future__ import annotations

from ..core.deadline import Deadline
from .actions import fleet_replay, late_in, route_actions
from .context import Ctx
from .incumbent import Incumbents
from .ports import dp_around, full_windows, replay_holds
from .types import TruckSolution, TruckSpec


def replay_in_time(ctx: Ctx, planned: list[TruckSpec], acts_by: dict[int, list],
                   budget: Deadline) -> tuple[dict, dict[int, str]]:
    """The nominal replay of the planned trucks, without those whose replayed finish (queues
    included) passes their max_duration_h or the horizon: (steps per truck, late truck → reason).

    Dropping every late truck of a pass at once leaves out more than needed (one left out may make
    another in time), so the left-out trucks are then offered back one by one, least late first,
    and each stays when the whole replay stays in time; this stops at the deadline."""
    late: dict[int, tuple[float, str]] = {}
    while True:
        kept = [s for s in planned if s.index not in late]
        steps = fleet_replay(ctx, kept, acts_by)
        new = late_in(ctx, steps, kept)
        if not new:
            break
        late.update(new)
    for i in sorted(late, key=lambda j: late[j][0]):
        if budget.left() <= 0:
            break
        trial = [s for s in planned if s.index not in late or s.index == i]
        trial_steps = fleet_replay(ctx, trial, acts_by)
        if not late_in(ctx, trial_steps, trial):
            del late[i]
            steps = trial_steps
    return steps, {i: why for i, (_, why) in late.items()}


def replan_late(ctx: Ctx, planned: list[TruckSpec], late: dict[int, str], acts_by: dict[int, list],
                steps: dict, sols: dict[int, TruckSolution], dp: Incumbents, discrete: bool,
                budget: Deadline) -> dict:
    """Re-plan the `late` trucks one at a time, in the order given, around the replayed port holds
    of the trucks kept, by the label DP; a new plan is kept when the replay with it stays in time.
    Updates `late` (a truck tried in vain gets why in its reason), `acts_by` and `sols` in place
    and returns the kept trucks' steps."""
    kept = [s for s in planned if s.index not in late]
    by_index = {s.index: s for s in planned}
    for i in list(late):
        if budget.left() <= 0:
            break
        spec = by_index[i]
        blocked = full_windows(ctx, replay_holds(ctx, {s.index: steps[s.index] for s in kept}))
        new = dp_around(dp, spec, sols[i], blocked) if blocked else None
        acts, why = route_actions(ctx, spec, new, discrete) if new is not None else ([], "none")
        if why:
            late[i] += "; the label DP finds no plan around the other trucks' port use either"
            continue
        trial = kept + [spec]
        trial_steps = fleet_replay(ctx, trial, {**acts_by, i: acts})
        if late_in(ctx, trial_steps, trial):
            late[i] += "; re-planned around the other trucks' port use, the replay is still late"
            continue
        kept.append(spec)
        acts_by[i], sols[i], steps = acts, new, trial_steps
        del late[i]
    return steps
