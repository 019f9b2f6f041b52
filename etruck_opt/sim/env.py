"""Gymnasium adapter over the simulator: flat observation, action mask, text rendering.

`gymnasium.make("etruck_opt/Fleet-v0", instance=PATH or Instance)` after `import etruck_opt`.
The mask of the feasible actions is `env.unwrapped.action_masks()` (what sb3-contrib's
`get_action_masks` finds through the wrappers) and `info["action_mask"]`.

Reward per step: everything realised between two decisions (−λ1 per truck-hour, +λ2 per
delivery, λ3 per failure). `terminated` when every truck is done or failed; `truncated` when
the time or step limit cut the episode. An infeasible action makes the active truck fail
(penalty λ3), as an unmasked policy would strand it.
"""
from __future__ import annotations

import os
import sys
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ..instance import Instance
from ..registration import ENV_ID  # noqa: F401  (re-exported: the id `gymnasium.make` takes)
from .actions import ActionSpace
from .engine import STATUS_NAMES, Simulator
from .observation import FlatObserver, flat_bounds


class EtruckEnv(gym.Env):
    """One fleet instance (or a fresh one per reset from `generator(seed)`) as a Gymnasium env."""

    metadata = {"render_modes": ["ansi", "human"], "render_fps": 1}  # fps: Gymnasium asks; text has none

    def __init__(self, instance: Instance | str | os.PathLike | None = None, *,
                 generator: Callable[[int], Instance] | None = None, deterministic: bool | None = None,
                 render_mode: str | None = None):
        if instance is None and generator is None:
            raise ValueError("give an instance (or its file) or a generator(seed) -> Instance")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        if isinstance(instance, (str, os.PathLike)):
            from ..instance import load_instance

            instance = load_instance(instance)
        self.generator = generator
        self.deterministic = deterministic
        self.render_mode = render_mode
        self._set_sim(instance if instance is not None else generator(0))
        self.max_trucks = self.sim.n_trucks
        low, high = flat_bounds(self.sim, self.max_trucks)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(self.sim.space.n)

    def _set_sim(self, inst: Instance) -> None:
        self.sim = Simulator(inst, deterministic=self.deterministic)
        self.observer = FlatObserver(self.sim)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        scenario = int(self.np_random.integers(2**62)) if seed is None else int(seed)
        if options and "scenario" in options:
            scenario = int(options["scenario"])
        if self.generator is not None:
            inst = self.generator(scenario)
            if ActionSpace.of(inst) != self.sim.space:
                raise ValueError("the generator changed the action space between resets")
            if len(inst.trucks) > self.max_trucks:
                raise ValueError(f"the generator's instance has {len(inst.trucks)} trucks, more than the first "
                                 f"({self.max_trucks}) on which the observation bounds were set")
            self._set_sim(inst)
        self.sim.reset(scenario)
        obs = self.observer.observe().copy()
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        sim = self.sim
        a = int(action)
        if a in sim.feasible:
            r = sim.step(a)
        else:
            r = sim.step_invalid()
        obs = self.observer.observe().copy()
        info = self._info()
        if sim.done:
            info["episode_metrics"] = sim.metrics().row()
        if self.render_mode == "human":
            self.render()
        return obs, float(r), sim.done and not sim.truncated, sim.truncated, info

    def action_masks(self) -> np.ndarray:
        """The feasible actions of the active truck as a boolean vector (sb3-contrib's MaskablePPO)."""
        return self.observer.mask.copy()

    def render(self) -> str | None:
        """The state as text: returned with render_mode="ansi", printed with "human"."""
        if self.render_mode is None:
            return None
        text = render_text(self.sim)
        if self.render_mode == "ansi":
            return text
        sys.stdout.write(text + "\n")
        return None

    def _info(self) -> dict:
        return {"truck": self.sim.active, "action_mask": self.observer.mask.copy()}


def render_text(sim: Simulator) -> str:
    """Clock, every truck (status, place, energy, deliveries), the busy chargers, and the pending
    decision with its feasible actions."""
    inst = sim.instance
    nodes = inst.network.nodes
    head = f"t = {sim.t:.2f} h, {sim.steps} decisions taken, reward {sim.total_reward:.1f}"
    if sim.done:
        head += " (episode over" + (", truncated)" if sim.truncated else ")")
    lines = [head, f" {'truck':<9}{'status':<15}{'at':<18}{'energy kWh':<16}deliveries"]
    for i, t in enumerate(inst.trucks):
        status = STATUS_NAMES[sim.status[i]]
        place = nodes[sim.node[i]]
        if status == "routing" and sim.target[i] >= 0:
            place = f"{place} → {nodes[sim.target[i]]}"
        mark = "*" if i == sim.active else " "
        energy = f"{sim.energy[i]:.1f} / {sim.cap[i]:.0f}"
        lines.append(f"{mark}{t.id:<9}{status:<15}{place:<18}{energy:<16}{sim.done_count[i]} / {len(sim.stops[i])}")
    busy = [f"{c.node} {sim.in_use[k]}/{sim.ports[k]}" + (f" +{len(sim.queue[k])} waiting" if sim.queue[k] else "")
            for k, c in enumerate(inst.chargers) if sim.in_use[k] or sim.queue[k]]
    idle = len(inst.chargers) - len(busy)
    lines.append("chargers (ports in use): " + ", ".join(busy + [f"{idle} idle"] if idle else busy))
    i = sim.active
    if i >= 0:
        acts = ", ".join(f"{a}: {sim.space.describe(sim, i, a)}" for a in sim.feasible)
        lines.append(f"truck {inst.trucks[i].id} decides: {acts}")
    return "\n".join(lines)
