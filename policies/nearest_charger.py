"""Example user policy: `--policy policies/nearest_charger.py:NearestCharger`, or with a parameter,
`--policy policies/nearest_charger.py:NearestCharger:charge_h=2`.

Any class with `reset(sim, seed)` and `act(decision) -> int` is a policy; `k=v` after the class
name become keyword arguments of its constructor. This one drives to its next delivery (or its
end) whenever that is feasible, charges for the offered duration closest to `charge_h` hours when
it can, and otherwise drives to the feasible charger with the shortest travel time.
"""
from etruck_opt.sim.actions import CHARGE, NAV_CHARGER, NAV_DELIVERY, NAV_END


class NearestCharger:
    name = "nearest-charger"

    def __init__(self, charge_h: float = 4.0):
        if not charge_h > 0:
            raise ValueError(f"charge_h must be > 0, got {charge_h!r}")
        self.charge_h = float(charge_h)

    def reset(self, sim, seed):
        pass

    def act(self, decision):
        sim, i, acts = decision.sim, decision.truck, decision.actions
        sp = sim.space  # action ids: see etruck_opt/sim/actions.py
        for a in acts:
            if sp.kind(a) in (NAV_DELIVERY, NAV_END):
                return a
        charges = [a for a in acts if sp.kind(a) == CHARGE]
        if charges:  # the duration of a charge action is read from the action space, not assumed
            return min(charges, key=lambda a: (abs(sp.durations[a - sp.charge0] - self.charge_h),
                                               -sp.durations[a - sp.charge0]))
        chargers = [a for a in acts if sp.kind(a) == NAV_CHARGER]
        if chargers:
            return min(chargers, key=lambda a: sim.tau[sim.node[i]][sim.charger_node[a]])
        return acts[0]
