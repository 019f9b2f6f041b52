"""Learning GraphPPO from the planner: expert demonstrations and behaviour cloning.

The expert is a MILP plan executed inside GraphPPO's menu (`ActionSetFollower`; `ActionSetExpert`
maps any expert policy the same way): the plan's PlanFollower decides, and what it asks outside the
menu is mapped into it — a continuous charge becomes the shortest offered charge (listed duration,
or charge-to-need candidate of `charge_menu` when the network's menu has them) that charges at least
as much (or fills the battery), a drive to a node the detour screening does not offer becomes the
offered action toward the same goal. Every recorded decision is therefore one the network can take.

`collect_demonstrations` plans training scenarios with `solve_instance`, runs the expert in the
simulator and records, at every decision with more than one feasible action, the `StateGraph`
exactly as `GraphPPOPolicy` builds it and the slot (index among `graph.actions`) the expert took.
`behaviour_clone` fits a `GraphActorCritic` by cross-entropy on the masked logits.

States off the expert's path: with `charge_noise`, an executed charge duration is moved to a
neighbouring listed duration with that probability while the label stays the expert's choice
(noise injection in the spirit of DART). The plan follower stays in step under such perturbations
(a charge step is consumed either way; later charges aim at the planned energy levels), which is
not true of perturbed drives (the follower's pointer would skip a delivery), so only charges are
perturbed. DAgger with an open-loop plan as the expert has the same pointer problem; `dagger` uses
the re-planning expert `milp-replan` instead.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import torch

from ..instance import Instance
from ..plan import Plan, PlanFollower
from ..policies.base import Decision
from ..sim.engine import Simulator
from .charge_menu import need_charges, take
from .graph_net import GraphActorCritic, NetConfig, log_probs
from .graph_obs import GraphBuilder, StateGraph, collate

_TOL_H = 1e-9
# a charge-to-need candidate this much shorter than the plan's charge stands for it: both aim at the
# same α-level, and the candidate's own margin covers the solver's rounding
_NEED_TOL_H = 0.01


@dataclass
class FollowStats:
    """What the action set changed in an expert episode."""

    decisions: int = 0
    charges: int = 0
    rounded_charges: int = 0  # continuous charge commands mapped to a listed duration
    rounding_h: float = 0.0  # commanded hours added by the rounding (before any cap at full)
    off_menu_drives: int = 0  # drives to a node the action set does not offer


class ActionSetExpert:
    """An expert policy (any: a plan's follower, `milp-replan`) whose every action is mapped into
    GraphPPO's menu: an index of the simulator's feasible action list, or a charge-to-need candidate
    (returned as ("charge", hours))."""

    name = "expert-actionset"

    def __init__(self, inner: Any, need_charges: int = 0):
        self.inner = inner
        self.need_charges = need_charges  # charge-to-need candidates on the menu (`charge_menu`)
        self.stats = FollowStats()

    @property
    def deviations(self) -> int:
        """The expert's recovery count (reported as plan_deviations)."""
        return int(getattr(self.inner, "deviations", 0))

    def reset(self, sim: Any, seed: int) -> None:
        """Start an episode: reset the expert and the statistics."""
        self.inner.reset(sim, seed)
        self.stats = FollowStats()

    def act(self, decision: Decision) -> int | tuple[str, float]:
        """The expert's action, mapped into the menu."""
        a = self.inner.act(decision)
        self.stats.decisions += 1
        return self.to_action_set(decision, a)

    def to_action_set(self, decision: Decision, a: Any) -> int:
        """Map a PlanFollower action (an index, ("charge", h) or ("drive", node)) to a feasible index."""
        sim = decision.sim
        acts = decision.actions
        sp = sim.space
        if not isinstance(a, tuple):
            if a >= sp.charge0:
                self.stats.charges += 1
            return int(a)
        kind, arg = a
        if kind == "charge":
            self.stats.charges += 1
            return self._charge(sim, decision.truck, float(arg), acts)
        self.stats.off_menu_drives += 1
        return self._nearest_offered(sim, decision.truck, int(arg), acts)

    def _charge(self, sim: Any, i: int, hours: float, acts: Sequence[int]) -> int | tuple[str, float]:
        """The shortest offered charge (listed duration, or charge-to-need candidate) that charges at
        least `hours`, or fills the battery; the longest if none does."""
        sp = sim.space
        charges = [a for a in acts if a >= sp.charge0]
        if not charges:
            return int(acts[0])
        table = sim.tables[i][sim.port[i]]
        room = table.full_h - table.time_from_empty(sim.energy[i])  # hours until the battery is full
        need = need_charges(sim, i, self.need_charges)
        menu = sorted([(min(sp.durations[a - sp.charge0], room), int(a), _TOL_H) for a in charges]
                      + [(h, ("charge", h), _NEED_TOL_H) for h, _ in need],
                      key=lambda x: x[0])
        for d, a, tol in menu:
            if d >= hours - tol or d >= room - _TOL_H:
                self.stats.rounded_charges += abs(d - hours) > 1e-6
                self.stats.rounding_h += max(0.0, d - hours)
                return a
        return int(charges[-1])

    @staticmethod
    def _nearest_offered(sim: Any, i: int, v: int, acts: Sequence[int]) -> int:
        """The offered navigation action whose target minimises τ(n, target) + τ(target, v)."""
        sp = sim.space
        n = sim.node[i]
        best, best_t = int(acts[0]), math.inf
        for a in acts:
            if a >= sp.charge0:
                continue
            u = sp.target_node(sim, i, a)
            t = sim.tau[n][u] + (sim.tau[u][v] if u != v else 0.0)
            if t < best_t:
                best, best_t = int(a), t
        return best


class ActionSetFollower(ActionSetExpert):
    """A PlanFollower whose every action is on GraphPPO's menu."""

    name = "plan-actionset"

    def __init__(self, plan: Plan, need_charges: int = 0):
        super().__init__(PlanFollower(plan), need_charges)
        self.plan = plan


@dataclass
class Demonstrations:
    """Recorded expert decisions: the graph the network sees and the slot the expert chose."""

    graphs: list[StateGraph] = field(default_factory=list)
    slots: list[int] = field(default_factory=list)
    episodes: int = 0
    stats: FollowStats = field(default_factory=FollowStats)
    plan_s: float = 0.0
    skipped: int = 0  # scenarios without a plan for every truck

    def __len__(self) -> int:
        return len(self.graphs)

    def extend(self, other: "Demonstrations") -> None:
        """Append another set's decisions and statistics."""
        self.graphs += other.graphs
        self.slots += other.slots
        self.episodes += other.episodes
        self.plan_s += other.plan_s
        self.skipped += other.skipped
        for k in FollowStats.__dataclass_fields__:
            setattr(self.stats, k, getattr(self.stats, k) + getattr(other.stats, k))

    def split(self, holdout: float, seed: int = 0) -> tuple["Demonstrations", "Demonstrations"]:
        """(train, held-out) by decision, in random order."""
        idx = np.random.default_rng(seed).permutation(len(self))
        k = int(round(len(self) * (1.0 - holdout)))
        parts = []
        for sel in (idx[:k], idx[k:]):
            parts.append(Demonstrations([self.graphs[j] for j in sel], [self.slots[j] for j in sel]))
        return parts[0], parts[1]


def plan_scenario(inst: Instance, planner: dict | None = None) -> Plan:
    """The MILP plan of one instance (options as `solve_instance` takes them)."""
    from ..solvers import solve_instance

    kw = {"time_limit": 30.0, "mip_gap": 1e-4, "threads": 1, "port_capacity": True}
    kw.update(planner or {})
    return solve_instance(inst, "milp", **kw)


def covers(plan: Plan, inst: Instance) -> bool:
    """Whether the plan has a route for every truck of `inst` (a partial or failed plan is no expert)."""
    return plan.has_routes and all(plan.route(t.id) is not None for t in inst.trucks)


def record_episode(sim: Simulator, expert: Any, seed: int, out: Demonstrations | None = None,
                   charge_noise: float = 0.0, driver: Callable[[StateGraph], int] | None = None,
                   beta: float = 0.0, rng: np.random.Generator | None = None,
                   net: NetConfig | None = None) -> tuple[Demonstrations, Any]:
    """Run one episode and record (graph, expert slot) at every decision with a choice.

    Without `driver` the expert acts; with `charge_noise` > 0 a charge is executed one listed
    duration shorter or longer with that probability (the label stays the expert's). With `driver`
    (DAgger: the network, a function of the state graph) the driver acts, or the expert with
    probability `beta`; the expert is asked only where there is a choice, and a decision where it
    fell back (its `deviations` grew) is executed but not labelled. The graphs are those a network
    of config `net` reads (default: the paper's features with the expert's `need_charges` menu); its
    menu must be the expert's."""
    out = out if out is not None else Demonstrations()
    k = getattr(expert, "need_charges", 0)
    net = net if net is not None else NetConfig(need_charges=k)
    if net.need_charges != k:
        raise ValueError(f"the network's menu has {net.need_charges} charge-to-need candidates, the expert's {k}")
    sim.reset(seed)
    expert.reset(sim, seed)
    rng = rng if rng is not None else np.random.default_rng(seed)
    builder = GraphBuilder.for_net(sim, net)
    sp = sim.space
    c0 = sp.charge0
    while not sim.done:
        label = True
        if driver is None:
            d = Decision(sim)
            a = expert.act(d)
            g = builder.build() if len(d.actions) > 1 or isinstance(a, tuple) else None
        else:
            g = builder.build()
            if len(g.actions) < 2:
                take(sim, int(g.actions[0]), g.need_h)
                continue
            d = Decision(sim)
            fell_back = expert.deviations
            a = expert.act(d)
            label = expert.deviations == fell_back
        if isinstance(a, tuple) and a[0] == "charge" and g is not None and a[1] in g.need_h:
            a = sp.n + g.need_h.index(a[1])
        elif a not in d.actions:
            raise ValueError(f"the expert chose {a!r}, not one of the feasible actions {d.actions}")
        slot = np.flatnonzero(g.actions == a) if g is not None and len(g.actions) > 1 else ()
        if label and len(slot):  # (an expert's action the menu leaves out, a repeated station, is not a label)
            out.graphs.append(g)
            out.slots.append(int(slot[0]))
        if driver is not None:
            a = a if rng.random() < beta else driver(g)
        elif charge_noise > 0 and c0 <= a < sp.n and rng.random() < charge_noise:
            alt = [b for b in (a - 1, a + 1) if b in d.actions]
            a = alt[int(rng.integers(len(alt)))] if alt else a
        take(sim, a, g.need_h if g is not None else ())
    out.episodes += 1
    stats = getattr(expert, "stats", None)
    if isinstance(stats, FollowStats):
        for k in FollowStats.__dataclass_fields__:
            setattr(out.stats, k, getattr(out.stats, k) + getattr(stats, k))
    return out, sim.metrics()


def collect_demonstrations(make: Callable[[int], Instance], seeds: Sequence[int], planner: dict | None = None,
                           deterministic: bool | None = None, plans: dict[int, Plan] | None = None,
                           charge_noise: float = 0.0, net: NetConfig | None = None) -> Demonstrations:
    """Plan every scenario of `seeds` (instance make(seed)) and record the expert's decisions, as the
    graphs a network of config `net` reads (its `need_charges`: the candidates on the expert's menu).

    `plans` caches the plans by seed (filled here), so that noisy passes re-use them."""
    data = Demonstrations()
    for s in seeds:
        inst = make(s)
        t0 = time.perf_counter()
        plan = plans.get(s) if plans is not None else None
        if plan is None:
            plan = plan_scenario(inst, planner)
            if plans is not None:
                plans[s] = plan
        data.plan_s += time.perf_counter() - t0
        if not covers(plan, inst):
            data.skipped += 1
            continue
        expert = ActionSetFollower(plan, net.need_charges if net is not None else 0)
        record_episode(Simulator(inst, deterministic=deterministic), expert, s, out=data, charge_noise=charge_noise,
                       net=net)
    return data


def imitation_loss(model: GraphActorCritic, graphs: Sequence[StateGraph], slots: Sequence[int]) -> torch.Tensor:
    """Mean cross-entropy of the expert slots under the masked softmax."""
    batch = collate(list(graphs))
    logits, _ = model(batch, value=False)
    lp = log_probs(logits)
    return -lp.gather(1, torch.as_tensor(slots, dtype=torch.int64).unsqueeze(1)).mean()


@torch.no_grad()
def score(model: GraphActorCritic, data: Demonstrations, batch: int = 512) -> tuple[float, float]:
    """(mean imitation loss, fraction of decisions where the greedy network picks the expert's slot)
    over a whole data set, in evaluation mode."""
    if not len(data):
        return math.nan, math.nan
    was = model.training
    model.eval()
    tot, hit = 0.0, 0
    for lo in range(0, len(data), batch):
        logits, _ = model(collate(data.graphs[lo:lo + batch]), value=False)
        slots = torch.as_tensor(data.slots[lo:lo + batch], dtype=torch.int64)
        tot += float(-log_probs(logits).gather(1, slots.unsqueeze(1)).sum())
        hit += int((logits.argmax(1) == slots).sum())
    model.train(was)
    return tot / len(data), hit / len(data)


@dataclass(frozen=True)
class BCConfig:
    """Behaviour-cloning optimiser settings."""

    epochs: int = 10
    minibatch: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.0
    max_grad_norm: float = 1.0
    seed: int = 0


@dataclass
class BCHistory:
    """Per-epoch training loss, held-out loss and held-out agreement."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    val_agreement: list[float] = field(default_factory=list)
    wall_s: float = 0.0


def behaviour_clone(model: GraphActorCritic, data: Demonstrations, cfg: BCConfig = BCConfig(),
                    val: Demonstrations | None = None, opt: torch.optim.Optimizer | None = None,
                    log: Callable[[str], None] | None = None) -> BCHistory:
    """Fit the actor of `model` to the expert slots (cross-entropy on the masked logits)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    opt = opt or torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    hist = BCHistory()
    model.train()
    n = len(data)
    for ep in range(cfg.epochs):
        perm = rng.permutation(n)
        tot, cnt = 0.0, 0
        for lo in range(0, n, cfg.minibatch):
            mb = perm[lo:lo + cfg.minibatch]
            loss = imitation_loss(model, [data.graphs[j] for j in mb], [data.slots[j] for j in mb])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
            opt.step()
            tot += float(loss.detach()) * len(mb)
            cnt += len(mb)
        hist.train_loss.append(tot / max(cnt, 1))
        if val is not None and len(val):
            loss, agree = score(model, val)
            hist.val_loss.append(loss)
            hist.val_agreement.append(agree)
        if log is not None:
            extra = f" val loss {hist.val_loss[-1]:.4f} agree {hist.val_agreement[-1]:.3f}" if hist.val_loss else ""
            log(f"epoch {ep + 1}/{cfg.epochs}: loss {hist.train_loss[-1]:.4f}{extra}")
    hist.wall_s = time.perf_counter() - t0
    return hist


def new_model(seed: int = 0, net: NetConfig | None = None) -> GraphActorCritic:
    """A freshly initialised GraphActorCritic (seeded)."""
    torch.manual_seed(seed)
    return GraphActorCritic(net or NetConfig())
