"""Gymnasium adapter over the simulator: flat observation + `action_masks()` (sb3-contrib).

Reward per step: everything realised between two decisions (−λ1 per truck-hour, +λ2 per
delivery, λ3 per failure). `terminated` when every truck is done or failed; `truncated` when
the time or step limit cut the episode. An infeasible action makes the active truck fail
(penalty λ3), as an unmasked policy would strand it.
"""
from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ..instance import Instance
from .actions import ActionSpace
from .engine import Simulator
from .observation import FlatObserver, flat_size

ENV_ID = "etruck_opt/Fleet-v0"


class EtruckEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, instance: Instance | None = None, *, generator: Callable[[int], Instance] | None = None,
                 deterministic: bool | None = None):
        if instance is None and generator is None:
            raise ValueError("give an instance or a generator(seed) -> Instance")
        self.generator = generator
        self.deterministic = deterministic
        self._set_sim(instance if instance is not None else generator(0))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(flat_size(self.sim),), dtype=np.float32)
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
            self._set_sim(inst)
        self.sim.reset(scenario)
        obs = self.observer.observe().copy()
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
        return obs, float(r), sim.done and not sim.truncated, sim.truncated, info

    def action_masks(self) -> np.ndarray:
        return self.observer.mask.copy()

    def _info(self) -> dict:
        return {"truck": self.sim.active, "action_mask": self.observer.mask.copy()}


def register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="etruck_opt.sim.env:EtruckEnv")


register()
