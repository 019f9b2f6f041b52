"""The hybrid genetic search on the exact route cost: the brute-force optimum of tiny pools, never
worse than its start, seeded, within its time limit, and its parts (split, crossover, population)."""
import dataclasses
import itertools
import random
import time

import pytest

from etruck_opt.solvers.core.deadline import Deadline
from etruck_opt.solvers.heuristics import Problem, construct_routes
from etruck_opt.solvers.heuristics.hgs import HGS, HGSParams, Individual, Population
from etruck_opt.solvers.heuristics.hgs.crossover import ordered_crossover
from etruck_opt.solvers.heuristics.hgs.evaluator import RouteEval
from etruck_opt.solvers.heuristics.hgs.split import split
from etruck_opt.solvers.heuristics.route_cost import INF
from tests.helpers import pool_of, random_instance


def _pool(seed, n, max_duration_h=30.0, max_trucks=None):
    return pool_of(random_instance(seed, 1, n, "flexible", noise=False), max_duration_h=max_duration_h,
                   max_trucks=max_trucks)


def _brute_force(prob: Problem) -> float:
    """The cheapest assignment + order of the pool over at most len(pool_units) routes (exact DP cost)."""
    unit = prob.units[prob.pool_units[0]]
    pool = prob.pool
    n, m = len(pool), len(prob.pool_units)
    route = {}
    for mask in range(1, 1 << n):
        members = [pool[i] for i in range(n) if mask >> i & 1]
        route[mask] = min(unit.cost(list(p)) for p in itertools.permutations(members))
    best = {(0, 0): 0.0}
    full = (1 << n) - 1
    out = INF
    for k in range(1, m + 1):
        nxt = {}
        for (mask, _), v in best.items():
            rest = full & ~mask
            low = rest & -rest  # the lowest unserved delivery opens the next route
            sub = rest
            while sub:
                if sub & low and route[sub] < INF:
                    key = (mask | sub, k)
                    val = v + route[sub]
                    if val < nxt.get(key, INF):
                        nxt[key] = val
                sub = (sub - 1) & rest
        out = min(out, nxt.get((full, k), INF))
        best = nxt
    return out


@pytest.mark.parametrize("seed,n,dur,trucks",
                         [(1, 6, 12.0, None), (4, 6, 10.0, 3), (4, 6, 10.0, 2), (3, 6, 30.0, None)])
def test_the_search_finds_the_brute_force_optimum_of_a_tiny_pool(seed, n, dur, trucks):
    prob = Problem(_pool(seed, n, dur, trucks))
    opt = _brute_force(prob)
    assert opt < INF
    res = HGS(prob, HGSParams(max_iterations=150), seed=0).solve(Deadline(20.0), construct_routes(prob)[0])
    assert res.cost == pytest.approx(opt, abs=1e-9)
    assert sorted(c for r in res.routes for c in r) == sorted(prob.pool)


@pytest.mark.parametrize("seed,dur", [(4, 14.0), (3, 30.0)])
def test_never_worse_than_its_start_and_the_same_for_the_same_seed(seed, dur):
    prob = Problem(_pool(seed, 10, dur))
    start, c0, _ = construct_routes(prob)
    assert sum(1 for r in start if r) >= 2  # a pool that needs several routes
    params = HGSParams(max_iterations=15, initial=10)
    a = HGS(prob, params, seed=5).solve(Deadline(30.0), start)
    b = HGS(Problem(_pool(seed, 10, dur)), params, seed=5).solve(Deadline(30.0), start)
    assert a.start_cost == pytest.approx(c0) and a.cost <= c0 + 1e-9
    assert a.routes == b.routes and a.cost == b.cost
    assert prob.total(a.routes) == pytest.approx(a.cost)


def test_the_time_limit_is_kept():
    prob = Problem(_pool(10, 25, 30.0))
    start = construct_routes(prob)[0]
    t = time.perf_counter()
    res = HGS(prob, seed=0).solve(Deadline(0.6), start)
    assert time.perf_counter() - t < 0.6 + 0.3
    assert res.routes is not None and res.cost <= res.start_cost + 1e-9


def test_the_deadline_only_cuts_the_trajectory():
    """Nothing in the search is paced by the clock: a run stopped by its deadline after k offspring
    found what a run of k offspring without a deadline finds, in the same order (its last
    offspring may have been cut mid-education), so a longer time limit never ends worse."""
    prob = Problem(_pool(10, 25, 30.0))
    start = construct_routes(prob)[0]
    params = HGSParams(initial=10)
    timed = HGS(prob, params, seed=3).solve(Deadline(5.0), start)
    assert timed.iterations >= 5
    counted = HGS(Problem(_pool(10, 25, 30.0)), dataclasses.replace(params, max_iterations=timed.iterations),
                  seed=3).solve(Deadline(120.0), start)
    a, b = [c for _, c in timed.trace], [c for _, c in counted.trace]
    assert a[:-1] == b[:len(a) - 1]
    assert counted.cost <= timed.cost + 1e-9


def test_a_resumed_search_goes_on_where_it_stopped():
    """solve for k offspring then resume to 2k follows the trajectory of one 2k run (the same bests
    in the same order, the same plan, the same work): the population and counters carry over,
    nothing restarts."""
    prob = Problem(_pool(10, 25, 30.0))
    start = construct_routes(prob)[0]
    params = HGSParams(initial=10)
    one = HGS(prob, dataclasses.replace(params, max_iterations=60), seed=3).solve(Deadline(120.0), start)
    split_run = HGS(Problem(_pool(10, 25, 30.0)), dataclasses.replace(params, max_iterations=30), seed=3)
    first = split_run.solve(Deadline(120.0), start)
    assert first.iterations == 30
    second = split_run.resume(Deadline(120.0), max_iterations=60)
    assert second.iterations == 60
    assert [c for _, c in second.trace] == [c for _, c in one.trace]
    assert second.cost == one.cost and second.routes == one.routes
    # the same work, route-cost call for call: the same offspring were made and educated
    assert (second.evaluations, second.dp_runs, second.restarts) == (one.evaluations, one.dp_runs, one.restarts)
    assert second.cost <= first.cost


def test_resume_takes_routes_found_elsewhere_and_needs_a_solve_first():
    prob = Problem(_pool(10, 12, 30.0))
    start = construct_routes(prob)[0]
    search = HGS(prob, HGSParams(initial=4, max_iterations=2), seed=1)
    with pytest.raises(RuntimeError):
        search.resume(Deadline(5.0))
    search.solve(Deadline(30.0), start)
    better = HGS(Problem(_pool(10, 12, 30.0)), HGSParams(max_iterations=300), seed=7).solve(Deadline(60.0), start)
    got = search.resume(Deadline(30.0), better.routes, max_iterations=2)
    assert got.cost <= better.cost + 1e-9  # the offered routes are educated and kept


def test_split_is_the_best_cut_of_the_tour():
    prob = Problem(_pool(6, 7, 12.0))
    ev = RouteEval(prob.units[prob.pool_units[0]])
    tour = list(prob.pool)
    got = split(tour, ev, len(prob.pool_units))
    best = INF
    for cuts in itertools.product((0, 1), repeat=len(tour) - 1):
        routes, cur = [], [tour[0]]
        for c, cut in zip(tour[1:], cuts):
            if cut:
                routes.append(cur)
                cur = []
            cur.append(c)
        routes.append(cur)
        if len(routes) <= len(prob.pool_units):
            best = min(best, ev.total(routes))
    assert ev.total(got) == pytest.approx(best, abs=1e-12)
    assert split(tour, ev, 1) is None or ev.total(split(tour, ev, 1)) >= best - 1e-12


def test_ordered_crossover_is_a_permutation_keeping_a_slice_of_the_first_parent():
    rng = random.Random(0)
    for _ in range(50):
        a = list(range(12))
        b = a[:]
        rng.shuffle(a)
        rng.shuffle(b)
        child = ordered_crossover(a, b, rng)
        assert sorted(child) == sorted(a)
        n = len(a)

        def is_ox(i, j):
            if child[i:j] != a[i:j]:
                return False
            rest = [child[(j + k) % n] for k in range(n - (j - i))]
            want = [c for c in (b[(j + k) % n] for k in range(n)) if c not in set(a[i:j])]
            return rest == want
        assert child == a or any(is_ox(i, j) for i in range(n) for j in range(i + 1, n + 1))


def test_survivor_selection_drops_clones_and_keeps_the_best():
    params = HGSParams(mu=3, lam=2)
    pop = Population(params, random.Random(0))
    inds = [Individual(((1, 2), (3,)), 5.0), Individual(((3,), (1, 2)), 5.0), Individual(((1, 3, 2),), 4.0),
            Individual(((2, 1), (3,)), 6.0), Individual(((1,), (2,), (3,)), 7.0)]
    for ind in inds:
        pop.add(ind)
    assert len(pop) == 3
    assert pop.best().cost == 4.0
    assert len({m.key() for m in pop.members}) == 3
    assert inds[0].distance(inds[1]) == 0.0 and inds[0].distance(inds[2]) > 0.0


def test_the_search_bound_is_below_the_exact_cost_and_above_the_plain_bound():
    prob = Problem(_pool(10, 25, 30.0))
    unit = prob.units[prob.pool_units[0]]
    ev = RouteEval(unit)
    rng = random.Random(1)
    feasible = 0
    for _ in range(150):
        seq = rng.sample(prob.pool, rng.randint(1, 9))
        c = ev.cost(seq)
        assert unit.lb(seq) - 1e-9 <= ev.lb(seq) <= c + 1e-9
        feasible += c < INF
    assert feasible > 20
