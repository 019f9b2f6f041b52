"""Giant tours of the initial population: the deliveries by angle around the depot from a random
start and direction with a few random adjacent exchanges (quick to educate at scale), or in a
uniformly random order (diversity), as `random_share` decides."""
from __future__ import annotations

import math
import random
from typing import Sequence

from ..problem import Problem


class TourMaker:
    """Random giant tours of a problem's pooled deliveries."""

    def __init__(self, prob: Problem, rng: random.Random, random_share: float = 0.25):
        self.pool = list(prob.pool)
        self.rng = rng
        self.random_share = random_share
        coords = prob.inst.network.coordinates
        depot = prob.units[prob.pool_units[0]].veh.start
        if coords is not None:
            x0, y0 = coords[depot]
            ang = {c: math.atan2(coords[c][1] - y0, coords[c][0] - x0) for c in self.pool}
            self.sweep: Sequence[int] | None = sorted(self.pool, key=lambda c: (ang[c], c))
        else:
            self.sweep = None

    def tour(self) -> list[int]:
        """One giant tour."""
        rng = self.rng
        if self.sweep is None or rng.random() < self.random_share:
            t = list(self.pool)
            rng.shuffle(t)
            return t
        n = len(self.sweep)
        o = rng.randrange(n)
        t = list(self.sweep[o:]) + list(self.sweep[:o])
        if rng.random() < 0.5:
            t.reverse()
        for _ in range(max(1, n // 10)):
            i = rng.randrange(max(1, n - 1))
            if i + 1 < n:
                t[i], t[i + 1] = t[i + 1], t[i]
        return t
