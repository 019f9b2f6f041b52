"""A solution of the pool: its routes (non-empty, as delivery tuples), their total cost, its giant
tour and the neighbour pairs the broken-pairs distance compares."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Individual:
    """Routes of the pool vehicles (empty ones left out) and their total exact cost."""

    routes: tuple[tuple[int, ...], ...]
    cost: float
    pairs: frozenset = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.routes = tuple(tuple(r) for r in self.routes if r)
        edges = set()
        for r in self.routes:
            prev = -1
            for c in r:
                edges.add((min(prev, c), max(prev, c)))
                prev = c
            edges.add((min(prev, -1), max(prev, -1)))
        self.pairs = frozenset(edges)

    @property
    def giant_tour(self) -> list[int]:
        """The routes' deliveries one after the other."""
        return [c for r in self.routes for c in r]

    @property
    def n_customers(self) -> int:
        """How many deliveries the routes serve."""
        return sum(len(r) for r in self.routes)

    def distance(self, other: "Individual") -> float:
        """Broken-pairs distance in [0, 1]: the share of neighbour pairs (depot included) not shared."""
        n = max(1, len(self.pairs))
        return 1.0 - len(self.pairs & other.pairs) / n

    def key(self) -> tuple:
        """An identity of the solution independent of route order (for clone detection)."""
        return tuple(sorted(self.routes))
