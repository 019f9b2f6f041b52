"""Learned policies behind the Policy protocol: `graphppo[:ARG]`, `maskppo[:ARG]`, `ppo[:ARG]`.

ARG is a comma-separated list of a checkpoint PATH and/or a mode, `greedy` (default) or `sample`
(draw from the policy, seeded per episode): `graphppo`, `graphppo:sample`,
`graphppo:models/x.pt,sample`. Without a path the shipped checkpoint (models/*.pt, or
$ETRUCK_MODELS) whose card matches the instance is used — same network, order mode and size first,
then a general (multi-setting) one — and the choice is printed on stderr.

PPO without masking may pick an infeasible action; the simulator would strand the truck, which the
runner does not allow, so the policy takes its most probable feasible action instead and counts
the override in `deviations` (reported as plan_deviations).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from ..errors import InstanceError
from ..policies.base import Decision
from ..policies.registry import POLICIES
from .charge_menu import command

# torch, numpy and the networks are imported where they are used, so that importing this module
# costs nothing until a policy is built.

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"


def models_dir() -> Path:
    """Where the shipped checkpoints are: $ETRUCK_MODELS, else models/ of the repository."""
    return Path(os.environ.get("ETRUCK_MODELS", MODELS_DIR))


def parse_arg(arg: str | None) -> tuple[str | None, bool]:
    """'PATH', 'sample', 'PATH,greedy' → (path or None, greedy)."""
    path, greedy = None, True
    for tok in (arg or "").split(","):
        tok = tok.strip()
        if not tok:
            continue
        if tok in ("greedy", "deterministic"):
            greedy = True
        elif tok in ("sample", "sampling", "stochastic"):
            greedy = False
        else:
            path = tok
    return path, greedy


def instance_key(inst: Any) -> dict | None:
    """What a card is matched on: network name, order mode, fleet size, stops per truck."""
    if inst is None:
        return None
    from ..scenarios import network_name

    return {"network": network_name(inst.network_path), "mode": inst.trucks[0].order if inst.trucks else "sequential",
            "trucks": len(inst.trucks), "stops": inst.max_stops}


def learned_methods() -> tuple[str, ...]:
    """The registered policy names whose factory is in this module: the learned methods, whose name alone
    may load a shipped checkpoint (read from the registry, so that the names live in one place)."""
    def here(factory: Any) -> bool:
        where = factory.partition(":")[0] if isinstance(factory, str) else getattr(factory, "__module__", "")
        return where == __name__

    return tuple(name for name, factory in POLICIES.items() if here(factory))


LEG_STATIONS = 2  # the most stations a planner's leg between two stops uses


def shipped_checkpoints(method: str) -> list[tuple[Path, dict]]:
    """Every shipped checkpoint of `method` (its card names the method), with its card: what
    `method` without a path may load."""
    out = []
    for p in sorted(models_dir().glob("*.pt")):
        try:
            card = json.loads(p.with_suffix(".json").read_text())
        except (OSError, json.JSONDecodeError):
            card = None
        if isinstance(card, dict) and card.get("method") == method:
            out.append((p, card))
    return out


def choose_checkpoint(method: str, inst: Any, compatible=None) -> tuple[Path, str]:
    """The shipped checkpoint of `method` that fits `inst` best, and why it was chosen. A card fits
    a size it was trained on, or one listed in its `validated_settings` (measured by
    benchmarks/policy_quality.py against the targets, see docs/benchmarks.md)."""
    cands = [(p, card) for p, card in shipped_checkpoints(method) if compatible is None or compatible(card)]
    if not cands:
        raise InstanceError("--policy", method,
                            f"no shipped {method} checkpoint in {models_dir()} fits; "
                            f"train one with `etruck train --method {method}` or give {method}:PATH")
    key = instance_key(inst)

    def trained(card: dict) -> bool:
        return any(t == key["trucks"] and s == key["stops"] for t, s in zip(card.get("trucks", []),
                                                                           card.get("stops", [])))

    def rank(pc: tuple[Path, dict]) -> tuple:
        card = pc[1]
        if key is None:
            return (card.get("general", False), card.get("steps", 0))
        net = card.get("network") == key["network"]
        mode = key["mode"] in card.get("mode", [])
        size = trained(card) or f"{key['trucks']}T{key['stops']}S" in card.get("validated_settings", [])
        general = bool(card.get("general", False))
        exact = net and mode and size
        return (exact and not general, exact, net and mode and general, mode and general, mode and size,
                mode, net, general, card.get("steps", 0))

    best = max(cands, key=rank)
    card = best[1]
    if key is None:
        why = "no instance given"
    else:
        r = rank(best)
        why = ("card matches network, mode and size" if r[1] and trained(card)
               else "card validated on this network, mode and size" if r[1]
               else "general checkpoint for this network and mode" if r[2]
               else "general checkpoint for this mode" if r[3] else "closest card")
    return best[0], f"{why}: {card.get('setting')} on {card.get('network')}"


def _one_thread(torch: Any) -> None:
    """Inference works on tiny tensors, one decision at a time: intra-op threads only add
    synchronisation."""
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


# ------------------------------------------------------------------------------------ GraphPPO

class GraphPPOPolicy:
    """The GraphPPO actor: greedy (argmax) or sampling over the feasible actions only; its logits
    come from a numpy copy of the model's actor weights, taken when the policy is built.

    A checkpoint with the charge-to-need menu has one safety net: a truck lost between stations
    (`_cycling`: more stations since its last delivery than a planner's leg uses, or two and only
    drives to stations offered; the network, off its training states, can cycle until the time
    limit or until no action is left) takes its decisions from a re-planner until its next
    delivery (`_escape`: `dp-replan` for a flexible truck, `milp-replan` otherwise). Each such
    decision counts as a plan deviation of the episode.

    One guard for every checkpoint: a charge after which the truck could not drive anywhere (it
    must leave a charger once charged, so the truck would fail there) is never chosen while another
    action remains (`_logits`, with `sim.actions.strands`). The logits of the other actions are
    untouched, so the guard changes a decision only where the network's choice would have failed
    its truck."""

    name = "graphppo"

    def __init__(self, model: Any, greedy: bool = True, seed: int = 0, path: str | None = None):
        import torch

        from .numpy_actor import NumpyActor

        self._torch = torch
        _one_thread(torch)
        self.model = model.eval()
        self.actor = NumpyActor(self.model)  # the same logits, without torch's cost per operation
        self.greedy = greedy
        self.seed = seed
        self.path = path
        self._sim = None
        self._inst = None
        self.builder = None
        self.gen = torch.Generator().manual_seed(seed)
        self.deviations = 0  # decisions handed to the re-planner (the safety net above)
        self._replan: Any = None
        self._dp: Any = None
        self._episode_seed = 0

    def reset(self, sim: Any, seed: int) -> None:
        self._bind(sim)
        self.gen = self._torch.Generator().manual_seed((self.seed * 1_000_003 + int(seed)) & (2**63 - 1))
        self.deviations = 0
        self._replan = None
        self._dp = None
        self._episode_seed = int(seed)

    def _cycling(self, sim: Any, i: int) -> bool:
        """Whether truck i is lost between stations: it has reached more stations since its last
        delivery than any plan uses on a leg (two), or at least two and still has no way to a stop
        (only drives to stations are offered). Every decision of a lost truck, the charge amounts
        too, is the re-planner's until the truck reaches its next delivery."""
        n = len(sim.stations_since_stop[i])
        return n > LEG_STATIONS or (n >= LEG_STATIONS and all(a < sim.space.n_chargers for a in sim.feasible))

    def _escape(self, decision: Decision) -> Any:
        """A lost truck's decision: by `dp-replan` for a flexible truck (its first step, unless the DP
        finds no plan), else by `milp-replan`, whose port-aware re-solve is quick with a few listed
        stops but slow with many free ones (10 s a decision, often without a solution, at 20)."""
        self.deviations += 1
        sim, i = decision.sim, decision.truck
        if sim.flexible[i]:
            if self._dp is None:
                from ..policies.dp_replan import DPReplan

                self._dp = DPReplan()
                self._dp.reset(sim, self._episode_seed)
            a = self._dp.plan_step(sim, i, decision.actions)
            if a is not None:
                return a
        if self._replan is None:
            from ..policies.milp_replan import MilpReplan

            self._replan = MilpReplan(time_limit=10.0, seed=self._episode_seed)
            self._replan.reset(sim, self._episode_seed)
        return self._replan.act(decision)

    def _bind(self, sim: Any) -> None:
        if sim is not self._sim or sim.instance is not self._inst:
            from .graph_obs import GraphBuilder

            self._sim, self._inst = sim, sim.instance
            self.builder = GraphBuilder.for_net(sim, self.model.cfg)

    def _logits(self, sim: Any, g: Any) -> Any:
        """The actor's logits of graph g, with stranding charges (see the class) at −∞."""
        import numpy as np

        from ..sim.actions import charged_energy, strands

        logits = self.actor.logits(g)
        sp, i = sim.space, sim.active
        charge = np.flatnonzero(g.actions >= sp.charge0)
        if len(charge) == 0:
            return logits
        energy = {j: charged_energy(sim, i, self._hours(sp, g, j)) for j in charge.tolist()}
        bad = []
        for j in sorted(energy, key=energy.__getitem__):  # stranding is monotone in the energy:
            if not strands(sim, i, energy[j]):  # the first charge that does not strand ends the search
                break
            bad.append(j)
        if bad and len(bad) < len(logits):
            logits = logits.copy()
            logits[bad] = -np.inf
        return logits

    @staticmethod
    def _hours(sp: Any, g: Any, j: int) -> float:
        a = int(g.actions[j])
        return sp.durations[a - sp.charge0] if a < sp.n else g.need_h[a - sp.n]

    def distribution(self, sim: Any) -> dict[int, float]:
        """π(a | s) over the feasible actions of the current decision."""
        self._bind(sim)
        g = self.builder.build()
        p = self._torch.softmax(self._torch.from_numpy(self._logits(sim, g)), dim=0).tolist()
        return {command(sim, a, g.need_h): q for a, q in zip(g.actions.tolist(), p)}

    def act(self, decision: Decision) -> int | tuple[str, float]:
        """The chosen action id, or ("charge", hours) for a charge-to-need candidate."""
        sim = decision.sim
        self._bind(sim)
        if self.model.cfg.need_charges > 0 and self._cycling(sim, decision.truck):
            return self._escape(decision)
        g = self.builder.build()
        if len(g.actions) == 1:
            return command(sim, int(g.actions[0]), g.need_h)
        logits = self._logits(sim, g)
        if self.greedy:
            slot = int(logits.argmax())
        else:
            probs = self._torch.softmax(self._torch.from_numpy(logits), dim=0)
            slot = int(self._torch.multinomial(probs, 1, generator=self.gen)[0])
        return command(sim, int(g.actions[slot]), g.need_h)


def load_graphppo(path: str | os.PathLike, greedy: bool = True, seed: int = 0) -> GraphPPOPolicy:
    """The GraphPPO policy of the checkpoint at `path`."""
    from .graphppo import load_model

    model, _ = load_model(path)
    return GraphPPOPolicy(model, greedy, seed, str(path))


# ------------------------------------------------------------------------------------ SB3 nets

class SB3Policy:
    """A Stable-Baselines3 PPO / MaskablePPO actor on the flat observation."""

    def __init__(self, method: str, net: Any, layout: dict, greedy: bool = True, seed: int = 0,
                 path: str | None = None):
        import numpy as np
        import torch

        _one_thread(torch)
        self._np = np
        self.name = method
        self.method = method
        self.net = net.eval()
        self.layout = layout
        self.greedy = greedy
        self.seed = seed
        self.path = path or method
        self.deviations = 0
        self._sim = None
        self._inst = None
        self.observer = None
        self.rng = np.random.default_rng(seed)

    def reset(self, sim: Any, seed: int) -> None:
        self._bind(sim)
        self.deviations = 0
        self.rng = self._np.random.default_rng((self.seed * 1_000_003 + int(seed)) & (2**63 - 1))

    def _bind(self, sim: Any) -> None:
        if sim is not self._sim or sim.instance is not self._inst:
            from ..sim.observation import FlatObserver
            from .checkpoint import check_layout
            from .sb3_baselines import flat_layout

            check_layout(self.path, self.layout, flat_layout(sim))
            self._sim, self._inst = sim, sim.instance
            self.observer = FlatObserver(sim)

    def act(self, decision: Decision) -> int:
        import torch

        np = self._np
        self._bind(decision.sim)
        obs = self.observer.observe()
        mask = self.observer.mask
        with torch.no_grad():
            o = torch.as_tensor(obs).unsqueeze(0)
            if self.method == "maskppo":
                dist = self.net.get_distribution(o, action_masks=mask[None])
            else:
                dist = self.net.get_distribution(o)
            logits = dist.distribution.logits[0].double().numpy()
        if self.greedy:
            a = int(np.argmax(logits))
        else:
            p = np.exp(logits - logits.max())
            a = int(self.rng.choice(len(p), p=p / p.sum()))
        feasible = decision.actions
        if a not in feasible:
            self.deviations += 1
            a = max(feasible, key=lambda x: logits[x])
        return a


def load_sb3(method: str, path: str | os.PathLike, greedy: bool = True, seed: int = 0) -> SB3Policy:
    """The PPO / MaskablePPO policy (`method`) of the checkpoint at `path`."""
    from .checkpoint import load_checkpoint
    from .sb3_baselines import build_net

    data = load_checkpoint(path, method=method)
    net = build_net(method, data["layout"], path)
    from .checkpoint import load_state

    load_state(net, data["model"], path)
    return SB3Policy(method, net, data["layout"], greedy, seed, str(path))


# ------------------------------------------------------------------------------------ factories

_SAID: set[str] = set()


def load_learned(method: str, instance: Any, arg: str | None, seed: int) -> GraphPPOPolicy | SB3Policy:
    """The `method` policy of the checkpoint named in `arg`, else of the shipped one that fits
    `instance` best (the choice is printed on stderr once per process)."""
    path, greedy = parse_arg(arg)
    if path is None:
        compatible = None
        if method != "graphppo" and instance is not None:
            from .sb3_baselines import flat_layout_of_instance

            want = flat_layout_of_instance(instance)
            compatible = lambda card: card.get("flat_layout") == want  # noqa: E731
        p, why = choose_checkpoint(method, instance, compatible)
        line = f"{method}: using {p} ({why})"
        if line not in _SAID:  # once per process (an evaluation loads the policy per scenario)
            _SAID.add(line)
            sys.stderr.write(line + "\n")
        path = str(p)
    if method == "graphppo":
        return load_graphppo(path, greedy, seed)
    return load_sb3(method, path, greedy, seed)


def graphppo_policy(instance: Any, arg: str | None, seed: int) -> GraphPPOPolicy:
    """Policy 'graphppo[:PATH][,sample]'."""
    return load_learned("graphppo", instance, arg, seed)


def maskppo_policy(instance: Any, arg: str | None, seed: int) -> SB3Policy:
    """Policy 'maskppo[:PATH][,sample]' (MaskablePPO)."""
    return load_learned("maskppo", instance, arg, seed)


def ppo_policy(instance: Any, arg: str | None, seed: int) -> SB3Policy:
    """Policy 'ppo[:PATH][,sample]' (PPO without masking)."""
    return load_learned("ppo", instance, arg, seed)
