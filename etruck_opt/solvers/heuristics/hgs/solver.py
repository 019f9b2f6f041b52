"""The hybrid genetic search main loop: an initial population (the construction and random giant
tours, split and educated), then offspring by tournament + ordered crossover + split (or, for a
share of them, ruin and recreate of one parent: cheap at scale) + education,
survivor selection by cost and diversity, restarts after a stall; the best feasible solution is
kept throughout (anytime) and returned at the deadline or after `max_iterations` offspring."""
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
        self._spent = [0.0, 0.0]  # seconds spent on crossover / ruin-and-recreate offspring
        self._made = [0, 0]

    def _crossover_probability(self, adaptive: bool) -> float:
        """The chance that the next offspring comes from crossover: `crossover_share` of the
        offspring, or (when time bounds the run) of the time, by the mean time of each kind so far."""
        share = self.params.crossover_share
        if not adaptive or min(self._made) == 0 or share <= 0.0 or share >= 1.0:
            return share
        tx, tm = self._spent[0] / self._made[0], self._spent[1] / self._made[1]
        return share * tm / max(1e-12, share * tm + (1.0 - share) * tx)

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
        self._spent, self._made = [0.0, 0.0], [0, 0]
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

        if start is not None:
            pool_routes = [list(start[k]) for k in self.pool_units if start[k]]
            sc = ev.total(pool_routes)
            if sc < INF:
                best = Individual(tuple(tuple(r) for r in pool_routes), sc)
                trace.append((time.perf_counter() - t0, sc + truck_cost))
                offer(pool_routes)

        init_deadline = deadline.share(p.initial_share)
        maker = TourMaker(prob, self.rng, p.random_share)

        adaptive = p.max_iterations is None  # time-dependent choices only when time bounds the run

        def populate() -> None:
            made = tries = 0
            began = time.perf_counter()
            while made < p.initial and tries < 4 * p.initial and not init_deadline.passed():
                # at scale an individual from a giant tour costs much education: stop when the next
                # would not fit the initial share (the main loop then grows the population)
                if adaptive and tries and (time.perf_counter() - began) / tries > init_deadline.left():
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
            began = time.perf_counter()
            if len(pop) >= 2 and self.rng.random() < self._crossover_probability(adaptive):
                a, b = pop.tournament(), pop.tournament()
                child = ordered_crossover(a.giant_tour, b.giant_tour, self.rng)
                routes = split(child, ev, len(self.pool_units), out_of_time)
                if routes is not None:
                    offer(routes)
                self._spent[0] += time.perf_counter() - began
                self._made[0] += 1
            else:
                a = pop.tournament()
                routes = mutate.apply(a.routes)
                if routes is not None:
                    offer(routes, set(a.routes))
                self._spent[1] += time.perf_counter() - began
                self._made[1] += 1
            stall = 0 if best is not None and best.cost < before - 1e-9 else stall + 1
            if stall >= p.restart_after:
                restarts += 1
                stall = 0
                pop.clear()
                init_deadline = deadline.share(p.initial_share)
                populate()
        if best is None:
            return HGSResult(None, INF, given, it, restarts, ev.calls, ev.dp_runs, trace)
        routes = self._assemble(trucks, best)
        return HGSResult(routes, best.cost + truck_cost, given, it, restarts, ev.calls, ev.dp_runs, trace)
