"""Education: first-improvement local search on the pool routes over granular neighbourhoods
(relocate of one or two deliveries, swap, 2-opt*, intra-route 2-opt) and SWAP* between routes,
every move priced by the exact route cost; the lower bound prunes moves that cannot improve and
per-route modification stamps skip neighbourhoods already tried on unchanged routes."""
from __future__ import annotations

import random
from typing import Callable, Sequence

from .evaluator import RouteEval

INF = float("inf")
EPS = 1e-7


class LocalSearch:
    """Improves feasible pool routes over the granular neighbourhood `neigh` (customer → nearest
    customers) with at most `max_routes` routes; stops early when `out_of_time()`. A move is
    priced exactly only when `_promising` (`ratio` = 1 prices every move the bound allows)."""

    def __init__(self, ev: RouteEval, neigh: dict[int, list[int]], tau: Sequence[Sequence[float]], depot: int,
                 max_routes: int, rng: random.Random, out_of_time: Callable[[], bool], swap_star: bool = True,
                 ratio: float = 0.05):
        self.ev = ev
        self.neigh = neigh
        self.tau = tau
        self.depot = depot
        self.max_routes = max_routes
        self.rng = rng
        self.out_of_time = out_of_time
        self.swap_star = swap_star
        self.ratio = ratio
        self.moves = 0

    # ------------------------------------------------------------------ state
    def _load(self, routes: Sequence[Sequence[int]], known: set | None) -> None:
        self.routes = [list(r) for r in routes if r]
        if len(self.routes) < self.max_routes:
            self.routes.append([])
        self.costs = [self.ev.cost(r) for r in self.routes]
        self.lbs = [self.ev.lb(r) for r in self.routes]
        self.where = {c: k for k, r in enumerate(self.routes) for c in r}
        self.step = 1
        self.modified = [0 if known and tuple(r) in known else 1 for r in self.routes]

    def _set(self, k: int, seq: list[int], c: float) -> None:
        self.routes[k], self.costs[k], self.lbs[k] = seq, c, self.ev.lb(seq)
        for x in seq:
            self.where[x] = k
        self.modified[k] = self.step

    def _keep_one_empty(self) -> None:
        empty = [k for k, r in enumerate(self.routes) if not r]
        for k in reversed(empty[1:]):
            del self.routes[k], self.costs[k], self.lbs[k], self.modified[k]
        if not empty and len(self.routes) < self.max_routes:
            self.routes.append([])
            self.costs.append(0.0)
            self.lbs.append(0.0)
            self.modified.append(self.step)
        self.where = {c: k for k, r in enumerate(self.routes) for c in r}

    # ------------------------------------------------------------------ pricing
    def _promising(self, lb_new: float, ks: tuple[int, ...]) -> bool:
        """Whether a move whose new routes have the lower bound `lb_new` is worth an exact pricing:
        its bound rises by less than `ratio` of the routes' charging overhead (cost − bound)."""
        lb_cur = sum(self.lbs[k] for k in ks)
        cur = sum(self.costs[k] for k in ks)
        return lb_new - lb_cur < self.ratio * (cur - lb_cur) - EPS

    def _try_two(self, a: int, na: list[int], b: int, nb: list[int]) -> bool:
        """Apply routes a → na, b → nb if that lowers their exact cost."""
        ev = self.ev
        cur = self.costs[a] + self.costs[b] - EPS
        lb_a, lb_b = ev.lb(na), ev.lb(nb)
        if lb_a + lb_b >= cur or not self._promising(lb_a + lb_b, (a, b)):
            return False
        ca = ev.cost(na)
        if ca + lb_b >= cur:
            return False
        cb = ev.cost(nb)
        if ca + cb >= cur:
            return False
        self.step += 1
        self._set(a, na, ca)
        self._set(b, nb, cb)
        self.moves += 1
        if not na or not nb:
            self._keep_one_empty()
        return True

    def _try_one(self, a: int, na: list[int]) -> bool:
        """Apply route a → na if that lowers its exact cost."""
        cur = self.costs[a] - EPS
        lb = self.ev.lb(na)
        if lb >= cur or not self._promising(lb, (a,)):
            return False
        c = self.ev.cost(na)
        if c >= cur:
            return False
        self.step += 1
        self._set(a, na, c)
        self.moves += 1
        return True

    # ------------------------------------------------------------------ moves
    def _moves_uv(self, u: int, v: int) -> bool:
        """The granular moves of the pair (u, v): relocations next to v, swap, 2-opt* / 2-opt."""
        a, b = self.where[u], self.where[v]
        ra, rb = self.routes[a], self.routes[b]
        iu, iv = ra.index(u), rb.index(v)
        if a != b:
            na = ra[:iu] + ra[iu + 1:]
            for nb in (rb[:iv + 1] + [u] + rb[iv + 1:], rb[:iv] + [u] + rb[iv:]):
                if self._try_two(a, na, b, nb):
                    return True
            if iu + 1 < len(ra):
                x = ra[iu + 1]
                na2 = ra[:iu] + ra[iu + 2:]
                if self._try_two(a, na2, b, rb[:iv + 1] + [u, x] + rb[iv + 1:]):
                    return True
            if self._try_two(a, ra[:iu] + [v] + ra[iu + 1:], b, rb[:iv] + [u] + rb[iv + 1:]):
                return True
            if self._try_two(a, ra[:iu + 1] + rb[iv + 1:], b, rb[:iv + 1] + ra[iu + 1:]):
                return True
            return False
        r = ra
        rest = r[:iu] + r[iu + 1:]
        jv = rest.index(v)
        for nr in (rest[:jv + 1] + [u] + rest[jv + 1:], rest[:jv] + [u] + rest[jv:]):
            if nr != r and self._try_one(a, nr):
                return True
        s = list(r)
        s[iu], s[iv] = s[iv], s[iu]
        if self._try_one(a, s):
            return True
        if iu < iv and self._try_one(a, r[:iu + 1] + r[iu + 1:iv + 1][::-1] + r[iv + 1:]):
            return True
        if iv < iu and self._try_one(a, r[:iv] + r[iv:iu][::-1] + r[iu:]):
            return True
        return False

    def _to_empty(self, u: int) -> bool:
        """Move u alone into the empty route, if there is one."""
        a = self.where[u]
        if len(self.routes[a]) < 2:
            return False
        for b, r in enumerate(self.routes):
            if not r:
                ra = self.routes[a]
                i = ra.index(u)
                return self._try_two(a, ra[:i] + ra[i + 1:], b, [u])
        return False

    # ------------------------------------------------------------------ SWAP*
    def _best_insert(self, r: list[int], skip: int, c: int) -> tuple[float, int]:
        """Cheapest position (by travel time) for c in route r without its element `skip`:
        (added hours, position in the reduced route)."""
        tau, d = self.tau, self.depot
        red = [x for x in r if x != skip]
        best, pos = INF, 0
        prev = d
        for i in range(len(red) + 1):
            nxt = red[i] if i < len(red) else d
            delta = tau[prev][c] + tau[c][nxt] - tau[prev][nxt]
            if delta < best:
                best, pos = delta, i
            prev = nxt
        return best, pos

    def _removal_gain(self, r: list[int], i: int) -> float:
        tau, d = self.tau, self.depot
        p = r[i - 1] if i > 0 else d
        n = r[i + 1] if i + 1 < len(r) else d
        return tau[p][r[i]] + tau[r[i]][n] - tau[p][n]

    def _swap_star(self, a: int, b: int, top: int = 3) -> bool:
        """SWAP* between routes a and b: exchange u ∈ a and v ∈ b, each inserted at its best place
        in the other route (chosen by travel time, then priced exactly for the `top` best pairs)."""
        ra, rb = self.routes[a], self.routes[b]
        cands = []
        for i, u in enumerate(ra):
            gu = self._removal_gain(ra, i)
            for j, v in enumerate(rb):
                gv = self._removal_gain(rb, j)
                du, pu = self._best_insert(rb, v, u)
                dv, pv = self._best_insert(ra, u, v)
                cands.append((du + dv - gu - gv, i, j, pu, pv))
        cands.sort()
        for _, i, j, pu, pv in cands[:top]:
            u, v = ra[i], rb[j]
            na = [x for x in ra if x != u]
            na.insert(pv, v)
            nb = [x for x in rb if x != v]
            nb.insert(pu, u)
            if self._try_two(a, na, b, nb):
                return True
        return False

    def _route_pairs(self) -> list[tuple[int, int]]:
        """Route pairs with a granular neighbour relation between them."""
        pairs = set()
        for u, vs in self.neigh.items():
            a = self.where.get(u)
            if a is None:
                continue
            for v in vs:
                b = self.where.get(v)
                if b is not None and b != a:
                    pairs.add((min(a, b), max(a, b)))
        return sorted(pairs)

    # ------------------------------------------------------------------ driver
    def run(self, routes: Sequence[Sequence[int]], known: set | None = None) -> list[list[int]]:
        """The improved routes (empty ones left out): moves until none improves or time is up.
        `known`: routes (tuples) of an educated solution; moves between two of them are not retried."""
        self._load(routes, known)
        custs = list(self.where)
        tested: dict[int, int] = {}
        tested_pairs: dict[tuple[int, int], int] = {}
        while not self.out_of_time():
            improved = False
            self.rng.shuffle(custs)
            for u in custs:
                if self.out_of_time():
                    break
                last = tested.get(u, 0)
                tested[u] = self.step
                for v in self.neigh.get(u, ()):
                    if v not in self.where:
                        continue
                    a, b = self.where[u], self.where[v]
                    if max(self.modified[a], self.modified[b]) <= last:
                        continue
                    if self._moves_uv(u, v):
                        improved = True
                if self.modified[self.where[u]] > last and self._to_empty(u):
                    improved = True
            if not improved and self.swap_star:
                for a, b in self._route_pairs():
                    if self.out_of_time():
                        break
                    if not self.routes[a] or not self.routes[b]:
                        continue
                    key = (min(self.routes[a][0], self.routes[b][0]), max(self.routes[a][0], self.routes[b][0]))
                    if max(self.modified[a], self.modified[b]) <= tested_pairs.get(key, 0):
                        continue
                    tested_pairs[key] = self.step
                    if self._swap_star(a, b):
                        improved = True
                        break
            if not improved:
                break
        return [list(r) for r in self.routes if r]
