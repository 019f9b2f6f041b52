"""The set-partitioning bound of a flexible truck (`solvers.milp.setpart`): a valid lower bound
of the arc model's optimum on far-charger instances (the references of far_chargers: the
arc model alone, solved to optimality), tight enough to matter, and the integer master over the
fixed pool proves the optimum."""
import numpy as np
import pytest

from tests.solvers.milp.far_chargers import CASES, cluster, reference, route_segments, strip, truck_spec


@pytest.mark.parametrize("make,args", CASES)
def test_lp_bound_is_valid_and_tight(make, args):
    from etruck_opt.solvers.milp.setpart import setpart_bound

    inst = make(*args)
    opt = reference(inst).objective
    ctx, spec, _ = truck_spec(inst)
    r = setpart_bound(ctx, spec, None, 60.0)
    assert r.bound is not None
    assert r.bound <= opt * (1 + 1e-6) + 1e-6
    assert r.bound >= 0.9 * opt  # measured 0.93–1.00 of the optimum on these
    assert r.info["lp_rounds"] >= 1


@pytest.mark.parametrize("make,args", CASES)
def test_integer_master_proves_the_optimum(make, args):
    """With the optimum as incumbent the fixed pool is small; its integer master's optimum is a
    bound that may not exceed the optimum (it is capped there) and closes the gap."""
    from etruck_opt.solvers.milp.setpart import setpart_bound

    inst = make(*args)
    opt = reference(inst).objective
    ctx, spec, _ = truck_spec(inst)
    r = setpart_bound(ctx, spec, opt, 60.0, gap=0.0)
    assert r.bound <= opt * (1 + 1e-9) + 1e-9
    assert r.bound >= opt * (1 - 1e-3)


def test_pool_holds_the_optimal_routes_segments_at_no_more_than_their_cost():
    """Cut the reference route at its charges: each piece is in the pool, and the pool's costs of
    the pieces sum to at most the route's objective (driving + charging + unloading)."""
    from etruck_opt.solvers.milp.setpart.pool import segment_pool

    inst = strip(3)
    ref = reference(inst)
    assert ref.predicted_totals()["charging_sessions"] == 2
    ctx, spec, _ = truck_spec(inst)
    pool = segment_pool(ctx, spec)
    names = inst.network.nodes
    pieces = route_segments(inst, ref, ctx, spec, pool)
    assert len(pieces) == 3
    total = pool.const
    for a, b, s in pieces:
        hit = np.flatnonzero((pool.src == a) & (pool.snk == b) & (pool.S == s))
        assert len(hit) == 1, (a, b, s, names)
        total += float(pool.cost[hit[0]])
    assert total <= ref.objective * (1 + 1e-9) + 1e-9


def test_not_applicable_gives_no_bound():
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.setpart import setpart_bound
    from etruck_opt.solvers.milp.specs import sequential_spec
    from etruck_opt.solvers.milp.types import Settings

    inst = cluster(5, 7, 210.0)
    ctx = Ctx(inst, Settings())
    spec, _ = sequential_spec(ctx, 0)
    r = setpart_bound(ctx, spec, None, 5.0)
    assert r.bound is None and r.info["skipped"] == "not applicable"


def test_solve_uses_it_and_stays_optimal(monkeypatch):
    """Nine deliveries and ≥ 60 s: the driver runs the set-partitioning bound first; the plan is the
    optimum."""
    from etruck_opt.solvers import solve_instance
    from etruck_opt.solvers.milp import charge_classes as milp_classes

    calls = []
    real = milp_classes.setpart_bound

    def spy(*a, **k):
        calls.append(real(*a, **k))
        return calls[-1]

    monkeypatch.setattr(milp_classes, "setpart_bound", spy)
    inst = cluster(0, 9, 230.0)
    ref = reference(inst)
    plan = solve_instance(inst, "milp", time_limit=90, mip_gap=1e-6)
    assert len(calls) == 1 and calls[0].bound is not None
    assert plan.status == "optimal"
    assert plan.objective == pytest.approx(ref.objective, rel=1e-5)
    assert plan.bound <= ref.objective * (1 + 1e-6) + 1e-6


def test_state_cap_gives_no_bound(monkeypatch):
    """Past the cap of DP states (all sources) the pool is not built and no bound is claimed."""
    from etruck_opt.solvers.milp.setpart import bound as milp_setpart
    from etruck_opt.solvers.milp.setpart import setpart_bound

    inst = cluster(5, 7, 210.0)
    ctx, spec, _ = truck_spec(inst)
    monkeypatch.setattr(milp_setpart, "MAX_STATES", 50)
    monkeypatch.setattr(milp_setpart, "STATES_PER_S", 0)
    r = setpart_bound(ctx, spec, None, 5.0)
    assert r.bound is None and r.info["skipped"] == "pool too large"


def _structure(ctx, spec):
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.types import Settings

    model = Model(ctx, [spec], [], Settings(mip_gap=1e-6))

    def structure(allowed):
        r = model.solve_restricted(lambda i, p, q, o: (q, o.chargers) in allowed.get(p, ()), 30.0)
        return r.bound, r.objective

    return structure


@pytest.mark.parametrize("label_cap", [12, 0])
def test_chains_find_the_optimum_from_a_poor_incumbent(monkeypatch, label_cap):
    """From an incumbent 20 % above the optimum the chains below the target are solved (over
    their Pareto orderings, or with label_cap 0 in the arc model held to each chain) and their
    routes re-solved: the route found is the optimum and the bound proves it (valid, ≤ optimum)."""
    from etruck_opt.solvers.milp.setpart import labels, setpart_bound

    monkeypatch.setattr(labels, "MAX_LABEL_DELIVERIES", label_cap)
    inst = cluster(0, 9, 230.0)
    opt = reference(inst).objective
    ctx, spec, _ = truck_spec(inst)
    r = setpart_bound(ctx, spec, 1.2 * opt, 120.0, gap=1e-6, structure=_structure(ctx, spec))
    assert r.value == pytest.approx(opt, rel=1e-5)
    assert opt * (1 - 1e-3) <= r.bound <= opt * (1 + 1e-6) + 1e-6
    assert r.info["evaluated"] >= 1 and r.info["relaxed_opt"] <= opt * (1 + 1e-9)


def test_state_cap_grows_with_the_time(monkeypatch):
    """The cap is the larger of MAX_STATES and STATES_PER_S × the bound's time: a pool over
    MAX_STATES is built when the time allows it."""
    from etruck_opt.solvers.milp.setpart import bound as milp_setpart
    from etruck_opt.solvers.milp.setpart import setpart_bound

    inst = cluster(5, 7, 210.0)
    ctx, spec, _ = truck_spec(inst)
    monkeypatch.setattr(milp_setpart, "MAX_STATES", 50)
    monkeypatch.setattr(milp_setpart, "STATES_PER_S", 10 ** 6)
    r = setpart_bound(ctx, spec, None, 5.0)
    assert r.bound is not None and r.info["states"] > 50
