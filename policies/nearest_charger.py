"""Example user policy, loadable with `--policy policies/nearest_charger.py:NearestCharger`.

Any class with `reset(sim, seed)` and `act(decision) -> int` is a policy. This one drives to its
next delivery whenever that is feasible, charges 4 h (or the longest offered) when it can, and
otherwise drives to the feasible charger with the shortest travel time.
"""
from etruck_opt.sim.actions import CHARGE, NAV_CHARGER, NAV_DELIVERY, NAV_END


class NearestCharger:
    name = "nearest-charger"

    def reset(self, sim, seed):
        pass

    def act(self, decision):
        sim, i, acts = decision.sim, decision.truck, decision.actions
        sp = sim.space
        for a in acts:
            if sp.kind(a) in (NAV_DELIVERY, NAV_END):
                return a
        charges = [a for a in acts if sp.kind(a) == CHARGE]
        if charges:
            return charges[min(3, len(charges) - 1)]
        chargers = [a for a in acts if sp.kind(a) == NAV_CHARGER]
        if chargers:
            return min(chargers, key=lambda a: sim.tau[sim.node[i]][sim.charger_node[a]])
        return acts[0]
