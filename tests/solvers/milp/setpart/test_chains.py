"""Chains of the set-partitioning pool (`solvers.milp.setpart.chains`) and the exact orderings of one
segment (`solvers.milp.setpart.labels.segment_labels`), each against a brute force on small instances."""
import itertools
import math

import numpy as np
import pytest

from tests.solvers.milp.far_chargers import cluster, reference, route_segments, strip, truck_spec


def _pool(inst):
    from etruck_opt.solvers.milp.setpart.pool import Curves, segment_pool

    ctx, spec, _ = truck_spec(inst)
    return ctx, spec, segment_pool(ctx, spec), Curves(ctx, spec)


def _brute_charge(E, rq, chargers, curves, b0, n=241):
    """min Σ φ_j(L_j) − φ_j(L_{j-1} − E_{j-1}) on a grid of the free levels (J ≤ 3)."""
    grid = np.linspace(curves.bmin, curves.cap, n)
    J = len(E)
    best = math.inf
    for Ls in itertools.product(grid, repeat=J - 1):
        L = (b0,) + Ls
        ok = all(L[j] >= curves.bmin + rq[j] - 1e-12 and L[j] >= L[j - 1] - E[j - 1] - 1e-12 for j in range(1, J))
        if ok:
            v = sum(float(curves.phi(chargers[j - 1], np.array([L[j]]))[0])
                    - float(curves.phi(chargers[j - 1], np.array([L[j - 1] - E[j - 1]]))[0]) for j in range(1, J))
            best = min(best, v)
    return best, (curves.cap - curves.bmin) / (n - 1)


@pytest.mark.parametrize("seed", range(6))
def test_charge_is_the_least_charging_time_of_a_chain(seed):
    """The candidate DP is never above a fine grid search, and within the grid's resolution of it."""
    from etruck_opt.solvers.milp.setpart.chains import charge

    _, spec, _, curves = _pool(strip(3))
    rng = np.random.default_rng(seed)
    J = 3 if seed % 2 else 2
    span = curves.cap - curves.bmin
    E = rng.uniform(0.2, 0.9, J) * span
    rq = np.r_[0.0, rng.uniform(0.1, 0.8, J - 1) * span]
    chargers = [int(c) for c in rng.integers(0, len(curves.pw), J - 1)]
    b0 = spec.b0
    got = charge(E, rq, chargers, curves, b0)
    ref, step = _brute_charge(E, rq, chargers, curves, b0)
    slope = max(max(p.slopes) for p in curves.pw)
    if not math.isfinite(ref):
        assert not math.isfinite(got) or got >= 0
        return
    assert got <= ref + 1e-9
    assert got >= ref - 4 * J * slope * step


def test_chain_dp_finds_the_relaxations_optimum():
    """With no pruning (room ∞) the chain DP's optimum is the least chain of the whole pool, which
    an independent value iteration over (served, place) states also gives; the enumeration below
    a target lists chains in order, each of its cost, the least being the optimum."""
    from etruck_opt.solvers.milp.setpart import chains as milp_chains

    _, _, pool, _ = _pool(cluster(5, 7, 210.0))
    n, nc = len(pool.dels), pool.nc
    full, end = (1 << n) - 1, nc + 1
    red = np.zeros(len(pool))
    ch = milp_chains.build(pool, red, math.inf)
    dist: dict[tuple[int, int], float] = {(0, 0): 0.0}  # Bellman–Ford over (served, place)
    best = math.inf
    for _ in range(4 * (n + nc)):
        changed = False
        for (m, v), d in list(dist.items()):
            for k in np.flatnonzero((pool.src == v) & ((pool.S & m) == 0)):
                m2, w, c = m | int(pool.S[k]), int(pool.snk[k]), d + float(pool.cost[k])
                if w == end:
                    best = min(best, c) if m2 == full else best
                elif c < dist.get((m2, w), math.inf) - 1e-12:
                    dist[(m2, w)] = c
                    changed = True
        if not changed:
            break
    assert ch.best == pytest.approx(best, abs=1e-9)
    chains = milp_chains.below(pool, red, math.inf, ch, ch.best + 0.5)
    assert chains and chains[0][0] == pytest.approx(ch.best, abs=1e-9)
    assert [c for c, _ in chains] == sorted(c for c, _ in chains)
    for c, ks in chains:
        assert c == pytest.approx(float(pool.cost[ks].sum()), abs=1e-9) and c < ch.best + 0.5
        served = [int(pool.S[k]) for k in ks]
        assert sum(served) == full and all(a & b == 0 for a, b in itertools.combinations(served, 2))
        assert pool.src[ks[0]] == 0 and pool.snk[ks[-1]] == end
        assert all(pool.snk[a] == pool.src[b] for a, b in zip(ks, ks[1:]))


def _walk(ctx, spec, u, order, v, to_end, budget):
    """One ordering of a segment walked out: (driving hours, nominal energy, α-requirement) or None."""
    stops = spec.stops
    nodes = [u] + [stops[p].node for p in order] + [v]
    t = sum(float(ctx.time[a, b]) for a, b in zip(nodes, nodes[1:]))
    en = sum(float(ctx.energy[a, b]) for a, b in zip(nodes, nodes[1:]))
    used, req = 0.0, 0.0
    for k, p in enumerate(order):
        used += float(ctx.energy_alpha[nodes[k], nodes[k + 1]])
        st = stops[p]
        last = k == len(order) - 1
        mask = st.mask_lb_last if (last and to_end and st.mask_lb_last is not None) else st.mask_lb
        req = max(req, used + mask)
    used += float(ctx.energy_alpha[nodes[-2], nodes[-1]])
    req = max(req, used + (stops[spec.terminal].mask_lb if to_end else 0.0))
    return (t, en, req) if req <= budget + 1e-12 else None


@pytest.mark.parametrize("src_is_start", [True, False])
def test_segment_labels_are_the_pareto_orderings(src_is_start):
    """Every feasible ordering of a segment is dominated by a label, and every label is an ordering."""
    from etruck_opt.solvers.milp.setpart.labels import segment_labels

    ctx, spec, pool, _ = _pool(cluster(5, 7, 210.0))
    pick = ((pool.src == 0) & (pool.snk == 1)) if src_is_start else ((pool.src == 1) & (pool.snk == pool.nc + 1))
    k = np.flatnonzero(pick)[np.argmax(np.bitwise_count(pool.S[pick]))]
    a, b, S = int(pool.src[k]), int(pool.snk[k]), int(pool.S[k])
    rows, orders = segment_labels(ctx, spec, pool, (a, b, S))
    members = [pool.dels[i] for i in range(len(pool.dels)) if (S >> i) & 1]
    u = spec.stops[0].node if a == 0 else int(ctx.charger_nodes[a - 1])
    to_end = b == pool.nc + 1
    v = spec.stops[spec.terminal].node if to_end else int(ctx.charger_nodes[b - 1])
    budget = (spec.b0 if a == 0 else spec.cap) - spec.bmin
    walks = {perm: _walk(ctx, spec, u, perm, v, to_end, budget) for perm in itertools.permutations(members)}
    feasible = {k: w for k, w in walks.items() if w is not None}
    assert feasible and len(rows) == len(orders) >= 1
    for w in feasible.values():
        assert any(all(r[d] <= w[d] + 1e-9 for d in range(3)) for r in rows)
    for r, o in zip(rows, orders):
        assert o in feasible and np.allclose(r, feasible[o], atol=1e-9)


def test_exact_is_the_least_label_combination():
    from etruck_opt.solvers.milp.setpart.chains import charge, exact

    _, spec, _, curves = _pool(strip(3))
    rng = np.random.default_rng(4)
    span = curves.cap - curves.bmin
    labels = [np.c_[rng.uniform(1, 3, 4), rng.uniform(0.2, 0.7, 4) * span, rng.uniform(0.1, 0.6, 4) * span]
              for _ in range(3)]
    labels[0][:, 2] = 0.0
    chargers = [0, 1]
    brute, arg = math.inf, None
    for pick in itertools.product(range(4), repeat=3):
        rows = np.array([labels[j][i] for j, i in enumerate(pick)])
        v = rows[:, 0].sum() + charge(rows[:, 1], rows[:, 2], chargers, curves, spec.b0)
        if v < brute:
            brute, arg = v, list(pick)
    got, pick = exact(labels, chargers, curves, spec.b0, math.inf)
    assert got == pytest.approx(brute, abs=1e-9) and pick == arg
    assert exact(labels, chargers, curves, spec.b0, brute - 1e-6) == (brute - 1e-6, None)


def test_held_to_the_optimal_routes_chain_the_arc_model_finds_the_optimum():
    """`allowed_arcs` of the reference route's chain and `Model.solve_restricted`: the restricted arc
    model's optimum is the reference optimum; the chain's exact cost over Pareto orderings
    (driving + charging + the route's constant) is at most it and its coupled bound below that."""
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.setpart import chains as milp_chains
    from etruck_opt.solvers.milp.setpart.labels import allowed_arcs, segment_labels
    from etruck_opt.solvers.milp.types import Settings

    inst = strip(3)
    ref = reference(inst)
    ctx, spec, pool, curves = _pool(inst)
    segs = route_segments(inst, ref, ctx, spec, pool)
    allowed = allowed_arcs(spec, pool, segs)
    model = Model(ctx, [spec], [], Settings(mip_gap=1e-6))
    r = model.solve_restricted(lambda i, p, q, o: (q, o.chargers) in allowed.get(p, ()), 60.0)
    assert r.status == "optimal"
    assert r.objective == pytest.approx(ref.objective, rel=1e-6)
    labs = [segment_labels(ctx, spec, pool, sg) for sg in segs]
    got, pick = milp_chains.exact([lab[0] for lab in labs], [sg[1] - 1 for sg in segs[:-1]], curves, spec.b0,
                                  math.inf)
    assert got + pool.const <= ref.objective * (1 + 1e-6) + 1e-6
    ks = [int(np.flatnonzero((pool.src == a) & (pool.snk == b) & (pool.S == s))[0]) for a, b, s in segs]
    assert milp_chains.coupled(pool, ks, curves, spec.b0) <= got + 1e-9
