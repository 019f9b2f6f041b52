"""DAgger: the network drives, a re-planning expert labels the states it reaches.

Behaviour cloning sees only the states the expert visits; a network that errs once is in states no
demonstration covers, and errors compound. DAgger (Ross, Gordon and Bagnell, 2011) rolls the current
network out and labels every decision it reaches with the action `milp-replan` takes there (each
truck's MILP re-solved from the realised state, aware of the ports others hold), mapped onto the
network's menu by `ActionSetExpert`. An open-loop plan cannot label such states (its pointers assume
its own path); a re-planner can. With probability `beta` the expert's action is executed instead of
the network's, so early rounds stay near good states. A decision where the expert found no plan (it
fell back to the heuristic), or whose action the menu leaves out, is executed but not labelled.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..instance import Instance
from ..policies.base import Decision
from ..policies.milp_replan import MilpReplan
from ..sim.engine import Simulator
from .charge_menu import take
from .graph_net import GraphActorCritic
from .graph_obs import GraphBuilder
from .imitation import ActionSetExpert, Demonstrations
from .numpy_actor import NumpyActor


def label_on_policy(model: GraphActorCritic, make: Callable[[int], Instance], seeds: Sequence[int],
                    beta: float = 0.0, expert_time_limit: float = 10.0, seed: int = 0) -> Demonstrations:
    """One DAgger round: the greedy network (the expert with probability `beta`) drives scenarios
    `seeds`; every decision with a choice is recorded with the expert's slot."""
    actor = NumpyActor(model.eval())
    need = model.cfg.need_charges
    rng = np.random.default_rng(seed)
    out = Demonstrations()
    for s in seeds:
        sim = Simulator(make(s))
        sim.reset(s)
        expert = ActionSetExpert(MilpReplan(time_limit=expert_time_limit, seed=int(s)), need)
        expert.reset(sim, s)
        builder = GraphBuilder(sim, need)
        while not sim.done:
            g = builder.build()
            a = int(g.actions[0])
            if len(g.actions) > 1:
                d = Decision(sim)
                fell_back = expert.deviations
                e = expert.act(d)
                if isinstance(e, tuple):  # a charge-to-need candidate
                    e = sim.space.n + g.need_h.index(e[1])
                slot = np.flatnonzero(g.actions == e)
                if expert.deviations == fell_back and len(slot):
                    out.graphs.append(g)
                    out.slots.append(int(slot[0]))
                a = e if rng.random() < beta else int(g.actions[int(actor.logits(g).argmax())])
            take(sim, a, g.need_h)
        out.episodes += 1
        for k in out.stats.__dataclass_fields__:
            setattr(out.stats, k, getattr(out.stats, k) + getattr(expert.stats, k))
    model.train()
    return out
