"""Uniformly random feasible action (seeded per episode)."""
from __future__ import annotations

import random
from typing import Any

from .base import Decision


class RandomFeasible:
    name = "random"

    def __init__(self, seed: int = 0):
        self.base_seed = seed
        self.rng = random.Random(seed)

    def reset(self, sim: Any, seed: int) -> None:
        self.rng = random.Random(self.base_seed * 1_000_003 + seed)

    def act(self, decision: Decision) -> int:
        acts = decision.actions
        return acts[self.rng.randrange(len(acts))]
