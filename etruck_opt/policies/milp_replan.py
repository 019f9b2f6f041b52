"""Closed-loop re-planning (policy ``milp-replan``).

At every decision of a truck its own model (sequential or flexible, `solvers.milp.specs`) is
solved again from the realised state: its node, energy, the clock, its remaining deliveries and,
when it holds a port at a charger and may charge, the option to charge right there first. What is
known about the stations at that moment enters as the earliest time a port frees for a newcomer:
ports held by charging trucks free at the end of their charge (known), ports held by deciding
trucks now, and every truck already queued takes the next free port for its planned charge (its
own last plan, else a default estimate). A station that is full until F counts as blocked on
[now, F): the truck may go there and wait (the wait is in the model), or go elsewhere. The first
step of the new plan is taken: charge (to the planned level) or drive to the next node. If the
model has no solution (the realised state left no safe plan), the paper's heuristic acts instead
and it counts as a deviation.
"""
from __future__ import annotations

from typing import Any

from ..sim.actions import drive_action
from ..sim.engine import CHARGING, DONE, WAITING
from ..solvers.milp.actions import make_safe, plan_actions
from ..solvers.milp.arc_model import Model
from ..solvers.milp.context import Ctx
from ..solvers.milp.specs import flexible_spec, sequential_spec
from ..solvers.milp.types import Settings
from .heuristic import FleetHeuristic
from .spec import option_number, parse_options

DEFAULT_CHARGE_ESTIMATE_H = 1.0


class MilpReplan:
    """Closed-loop policy: at each decision, re-solve the truck's MILP from its realised state."""

    name = "milp-replan"

    def __init__(self, *, time_limit: float = 10.0, mip_gap: float = 1e-4, threads: int = 1, seed: int = 0,
                 max_chargers_per_leg: int = 2, verbose: bool = False, mode: str | None = None):
        self.settings = Settings(K=max_chargers_per_leg, port_capacity=False, time_limit=time_limit,
                                 mip_gap=mip_gap, threads=threads, seed=seed, verbose=verbose)
        self.mode = mode
        self.deviations = 0
        self.solves = 0
        self._ctx: Ctx | None = None
        self._inst = None
        self._fallback = FleetHeuristic()
        self._planned_charge: dict[int, float] = {}
        self._reservations: dict[int, list] = {}

    def reset(self, sim: Any, seed: int) -> None:
        """Start an episode (the model context is rebuilt only for a new instance)."""
        if self._inst is not sim.instance:
            self._inst = sim.instance
            self._ctx = Ctx(sim.instance, self.settings)
        self.deviations = 0
        self.solves = 0
        self._planned_charge = {}
        self._reservations = {}

    @property
    def last_stats(self) -> dict:
        """Re-solves of this episode (a fall-back to the fleet heuristic counts as a plan deviation)."""
        return {"replan_solves": self.solves}

    # ------------------------------------------------------------------ station knowledge
    def _port_free_times(self, sim: Any, me: int) -> dict[int, float]:
        """Charger → earliest time a port frees for a truck arriving now (only full stations)."""
        out: dict[int, float] = {}
        for k, ports in enumerate(sim.ports):
            holders = [j for j in range(sim.n_trucks) if j != me and sim.port[j] == k]
            q = [j for j in sim.queue[k] if j != me]
            if len(holders) < ports and not q:
                continue
            rel = sorted(sim.act_end[j] if sim.status[j] == CHARGING else sim.t for j in holders)
            rel += [sim.t] * (ports - len(rel))
            rel = sorted(rel)
            for j in q:  # queued trucks take the next free port, for their planned charge
                r0 = rel.pop(0)
                rel.append(max(r0, sim.t) + self._planned_charge.get(j, DEFAULT_CHARGE_ESTIMATE_H))
                rel.sort()
            free = max(sim.t, rel[0])
            if free > sim.t + 1e-9:
                out[k] = free
        return out

    def _blocked(self, sim: Any, me: int) -> dict[int, list]:
        """Charger → (open, close, open) intervals with no free port: now until a port frees
        (occupancy, queues), and where the other trucks' latest plans hold every port (their
        charging reservations); the truck may wait behind one when it arrives after it opens."""
        t = sim.t
        free = self._port_free_times(sim, me)
        ivs: dict[int, list] = {}
        for j, res in self._reservations.items():
            if j == me or sim.status[j] >= DONE:
                continue
            here = sim.port[j] if sim.port[j] >= 0 else (sim.charger_at[sim.node[j]]
                                                         if sim.status[j] == WAITING else -1)
            for c, S, E in res:
                if E <= t + 1e-9:
                    continue
                if c == here and S <= t + 1e-9 + (sim.act_end[j] - t if sim.status[j] == CHARGING else 0.0):
                    continue  # already counted as occupancy
                ivs.setdefault(c, []).append((max(S, t), E))
        out: dict[int, list] = {}
        for c, lst in ivs.items():
            P = sim.ports[c]
            busy = sum(1 for j in range(sim.n_trucks) if j != me and sim.port[j] == c)
            ev = sorted([(S, 1) for S, _ in lst] + [(E, -1) for _, E in lst], key=lambda r: (r[0], r[1]))
            cnt, start, blocks = 0, None, []
            for tm, d in ev:
                cnt += d
                if cnt >= max(1, P - (busy if tm <= t + 1e-9 else 0)) and start is None:
                    start = tm
                elif cnt < P and start is not None:
                    if tm > start + 1e-9:
                        blocks.append((start, tm, start))  # may wait behind it when arriving after it opens
                    start = None
            if blocks:
                out[c] = blocks
        for c, f in free.items():
            out.setdefault(c, []).append((t - 1.0, f, t - 1.0))
        return out

    # ------------------------------------------------------------------ act
    def act(self, decision: Any) -> Any:
        """The first step of a fresh plan from the realised state (the fleet heuristic if none)."""
        sim, i = decision.sim, decision.truck
        if self._inst is not sim.instance:
            self.reset(sim, 0)
        ctx = self._ctx
        n = sim.node[i]
        b = sim.energy[i]
        t = sim.t
        k_here = sim.port[i]
        can_charge = (k_here >= 0 and sim.charger_node[k_here] == n and not sim.just_charged[i]
                      and b < sim.cap[i] - 1e-9)
        order = self.mode or ("flexible" if sim.flexible[i] else "sequential")
        build = flexible_spec if order == "flexible" else sequential_spec
        spec, _ = build(ctx, i, node=n, b0=b, t0=t, remaining=list(sim.remaining[i]),
                        start_charger=k_here if can_charge else -1)
        if spec is None or spec.empty:
            return self._fall_back(decision)
        blocked = self._blocked(sim, i)
        if blocked:
            spec.blocked = blocked
            spec.wait_ok = True
        spec.horizon = max(spec.horizon, t + 1.0)
        model = Model(ctx, [spec], [], self.settings)
        r = model.solve(self.settings.time_limit)
        self.solves += 1
        if not r.has_solution:
            return self._fall_back(decision)
        sol = model.extract()[0]
        # what this truck now intends: its future charging visits (model times)
        self._reservations[i] = [(c, S, E) for c, S, E, _ in sol.visits if E > S + 1e-9]
        acts = plan_actions(ctx, spec, sol)
        if make_safe(ctx, spec, acts, False):
            return self._fall_back(decision)
        # remember the next planned charge (other trucks' queue estimates)
        for a in acts:
            if a[0] == "charge":
                table = ctx.curves[a[1]].table(spec.cap)
                self._planned_charge[i] = max(0.0, table.time_to(b, a[2]))
                break
        first = acts[0] if acts else None
        if first is None:
            return self._fall_back(decision)
        if first[0] == "charge" and can_charge:
            table = sim.tables[i][k_here]
            hours = table.time_to(b, first[2])
            if hours > 1e-9:
                for h_idx, h in enumerate(sim.space.durations):
                    a = sim.space.charge0 + h_idx
                    if abs(h - hours) <= 1e-12 and a in decision.actions:
                        return a
                return ("charge", hours)
            first = next((a for a in acts if a[0] == "drive"), None)
            if first is None:
                return self._fall_back(decision)
        if first[0] != "drive":
            first = next((a for a in acts if a[0] == "drive"), None)
        v = first[1]
        if v == n or not sim.alpha * sim.en[n][v] < b - sim.bmin[i]:
            return self._fall_back(decision)
        return drive_action(sim, i, v, decision.actions)

    def _fall_back(self, decision: Any) -> Any:
        self.deviations += 1
        return self._fallback.act(decision)


def replan_policy(instance: Any = None, arg: str | None = None, seed: int = 0) -> MilpReplan:
    """The `milp-replan` policy from its spec options (time_limit, mip_gap, threads, seed, k, mode)."""
    opts = parse_options(arg)
    per_leg = option_number(opts, "max_chargers_per_leg", 2, integer=True, low=0, high=2)
    return MilpReplan(time_limit=option_number(opts, "time_limit", 10.0, low=0, strict_low=True),
                      mip_gap=option_number(opts, "mip_gap", 1e-4, low=0),
                      threads=option_number(opts, "threads", 1, integer=True, low=1),
                      seed=option_number(opts, "seed", seed, integer=True, low=0, high=2 ** 63 - 1),
                      max_chargers_per_leg=option_number(opts, "k", per_leg, integer=True, low=0, high=2),
                      mode=opts.get("mode"))


__all__ = ["MilpReplan", "replan_policy"]
