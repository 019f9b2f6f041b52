"""Ruin and recreate of one solution, a cheap offspring at scale: remove strings of deliveries
around a random seed (in the seed's route and the routes of its nearest neighbours), then
re-insert each removed delivery at its best place among the routes near it (positions ranked by
the lower bound's increase, the best few priced exactly), opening a new route when none fits."""
from __future__ import annotations

import random
from typing import Sequence

from .evaluator import RouteEval

INF = float("inf")


class RuinRecreate:
    """String removal and granular cheapest insertion on the exact route cost."""

    def __init__(self, ev: RouteEval, neigh: dict[int, list[int]], max_routes: int, rng: random.Random,
                 max_removed: int = 12, priced: int = 4):
        self.ev = ev
        self.neigh = neigh
        self.max_routes = max_routes
        self.rng = rng
        self.max_removed = max_removed
        self.priced = priced

    def _ruin(self, routes: list[list[int]]) -> list[int]:
        rng = self.rng
        where = {c: k for k, r in enumerate(routes) for c in r}
        seed = rng.choice(list(where))
        q = rng.randint(2, max(2, min(self.max_removed, len(where) // 4)))
        removed: list[int] = []
        done_routes: set[int] = set()
        for c in [seed, *self.neigh.get(seed, ())]:
            if len(removed) >= q:
                break
            k = where.get(c)
            if k is None or k in done_routes:
                continue
            done_routes.add(k)
            r = routes[k]
            i = r.index(c)
            ln = rng.randint(1, max(1, min(len(r), (q - len(removed)))))
            lo = max(0, min(i - rng.randrange(ln), len(r) - ln))
            removed += r[lo:lo + ln]
            routes[k] = r[:lo] + r[lo + ln:]
        return removed

    def _insert(self, routes: list[list[int]], costs: list[float], c: int) -> bool:
        ev = self.ev
        near = {k for k, r in enumerate(routes) for x in r if x in self._near[c]}
        empty = next((k for k, r in enumerate(routes) if not r), None)
        cands = []
        for k in sorted(near):
            r = routes[k]
            base = ev.lb(r)
            for p in range(len(r) + 1):
                nr = r[:p] + [c] + r[p:]
                cands.append((ev.lb(nr) - base, k, nr))
        cands.sort(key=lambda x: x[0])
        best = None
        priced = 0
        for d, k, nr in cands:
            if best is not None and (priced >= self.priced or d >= best[0]):
                break
            v = ev.cost(nr)
            priced += 1
            if v < INF and (best is None or v - costs[k] < best[0]):
                best = (v - costs[k], k, nr, v)
        if best is None and empty is not None:
            v = ev.cost([c])
            if v < INF:
                best = (v, empty, [c], v)
        if best is None:
            return False
        _, k, nr, v = best
        routes[k], costs[k] = nr, v
        if empty is not None and k == empty and len(routes) < self.max_routes:
            routes.append([])
            costs.append(0.0)
        return True

    def apply(self, routes: Sequence[Sequence[int]]) -> list[list[int]] | None:
        """A ruined and recreated copy of `routes`; None when a removed delivery fits nowhere."""
        new = [list(r) for r in routes]
        removed = self._ruin(new)
        if len(new) < self.max_routes:
            new.append([])
        costs = [self.ev.cost(r) for r in new]
        self._near = {c: set(self.neigh.get(c, ())) for c in removed}
        order = self.rng.random()
        if order < 0.5:
            self.rng.shuffle(removed)
        elif order < 0.75:
            removed.reverse()
        for c in removed:
            if not self._insert(new, costs, c):
                return None
        return [r for r in new if r]
