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
        self._deadline: Deadline | None = None  # of the search under way (solve, then resume)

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
        self._t0 = time.perf_counter()
        self._deadline = deadline
        prob, p = self.prob, self.params
        self._spent, self._made = [0, 0], [0, 0]
        self._it = self._restarts = self._stall = 0
        trucks = _truck_routes(prob, deadline, self.seed)
        self._given = given = INF if start is None else prob.total(start)
        if start is not None:  # a truck keeps the start's order where that is cheaper
            for k, u in enumerate(prob.units):
                if not u.pool and u.cost(start[k]) < u.cost(trucks[k]):
                    trucks[k] = list(start[k])
        self._trucks = trucks
        self._truck_cost = truck_cost = sum(u.cost(r) for u, r in zip(prob.units, trucks) if not u.pool)
        self._best: Individual | None = None
        self._trace: list[tuple[float, float]] = []
        if not self.pool_units or not prob.pool:
            self._ls = None
            res = HGSResult(trucks, truck_cost, given)
            res.trace.append((time.perf_counter() - self._t0, truck_cost))
            return res
        ev = self.ev
        assert ev is not None
        depot = prob.units[self.pool_units[0]].veh.start
        neigh = nearest(prob.tau, prob.pool, p.granular)
        self._ls = LocalSearch(ev, neigh, prob.tau, depot, len(self.pool_units), self.rng, self._out_of_time,
                               p.swap_star, p.filter_ratio)
        self._pop = Population(p, self.rng)
        self._mutate = RuinRecreate(ev, neigh, len(self.pool_units), self.rng)
        start_work = 0
        if start is not None:
            pool_routes = [list(start[k]) for k in self.pool_units if start[k]]
            sc = ev.total(pool_routes)
            if sc < INF:
                self._best = Individual(tuple(tuple(r) for r in pool_routes), sc)
                self._trace.append((time.perf_counter() - self._t0, sc + truck_cost))
                before_runs = ev.dp_runs
                self._offer(pool_routes)
                start_work = ev.dp_runs - before_runs
        self._budget = self.init_work(start_work)
        self._maker = TourMaker(prob, self.rng, p.random_share)
        self._populate()
        return self._search(p.max_iterations)

    def resume(self, deadline: Deadline, start: list[list[int]] | None = None,
               max_iterations: int | None = None) -> HGSResult:
        """Go on with the population of the last `solve` (or `resume`) until the new deadline, or
        until `max_iterations` offspring in all; `start`: per unit routes offered to it first (found
        elsewhere meanwhile). Without `start`, a run cut and resumed follows the trajectory of one
        run: nothing of the search is lost between the calls."""
        if self._deadline is None:
            raise RuntimeError("resume needs a search begun by solve")
        self._deadline = deadline
        if self._ls is None:  # no pooled deliveries: nothing to search
            return HGSResult(self._trucks, self._truck_cost, self._given, trace=list(self._trace))
        if start is not None:
            pool_routes = [list(start[k]) for k in self.pool_units if start[k]]
            if self.ev is not None and self.ev.total(pool_routes) < INF:
                self._offer(pool_routes)
        return self._search(max_iterations)

    # ------------------------------------------------------------------ the search's steps
    def _out_of_time(self) -> bool:
        return self._deadline is None or self._deadline.passed()

    def _offer(self, routes: list[list[int]], known: set | None = None) -> Individual | None:
        """Educate routes and add them to the population; a new best is kept and traced."""
        ev = self.ev
        assert ev is not None and self._ls is not None
        routes = self._ls.run(routes, known)
        ind = Individual(tuple(tuple(r) for r in routes), ev.total(routes))
        if ind.cost == INF or ind.n_customers != len(self.prob.pool):
            return None
        self._pop.add(ind)
        if self._best is None or ind.cost < self._best.cost - 1e-9:
            self._best = ind
            self._trace.append((time.perf_counter() - self._t0, ind.cost + self._truck_cost))
        return ind

    def _populate(self) -> None:
        """Individuals from giant tours, split and educated, within the initial work."""
        ev, p, budget = self.ev, self.params, self._budget
        assert ev is not None
        made = tries = 0
        began = ev.dp_runs
        while made < p.initial and tries < 4 * p.initial and not self._out_of_time():
            # at scale an individual from a giant tour costs much education: stop when the next
            # would not fit the initial work (the main loop then grows the population)
            spent = ev.dp_runs - began
            if spent >= budget or (tries and spent / tries > budget - spent):
                break
            tries += 1
            routes = split(self._maker.tour(), ev, len(self.pool_units), self._out_of_time)
            if routes is not None and self._offer(routes) is not None:
                made += 1

    def _search(self, max_iterations: int | None) -> HGSResult:
        """Offspring until the deadline or `max_iterations` offspring in all, restarts on a stall."""
        ev, p, pop = self.ev, self.params, self._pop
        assert ev is not None
        while not self._out_of_time() and (max_iterations is None or self._it < max_iterations):
            if not len(pop):
                self._populate()
                if not len(pop):
                    break
            self._it += 1
            best = self._best
            before = best.cost if best is not None else INF
            began = ev.dp_runs
            if len(pop) >= 2 and self.rng.random() < self._crossover_probability():
                a, b = pop.tournament(), pop.tournament()
                child = ordered_crossover(a.giant_tour, b.giant_tour, self.rng)
                routes = split(child, ev, len(self.pool_units), self._out_of_time)
                if routes is not None:
                    self._offer(routes)
                self._spent[0] += ev.dp_runs - began
                self._made[0] += 1
            else:
                a = pop.tournament()
                routes = self._mutate.apply(a.routes)
                if routes is not None:
                    self._offer(routes, set(a.routes))
                self._spent[1] += ev.dp_runs - began
                self._made[1] += 1
            best = self._best
            self._stall = 0 if best is not None and best.cost < before - 1e-9 else self._stall + 1
            if self._stall >= p.restart_after:
                self._restarts += 1
                self._stall = 0
                pop.clear()
                self._populate()
        trace = list(self._trace)
        if self._best is None:
            return HGSResult(None, INF, self._given, self._it, self._restarts, ev.calls, ev.dp_runs, trace)
        routes = self._assemble(self._trucks, self._best)
        return HGSResult(routes, self._best.cost + self._truck_cost, self._given, self._it, self._restarts,
                         ev.calls, ev.dp_runs, trace)
