"""The pool MILP's bounds that need no finished column generation (`relaxed.entry_bound`,
`relaxed.walk_bound`), the fleet row's cap (`driver._routes_at_most`) and the relaxation's trip step
(`Relaxation.hop`), each against brute force or the definition on tiny pools."""
from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from etruck_opt.solvers.heuristics import Problem
from etruck_opt.solvers.milp.pool import driver
from etruck_opt.solvers.milp.pool.relaxed import INF, Relaxation, duals, entry_bound, subset_bounds, walk_bound
from tests.solvers.milp.pool.test_pool_milp import _brute_force, _partitions, _tiny


def _relaxation(inst, grid: int = 200):
    """The pool's problem and its relaxation, as the driver builds them."""
    prob = Problem(inst)
    v = prob.units[prob.pool_units[0]].veh
    rel = Relaxation(prob.fleet, v.battery_kwh, v.min_energy_kwh, v.start, v.end, v.max_duration_h, 2, grid=grid)
    return prob, v, rel


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_entry_bound_is_below_the_optimum(seed):
    inst = _tiny(seed, stops=5)
    prob, _, rel = _relaxation(inst)
    service = sum(prob.fleet.unload[d] for d in prob.pool)
    brute = _brute_force(inst) - service
    bound = entry_bound(rel, list(prob.pool))
    assert 0.0 < bound <= brute + 1e-9
    # one delivery: exactly the way out and back; two: below both orders of their one route
    unit = prob.exact_units[prob.pool_units[0]]
    for a in prob.pool:
        assert entry_bound(rel, [a]) == pytest.approx(rel.t_min(rel.start, a) + rel.t_min(a, rel.end))
        for b in prob.pool:
            if a < b:
                assert entry_bound(rel, [a, b]) <= min(unit.cost([a, b]), unit.cost([b, a])) + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_walk_bound_is_below_every_routes_reduced_cost(seed):
    """For random duals, the walk bound never exceeds the least reduced cost over every column of the
    exhaustive labelling (every subset with its relaxed cost)."""
    inst = _tiny(seed, stops=6)
    prob, v, rel = _relaxation(inst)
    dels = list(prob.pool)
    unload = prob.fleet.unload
    every = subset_bounds(rel, dels, unload, v.initial_kwh, time.perf_counter() + 60)
    assert every.complete and len(every.masks)
    rng = np.random.default_rng(seed)
    bits = ((every.masks[:, None] >> np.arange(len(dels))[None, :]) & 1).astype(float)
    for _ in range(5):
        pi, mu = rng.uniform(0.0, 4.0, len(dels)), -rng.uniform(0.0, 1.0)
        rc = every.cost - bits @ pi - mu
        lb = walk_bound(rel, dels, unload, v.initial_kwh, duals(rel, dels, unload, pi, mu, 0.0))
        assert lb <= rc.min() + 1e-9
    # with no duals the best walk is the shortest way out and back: the bound is no lower than that
    zero = walk_bound(rel, dels, unload, v.initial_kwh, duals(rel, dels, unload, np.zeros(len(dels)), 0.0, 0.0))
    out_and_back = min(rel.t_min(rel.start, d) + rel.t_min(d, rel.end) for d in dels)
    assert out_and_back - 1e-9 <= zero <= every.cost.min() + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_no_plan_within_the_upper_bound_needs_more_routes_than_the_cap(seed):
    inst = _tiny(seed, stops=5, max_trucks=None)
    prob, _, rel = _relaxation(inst)
    unit = prob.exact_units[prob.pool_units[0]]
    dels = list(prob.pool)
    best: dict[frozenset, float] = {}
    plans = []
    for part in _partitions(dels):
        cost = 0.0
        for block in part:
            key = frozenset(block)
            if key not in best:
                best[key] = min(unit.cost(list(p)) for p in itertools.permutations(block))
            cost += best[key]
        plans.append((cost, len(part)))
    optimum = min(c for c, _ in plans)
    ub = optimum * 1.3  # a heuristic's plan somewhat worse than the optimum
    cap = driver._routes_at_most(rel, dels, ub, len(dels))
    assert all(k <= cap for c, k in plans if c <= ub + 1e-9)
    singles = sum(best[frozenset([d])] for d in dels)  # one route a delivery: that many routes, within its cost
    assert driver._routes_at_most(rel, dels, singles, len(dels)) == len(dels)
    assert driver._routes_at_most(rel, dels, INF, 7) == 7  # nothing known: the fleet row as it was


def test_a_trip_step_relaxes_the_energy_by_at_most_one_level():
    """`hop` gives every arrival level a cost no higher than any departure that truly arrives with at least
    that level (a relaxation), and no lower than a departure arriving one grid level short (tight)."""
    inst = _tiny(0, stops=3)
    _, _, rel = _relaxation(inst, grid=60)
    rng = np.random.default_rng(5)
    levels = np.linspace(0.0, rel.cap, rel.G + 1)
    for _ in range(40):
        u, w = rng.choice(len(rel.E), size=2, replace=False)
        if not rel._ok(u, w):
            continue
        F = np.sort(rng.uniform(0.0, 5.0, size=(3, rel.G + 1)), axis=1)
        out = rel.hop(F, u, w)
        e, t = float(rel.E[u, w]), float(rel.T[u, w])
        for j in range(rel.G + 1):
            arrive = max(levels[j], levels[rel.jb]) if rel.jb <= rel.G else math.inf
            ok = levels - e >= arrive - 1e-9
            if ok.any():
                assert np.all(out[:, j] <= F[:, ok].min(axis=1) + t + 1e-12)
            if j >= rel.jb:
                near = levels - e >= arrive - rel.delta - 1e-9
                want = F[:, near].min(axis=1) + t if near.any() else np.full(3, math.inf)
                assert np.all(out[:, j] >= want - 1e-12)


def _least_by_paths(rel, W, u, v):
    """The definition: the least W over the direct arc and every way through one or two distinct chargers
    other than u and v, each leg an arc whose time and energy are both known (0 to an open end or to
    itself)."""
    if v is None or u == v:
        return 0.0
    W = np.where(np.isfinite(rel.T) & np.isfinite(rel.E), W, INF)  # every leg a known arc
    best = float(W[u, v])
    cn = [c for c in rel.cn if c not in (u, v)]
    if rel.K >= 1:
        best = min([best] + [float(W[u, c] + W[c, v]) for c in cn])
    if rel.K >= 2:
        best = min([best] + [float(W[u, a] + W[a, b] + W[b, v]) for a in cn for b in cn if a != b])
    return best


@pytest.mark.parametrize("seed", [0, 1])
def test_least_times_and_energies_for_all_pairs_at_once(seed):
    """`Relaxation.times` / `energies` equal the path-by-path definition on every pair of a tiny pool's
    network (an open end gives 0), and the scalar `t_min` / `e_min` agree with them."""
    inst = _tiny(seed, stops=5)
    _, _, rel = _relaxation(inst)
    nodes = list(range(len(rel.T)))
    # arcs missing at random (time, energy or both), so that some pairs need one or two chargers
    rng = np.random.default_rng(seed)
    rel.T, rel.E = rel.T.copy(), rel.E.copy()
    gone = rng.random(rel.T.shape) < 0.5
    rel.T[gone & (rng.random(rel.T.shape) < 0.8)] = np.nan
    rel.E[gone & (rng.random(rel.T.shape) < 0.8)] = INF
    for c in rel.cn:  # the chargers stay linked to each other
        for c2 in rel.cn:
            rel.T[c, c2], rel.E[c, c2] = inst.network.time_h[c, c2], 1.0
    for W, many, one in ((rel.T, rel.times, rel.t_min), (rel.E, rel.energies, rel.e_min)):
        got = many(nodes, [*nodes, None])
        for i, u in enumerate(nodes):
            for j, v in enumerate([*nodes, None]):
                want = _least_by_paths(rel, W, u, v)
                assert got[i, j] == pytest.approx(want, abs=1e-12), (u, v)
                assert one(u, v) == pytest.approx(want, abs=1e-12)
