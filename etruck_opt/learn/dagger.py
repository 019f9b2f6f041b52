"""DAgger: the network drives, a re-planning expert labels the states it reaches.

Behaviour cloning sees only the states the expert visits; a network that errs once is in states no
demonstration covers, and errors compound. DAgger (Ross, Gordon and Bagnell, 2011) rolls the current
network out and labels every decision it reaches with the action a re-planner takes there, mapped
onto the network's menu by `ActionSetExpert`: `milp-replan` (each truck's MILP re-solved from the
realised state, aware of the ports others hold) or `dp-replan` (tour and label DP, in
milliseconds). An open-loop plan cannot label such states (its pointers assume its own path); a
re-planner can. With probability `beta` the expert's action is executed instead of
the network's, so early rounds stay near good states. A decision where the expert found no plan (it
fell back to the heuristic), or whose action the menu leaves out, is executed but not labelled.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from ..instance import Instance
from ..policies.dp_replan import DPReplan
from ..policies.milp_replan import MilpReplan
from ..sim.engine import Simulator
from .graph_net import GraphActorCritic
from .imitation import ActionSetExpert, Demonstrations, record_episode
from .numpy_actor import NumpyActor


def replan_expert(name: str, seed: int, time_limit: float = 10.0) -> Any:
    """The re-planning expert `name` ("milp-replan" or "dp-replan") of the scenario with `seed`."""
    if name == "milp-replan":
        return MilpReplan(time_limit=time_limit, seed=int(seed))
    if name == "dp-replan":
        return DPReplan()
    raise ValueError(f"unknown re-planning expert {name!r} (milp-replan, dp-replan)")


def label_on_policy(model: GraphActorCritic, make: Callable[[int], Instance], seeds: Sequence[int],
                    beta: float = 0.0, expert_time_limit: float = 10.0, seed: int = 0,
                    expert: str = "milp-replan") -> Demonstrations:
    """One DAgger round: the greedy network (the expert with probability `beta`) drives scenarios
    `seeds`; every decision with a choice is recorded with the slot of the re-planning `expert`
    (`record_episode`)."""
    actor = NumpyActor(model.eval())
    rng = np.random.default_rng(seed)
    out = Demonstrations()

    def network(g) -> int:
        return int(g.actions[int(actor.logits(g).argmax())])

    for s in seeds:
        labeller = ActionSetExpert(replan_expert(expert, s, expert_time_limit), model.cfg.need_charges)
        record_episode(Simulator(make(s)), labeller, s, out=out, driver=network, beta=beta, rng=rng,
                       net=model.cfg)
    model.train()
    return out
