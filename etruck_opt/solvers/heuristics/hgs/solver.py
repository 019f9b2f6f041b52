"""The hybrid genetic search main loop: an initial population (the construction and random giant
tours, split and educated), then offspring by tournament + ordered crossover + split (or, for a
share of them, ruin and recreate of one parent: cheap at scale) + education,
survivor selection by cost and diversity, restarts after a stall; the best feasible solution is
kept throughout (anytime) and returned at the deadline or after `max_iterations` offspring.

Every choice of the search is paced by its work (route-cost DP runs), never by the clock or the time
limit: a seed fixes the whole trajectory, and the deadline only cuts it, so a longer limit never
ends on a worse plan."""
from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

from ...core.deadline import Deadline
from ..problem import Problem
from ..route_cost import INF
from ..search import Search
from .crossover import ordered_crossover
from .evaluator import RouteEval
from .individual import Individual
from .initial import TourMaker
from .local_search import LocalSearch
from .mutation import RuinRecreate
from .neighbours import nearest
from .params import HGSParams
from .population import Population
from .split import split


@dataclass
class HGSResult:
    """The best routes found (per unit of the problem, network node indices), their exact cost,
    the cost of the start solution, and counts of the search (offspring, restarts, route-cost
    evaluations asked and run) with the anytime trace [(seconds, best cost)]."""

    routes: list[list[int]] | None
    cost: float
    start_cost: float
    iterations: int = 0
    restarts: int = 0
    evaluations: int = 0
    dp_runs: int = 0
    trace: list[tuple[float, float]] = field(default_factory=list)


def _truck_routes(prob: Problem, deadline: Deadline, seed: int) -> list[list[int]]:
    """Each truck's own deliveries: given order (sequential) or improved by 2-opt / or-opt on the exact cost."""
    routes = prob.initial_truck_routes()
    search = Search(prob, deadline.end, seed)
    for k, u in enumerate(prob.units):
        if not u.pool and u.flexible and len(routes[k]) > 1:
            c = u.cost(routes[k])
            if c < INF:
                routes[k], _ = search.improve_route(k, routes[k], c)
    return routes


class HGS:
    """Hybrid genetic search over the pooled deliveries of a `Problem` (trucks keep their own
    deliveries, reordered when flexible), seeded and bounded by a `Deadline`."""

    def __init__(self, prob: Problem, params: HGSParams | None = None, seed: int = 0):
        self.prob = prob
        self.params = params or HGSParams()
        self.rng = random.Random(seed)
        self.seed = seed
        self.pool_units = prob.pool_units
        self.ev = RouteEval(prob.units[self.pool_units[0]]) if self.pool_units else None
        self._spent = [0, 0]  # work (DP runs) spent on crossover / ruin-and-recreate offspring
        self._made = [0, 0]

    def _crossover_probability(self) -> float:
        """The chance that the next offspring comes from crossover: `crossover_share` of the work,
        by the mean work of each kind so far (a crossover child costs a full education at scale)."""
        share = self.params.crossover_share
        if min(self._made) == 0 or share <= 0.0 or share >= 1.0:
            return share
        tx, tm = max(1, self._spent[0]) / self._made[0], max(1, self._spent[1]) / self._made[1]
        return share * tm / (share * tm + (1.0 - share) * tx)

    def init_work(self, start_work: int) -> int:
        """The DP runs the initial population may take: `initial_work` of the start's education, at
        least `initial_min_work` (what a small instance needs for all `initial` individuals)."""
        p = self.params
        return max(p.initial_min_work, int(p.initial_work * start_work))

    def _assemble(self, trucks: list[list[int]], ind: Individual) -> list[list[int]]:
        routes = [list(r) for r in trucks]
        for k, r in zip(self.pool_units, ind.routes):
            routes[k] = list(r)
        return routes

    def solve(self, deadline: Deadline, start: list[list[int]] | None = None) -> HGSResult:
        """Search until the deadline (or `max_iterations`); `start`: per unit routes to seed the
        population with (a construction), whose cost the result never exceeds."""
        t0 = time.perf_counter()
        prob, p = self.prob, self.params
        self._spent, self._made = [0, 0], [0, 0]
        trucks = _truck_routes(prob, deadline, self.seed)
        given = INF if start is None else prob.total(start)
        if start is not None:  # a truck keeps the start's order where that is cheaper
            for k, u in enumerate(prob.units):
                if not u.pool and u.cost(start[k]) < u.cost(trucks[k]):
                    trucks[k] = list(start[k])
        truck_cost = sum(u.cost(r) for u, r in zip(prob.units, trucks) if not u.pool)
        if not self.pool_units or not prob.pool:
            res = HGSResult(trucks, truck_cost, given)
            res.trace.append((time.perf_counter() - t0, truck_cost))
            return res
        ev = self.ev
        assert ev is not None
        depot = prob.units[self.pool_units[0]].veh.start
        neigh = nearest(prob.tau, prob.pool, p.granular)
        out_of_time = deadline.passed
        ls = LocalSearch(ev, neigh, prob.tau, depot, len(self.pool_units), self.rng, out_of_time, p.swap_star,
                         p.filter_ratio)
        pop = Population(p, self.rng)
        mutate = RuinRecreate(ev, neigh, len(self.pool_units), self.rng)
        best: Individual | None = None
        trace: list[tuple[float, float]] = []

        def offer(routes: list[list[int]], known: set | None = None) -> Individual | None:
            nonlocal best
            routes = ls.run(routes, known)
            ind = Individual(tuple(tuple(r) for r in routes), ev.total(routes))
            if ind.cost == INF or ind.n_customers != len(prob.pool):
                return None
            pop.add(ind)
            if best is None or ind.cost < best.cost - 1e-9:
                best = ind
                trace.append((time.perf_counter() - t0, ind.cost + truck_cost))
            return ind

        start_work = 0
        if start is not None:
            pool_routes = [list(start[k]) for k in self.pool_units if start[k]]
            sc = ev.total(pool_routes)
            if sc < INF:
                best = Individual(tuple(tuple(r) for r in pool_routes), sc)
                trace.append((time.perf_counter() - t0, sc + truck_cost))
                before_runs = ev.dp_runs
                offer(pool_routes)
                start_work = ev.dp_runs - before_runs
        budget = self.init_work(start_work)
        maker = TourMaker(prob, self.rng, p.random_share)

        def populate() -> None:
            made = tries = 0
            began = ev.dp_runs
            while made < p.initial and tries < 4 * p.initial and not out_of_time():
                # at scale an individual from a giant tour costs much education: stop when the next
                # would not fit the initial work (the main loop then grows the population)
                spent = ev.dp_runs - began
                if spent >= budget or (tries and spent / tries > budget - spent):
                    break
                tries += 1
                routes = split(maker.tour(), ev, len(self.pool_units), out_of_time)
                if routes is not None and offer(routes) is not None:
                    made += 1

        populate()
        it = restarts = stall = 0
        while not deadline.passed() and (p.max_iterations is None or it < p.max_iterations):
            if not len(pop):
                populate()
                if not len(pop):
                    break
            it += 1
            before = best.cost if best is not None else INF
            began = ev.dp_runs
            if len(pop) >= 2 and self.rng.random() < self._crossover_probability():
                a, b = pop.tournament(), pop.tournament()
                child = ordered_crossover(a.giant_tour, b.giant_tour, self.rng)
                routes = split(child, ev, len(self.pool_units), out_of_time)
                if routes is not None:
                    offer(routes)
                self._spent[0] += ev.dp_runs - began
                self._made[0] += 1
            else:
                a = pop.tournament()
                routes = mutate.apply(a.routes)
                if routes is not None:
                    offer(routes, set(a.routes))
                self._spent[1] += ev.dp_runs - began
                self._made[1] += 1
            stall = 0 if best is not None and best.cost < before - 1e-9 else stall + 1
            if stall >= p.restart_after:
                restarts += 1
                stall = 0
                pop.clear()
                populate()
        if best is None:
            return HGSResult(None, INF, given, it, restarts, ev.calls, ev.dp_runs, trace)
        routes = self._assemble(trucks, best)
        return HGSResult(routes, best.cost + truck_cost, given, it, restarts, ev.calls, ev.dp_runs, trace)
