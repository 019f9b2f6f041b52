"""The population: feasible individuals ranked by biased fitness (cost rank plus diversity rank,
the diversity being the mean broken-pairs distance to the closest individuals), binary tournament
for parents, and survivor selection that drops clones first, then the worst biased fitness."""
from __future__ import annotations

import random

from .individual import Individual
from .params import HGSParams


class Population:
    """Feasible individuals of the search, with their pairwise broken-pairs distances."""

    def __init__(self, params: HGSParams, rng: random.Random):
        self.params = params
        self.rng = rng
        self.members: list[Individual] = []
        self._dist: dict[tuple[int, int], float] = {}

    def __len__(self) -> int:
        return len(self.members)

    def _d(self, a: Individual, b: Individual) -> float:
        key = (id(a), id(b)) if id(a) < id(b) else (id(b), id(a))
        d = self._dist.get(key)
        if d is None:
            d = self._dist[key] = a.distance(b)
        return d

    def add(self, ind: Individual) -> None:
        """Add an individual; a selection runs once the population holds mu + lambda."""
        self.members.append(ind)
        p = self.params
        if len(self.members) >= p.mu + p.lam:
            self.select()

    def _diversity(self, ind: Individual) -> float:
        ds = sorted(self._d(ind, o) for o in self.members if o is not ind)
        close = ds[: self.params.n_close]
        return sum(close) / len(close) if close else 0.0

    def biased_fitness(self) -> list[float]:
        """Per member: cost rank / (N-1) + (1 - n_elite / N) · diversity rank / (N-1) (lower is better)."""
        n = len(self.members)
        if n <= 1:
            return [0.0] * n
        by_cost = sorted(range(n), key=lambda i: self.members[i].cost)
        div = [self._diversity(m) for m in self.members]
        by_div = sorted(range(n), key=lambda i: -div[i])
        fit = [0.0] * n
        w = 1.0 - min(self.params.n_elite, n) / n
        for r, i in enumerate(by_cost):
            fit[i] += r / (n - 1)
        for r, i in enumerate(by_div):
            fit[i] += w * r / (n - 1)
        return fit

    def select(self) -> None:
        """Survivor selection down to mu: clones first, then the worst biased fitness."""
        while len(self.members) > self.params.mu:
            seen: dict[tuple, int] = {}
            clone = -1
            for i, m in enumerate(self.members):
                k = m.key()
                if k in seen:
                    j = seen[k]
                    clone = i if m.cost >= self.members[j].cost else j
                    break
                seen[k] = i
            if clone < 0:
                fit = self.biased_fitness()
                clone = max(range(len(fit)), key=lambda i: (fit[i], i))
            gone = self.members.pop(clone)
            self._dist = {k: v for k, v in self._dist.items() if id(gone) not in k}

    def tournament(self) -> Individual:
        """A parent by binary tournament on biased fitness."""
        fit = self.biased_fitness()
        n = len(self.members)
        i, j = self.rng.randrange(n), self.rng.randrange(n)
        return self.members[i if fit[i] <= fit[j] else j]

    def best(self) -> Individual | None:
        """The cheapest member (None when empty)."""
        return min(self.members, key=lambda m: m.cost, default=None)

    def clear(self) -> None:
        """Empty the population (a restart)."""
        self.members.clear()
        self._dist.clear()
