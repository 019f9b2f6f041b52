"""Local search and ruin-and-recreate on the delivery orders of a `Problem`, by the label DP's cost."""
from __future__ import annotations

import random
import time

from .problem import Problem
from .route_cost import INF


class Search:
    """First-improvement local search (or-opt, 2-opt, relocate, swap, 2-opt*) and ruin-and-recreate
    on the routes of a Problem; candidate moves are screened by the route cost lower bound."""

    def __init__(self, prob: Problem, deadline: float, seed: int = 0):
        self.p = prob
        self.deadline = deadline
        self.rng = random.Random(seed)

    def out_of_time(self) -> bool:
        """Whether the deadline (a `time.perf_counter()` value) has passed."""
        return time.perf_counter() >= self.deadline

    # ------------------------------------------------------------------ intra-route
    def improve_route(self, k: int, seq: list[int], cur: float) -> tuple[list[int], float]:
        """2-opt and or-opt on the order of unit k's route (cost `cur`) while one improves it."""
        u = self.p.units[k]
        if not u.flexible or len(seq) < 2:
            return seq, cur
        while not self.out_of_time():
            cands = []
            n = len(seq)
            for i in range(n - 1):  # 2-opt
                for j in range(i + 1, n):
                    cands.append(seq[:i] + seq[i:j + 1][::-1] + seq[j + 1:])
            for length in (1, 2, 3):  # or-opt
                for i in range(n - length + 1):
                    seg = seq[i:i + length]
                    rest = seq[:i] + seq[i + length:]
                    for pos in range(len(rest) + 1):
                        if pos != i:
                            cands.append(rest[:pos] + seg + rest[pos:])
            scored = sorted(((u.lb(c), c) for c in cands), key=lambda x: x[0])
            found = False
            for lb, c in scored:
                if lb >= cur - 1e-9 or self.out_of_time():
                    break
                v = u.cost(c)
                if v < cur - 1e-7:
                    seq, cur, found = c, v, True
                    break
            if not found:
                break
        return seq, cur

    # ------------------------------------------------------------------ inter-route
    def _pair_moves(self, a: int, b: int, ra: list[int], rb: list[int]):
        for length in (1, 2):
            for i in range(len(ra) - length + 1):
                seg = ra[i:i + length]
                na = ra[:i] + ra[i + length:]
                for pos in range(len(rb) + 1):
                    yield na, rb[:pos] + seg + rb[pos:]
                    if length == 2:
                        yield na, rb[:pos] + seg[::-1] + rb[pos:]
        for i in range(len(ra)):
            for j in range(len(rb)):
                yield ra[:i] + [rb[j]] + ra[i + 1:], rb[:j] + [ra[i]] + rb[j + 1:]
        for i in range(len(ra) + 1):
            for j in range(len(rb) + 1):
                if (i, j) != (0, 0) and (i, j) != (len(ra), len(rb)):
                    yield ra[:i] + rb[j:], rb[:j] + ra[i:]

    def improve_pair(self, routes: list[list[int]], costs: list[float], a: int, b: int) -> bool:
        """Apply the first improving relocate / swap / 2-opt* move between routes a and b (in place)."""
        ua, ub = self.p.units[a], self.p.units[b]
        cur = costs[a] + costs[b]
        cands = []
        for na, nb in self._pair_moves(a, b, routes[a], routes[b]):
            lb = ua.lb(na) + ub.lb(nb)
            if lb < cur - 1e-9:
                cands.append((lb, na, nb))
        cands.sort(key=lambda x: x[0])
        for lb, na, nb in cands:
            if lb >= cur - 1e-9 or self.out_of_time():
                break
            ca = ua.cost(na)
            if ca == INF or ca + ub.lb(nb) >= cur - 1e-7:
                continue
            cb = ub.cost(nb)
            if ca + cb < cur - 1e-7:
                routes[a], routes[b], costs[a], costs[b] = na, nb, ca, cb
                return True
        return False

    def local_search(self, routes: list[list[int]]) -> tuple[list[list[int]], list[float]]:
        """Intra- and inter-route moves until none improves (or time is up): (routes, costs)."""
        routes = [list(r) for r in routes]
        costs = [u.cost(r) for u, r in zip(self.p.units, routes)]
        pool = self.p.pool_units
        improved = True
        while improved and not self.out_of_time():
            improved = False
            for k in range(len(routes)):
                nr, nc = self.improve_route(k, routes[k], costs[k])
                if nc < costs[k] - 1e-7:
                    routes[k], costs[k], improved = nr, nc, True
            used = [k for k in pool if routes[k]]
            empty = [k for k in pool if not routes[k]][:1]
            pairs = [(a, b) for a in used for b in used + empty if a != b]
            self.rng.shuffle(pairs)
            for a, b in pairs:
                if self.out_of_time():
                    break
                if self.improve_pair(routes, costs, a, b):
                    improved = True
                    nr, nc = self.improve_route(a, routes[a], costs[a])
                    routes[a], costs[a] = nr, nc
                    nr, nc = self.improve_route(b, routes[b], costs[b])
                    routes[b], costs[b] = nr, nc
        return routes, costs

    # ------------------------------------------------------------------ ruin and recreate
    def insert(self, routes: list[list[int]], costs: list[float], c: int, allowed: list[int]) -> bool:
        """Cheapest feasible insertion of customer c into one of the allowed routes (an empty pool
        route opens a new one); False if none is feasible."""
        cands = []
        opened = False
        for k in allowed:
            u, r = self.p.units[k], routes[k]
            if not r:
                if opened:
                    continue
                opened = True
            for pos in range(len(r) + 1):
                nr = r[:pos] + [c] + r[pos:]
                cands.append((u.lb(nr) - costs[k], k, nr))
        cands.sort(key=lambda x: x[0])
        best = None
        for lbd, k, nr in cands:
            if best is not None and lbd >= best[0] - 1e-12:
                break
            v = self.p.units[k].cost(nr)
            if v < INF and (best is None or v - costs[k] < best[0]):
                best = (v - costs[k], k, nr, v)
        if best is None:
            return False
        _, k, nr, v = best
        routes[k], costs[k] = nr, v
        return True

    def ruin_recreate(self, routes: list[list[int]], costs: list[float]) -> tuple[list[list[int]], list[float]] | None:
        """Remove some pooled deliveries (related, one route or random) and re-insert them
        cheapest-first; None if one cannot be re-inserted."""
        pool = self.p.pool_units
        custs = [c for k in pool for c in routes[k]]
        if len(custs) < 2:
            return None
        rng = self.rng
        q = rng.randint(2, max(2, min(8, len(custs) // 3 + 1)))
        tau = self.p.tau
        if rng.random() < 0.5:
            seed = rng.choice(custs)
            removed = sorted(custs, key=lambda x: tau[seed][x] + tau[x][seed])[:q]
        elif rng.random() < 0.5:
            k = rng.choice([k for k in pool if routes[k]])
            removed = list(routes[k])
        else:
            removed = rng.sample(custs, q)
        rs = set(removed)
        new = [[c for c in r if c not in rs] if k in pool else list(r) for k, r in enumerate(routes)]
        nc = [self.p.units[k].cost(r) if k in pool else costs[k] for k, r in enumerate(new)]
        rng.shuffle(removed)
        if rng.random() < 0.5:
            removed.sort(key=lambda x: -(tau[self.p.units[pool[0]].veh.start][x]))
        for c in removed:
            if self.out_of_time() or not self.insert(new, nc, c, pool):
                return None
        return new, nc

    def kick(self, routes: list[list[int]], costs: list[float]) -> tuple[list[list[int]], list[float]] | None:
        """Perturb one flexible truck's order (double bridge or a random segment move); None if
        the result is infeasible."""
        ks = [k for k, u in enumerate(self.p.units) if u.flexible and not u.pool and len(routes[k]) >= 4]
        if not ks:
            return None
        rng = self.rng
        k = rng.choice(ks)
        r = routes[k]
        n = len(r)
        if rng.random() < 0.5 and n >= 6:
            a, b, c = sorted(rng.sample(range(1, n), 3))
            nr = r[:a] + r[b:c] + r[a:b] + r[c:]
        else:
            i = rng.randrange(n - 1)
            ln = rng.randint(1, min(3, n - i))
            seg, rest = r[i:i + ln], r[:i] + r[i + ln:]
            j = rng.randrange(len(rest) + 1)
            nr = rest[:j] + (seg[::-1] if rng.random() < 0.5 else seg) + rest[j:]
        c = self.p.units[k].cost(nr)
        if c == INF:
            return None
        new, nc = [list(x) for x in routes], list(costs)
        new[k], nc[k] = nr, c
        return new, nc

    def run(self, routes: list[list[int]]) -> tuple[list[list[int]], float]:
        """Local search, then ruin-and-recreate / kicks until the deadline: the best routes and cost."""
        routes, costs = self.local_search(routes)
        best, best_cost = [list(r) for r in routes], sum(costs)
        cur, cur_cost = routes, costs
        has_pool = bool(self.p.pool_units) and any(routes[k] for k in self.p.pool_units)
        has_tours = any(u.flexible and not u.pool and len(r) >= 4 for u, r in zip(self.p.units, routes))
        if not has_pool and not has_tours:
            return best, best_cost
        fails = 0
        while not self.out_of_time():
            if has_pool and (not has_tours or self.rng.random() < 0.7):
                got = self.ruin_recreate(cur, cur_cost)
            else:
                got = self.kick(cur, cur_cost)
            if got is None:
                fails += 1
                if fails > 200:
                    break
                continue
            r2, c2 = self.local_search(got[0])
            tot = sum(c2)
            if tot < best_cost - 1e-7:
                best, best_cost = [list(r) for r in r2], tot
            if tot < sum(cur_cost) * (1.0 + 0.003 * self.rng.random()):
                cur, cur_cost = r2, c2
            elif self.rng.random() < 0.1:
                cur, cur_cost = [list(r) for r in best], list(self.p.units[k].cost(r) for k, r in enumerate(best))
        return best, best_cost
