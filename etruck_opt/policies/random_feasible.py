"""Uniformly random feasible action (seeded per episode)."""
from __future__ import annotations

import random
from typing import Any

from .base import Decision


class RandomFeasible:
    """Picks a feasible action uniformly at random, seeded by its seed and the episode's."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.base_seed = seed
        self.rng = random.Random(seed)

    def reset(self, sim: Any, seed: int) -> None:
        self.rng = random.Random(self.base_seed * 1_000_003 + seed)

    def act(self, decision: Decision) -> int:
        acts = decision.actions
        return acts[self.rng.randrange(len(acts))]


def random_policy(instance: Any, arg: str | None, seed: int) -> RandomFeasible:
    """A uniformly random feasible policy with this seed (policy 'random')."""
    return RandomFeasible(seed)
