"""The segment formulation of a flexible truck (`solvers.milp_segments`): its bounds are valid
lower bounds of the arc model, its plans are the arc model's optima and agree with the simulator.
The references are the arc model alone (formulation "disagg"), solved to optimality."""
import functools
import math

import numpy as np
import pytest

from etruck_opt.solvers import solve_instance
from test_milp import assert_agrees, instance, network, truck

CCCV = {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.85}


@functools.lru_cache(maxsize=None)
def _cluster(seed: int, n: int, battery: float):
    """Deliveries over 60 × 60 km, two chargers 75–80 km away (1 kWh/km, 60 km/h), α = 1.2 and
    the reachable-charger rule: California 1T20S in small (every delivery keeps a reserve)."""
    rng = np.random.default_rng(seed)
    pts = {"o": (30.0, 30.0)}
    pts.update({f"d{i}": tuple(rng.uniform(0, 60, 2)) for i in range(n)})
    pts["k0"] = (30.0 + 80.0, 30.0 + rng.uniform(-10, 10))
    pts["k1"] = (30.0 - 75.0, 30.0 + rng.uniform(-10, 10))
    return _instance(pts, n, battery, f"cluster-{seed}")


@functools.lru_cache(maxsize=None)
def _strip(seed: int, n: int = 6, battery: float = 140.0, span: float = 90.0):
    """Deliveries along a 90 km strip, chargers 45 km off it: the optimum charges twice."""
    rng = np.random.default_rng(seed)
    pts = {"o": (0.0, 0.0)}
    pts.update({f"d{i}": (float(rng.uniform(0, span)), float(rng.uniform(-15, 15))) for i in range(n)})
    pts["k0"], pts["k1"] = (span / 3, 45.0), (2 * span / 3, -45.0)
    return _instance(pts, n, battery, f"strip-{seed}")


def _instance(pts: dict, n: int, battery: float, name: str):
    names = list(pts)
    P = np.array([pts[v] for v in names])
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    t = (d / 60.0 + 1e-3 * (d > 0)).tolist()
    chargers = [{"node": k, "ports": 1, "curve": CCCV} for k in ("k0", "k1")]
    dels = [f"d{i}" for i in range(n)]
    return instance(network(names, t, d.tolist()), chargers,
                    [truck("T0", "o", dels, battery=battery, bmin=10.0, order="flexible", end="o")],
                    alpha=1.2, unloading=0.1, require=True, name=name)


@functools.lru_cache(maxsize=None)
def _reference(inst):
    ref = solve_instance(inst, "milp", time_limit=120, mip_gap=1e-6, formulation="disagg")
    assert ref.status == "optimal"
    return ref


def _spec(inst):
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.specs import tour_k_min
    from etruck_opt.solvers.milp.specs import flexible_spec

    ctx = Ctx(inst, Settings(mip_gap=1e-6))
    spec, why = flexible_spec(ctx, 0)
    assert spec is not None, why
    return ctx, spec, tour_k_min(spec)


CASES = [(_cluster, (5, 7, 210.0)), (_cluster, (2, 7, 210.0)), (_cluster, (0, 9, 230.0)), (_strip, (3,))]


@pytest.mark.parametrize("make,args", CASES)
def test_segment_plan_is_the_arc_model_optimum(make, args):
    inst = make(*args)
    ref = _reference(inst)
    plan = solve_instance(inst, "milp", time_limit=60, mip_gap=1e-6)
    assert plan.status == "optimal"
    assert plan.objective == pytest.approx(ref.objective, rel=1e-5)
    assert plan.bound <= ref.objective * (1 + 1e-6) + 1e-6
    assert plan.predicted_totals()["charging_sessions"] == ref.predicted_totals()["charging_sessions"]
    assert_agrees(inst, plan)


@pytest.mark.parametrize("make,args", [(_cluster, (5, 7, 210.0)), (_strip, (3,))])
def test_every_charge_class_bounds_the_optimum(make, args):
    """Exactly m charges for m = k_min, k_min + 1 and at least k_min + 2 (the tail) hold every
    route: the least class optimum may not exceed the arc optimum (and equals it: the class of the
    optimum is exact), and an exact class's route, re-solved in the arc model with its order
    fixed (free to charge less often), is never below the optimum."""
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.segments import SegmentModel

    inst = make(*args)
    opt = _reference(inst).objective
    ctx, spec, k_min = _spec(inst)
    st = Settings(mip_gap=1e-6)
    arc = Model(ctx, [spec], [], st)
    values = []
    for m, tail in [(k_min, False), (k_min + 1, False), (max(1, k_min + 2), True)]:
        seg = SegmentModel(ctx, spec, m, st, k_min=m, tail=tail)
        r = seg.run(60, warm=False)
        if r.status == "infeasible":
            values.append(math.inf)
            continue
        assert r.status == "optimal"
        values.append(r.objective)
        if not tail:
            order = seg.order()
            ra = arc.solve_order({spec.index: list(zip([0] + order, order + [spec.terminal]))}, 30)
            assert ra.status == "optimal"
            assert ra.objective >= opt * (1 - 1e-6) - 1e-6
    assert min(values) <= opt * (1 + 1e-6) + 1e-6
    assert min(values) >= opt * (1 - 1e-6) - 1e-6


def test_tail_bounds_routes_with_more_charges():
    """One explicit charge plus the tail holds every route with ≥ 1 charge; here the optimum
    charges twice, so the tail's relaxed extra charge is what keeps the bound valid."""
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.segments import SegmentModel

    inst = _strip(3)
    ref = _reference(inst)
    assert ref.predicted_totals()["charging_sessions"] == 2
    ctx, spec, _ = _spec(inst)
    seg = SegmentModel(ctx, spec, 1, Settings(mip_gap=1e-6), k_min=1, tail=True)
    r = seg.run(60, warm=False)
    assert r.status == "optimal"
    assert r.bound <= ref.objective * (1 + 1e-6) + 1e-6
    exact_one = SegmentModel(ctx, spec, 1, Settings(mip_gap=1e-6), k_min=1, tail=False).run(60, warm=False)
    assert exact_one.status == "infeasible" or exact_one.objective >= ref.objective * (1 - 1e-6)


def test_cutoff_reports_no_route_below_it():
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.segments import SegmentModel

    inst = _cluster(5, 7, 210.0)
    ctx, spec, k_min = _spec(inst)
    def model():
        return SegmentModel(ctx, spec, max(1, k_min), Settings(mip_gap=1e-6), k_min=max(1, k_min), tail=True)

    free = model().run(60, warm=False)
    assert free.status == "optimal"
    cut = model().run(60, warm=False, cutoff=free.objective - 1e-3)
    assert cut.status == "infeasible" or cut.objective >= free.objective - 1e-3


def test_infeasible_flexible_truck_gets_a_reason():
    inst = _cluster(0, 7, 170.0)
    plan = solve_instance(inst, "milp", time_limit=30)
    assert plan.status == "infeasible"
    assert "truck T0" in plan.reason and not plan.routes


def test_a_saved_route_is_restored_without_a_solve():
    """solve_segments keeps the best route's values and puts them back after a worse re-solve
    (a time-limited re-solve used to leave a worse route in the model that the plan was built
    from: California 1T20S seed 3 at 120 s reported 61.8 h with a 53.9 h route in hand)."""
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.charge_classes import restore_values, saved_values

    inst = _cluster(5, 7, 210.0)
    ctx, spec, _ = _spec(inst)
    arc = Model(ctx, [spec], [], Settings(mip_gap=1e-6))
    dels = [p for p, s in enumerate(spec.stops) if s.kind == "delivery"]
    orders = [dels, dels[::-1]]
    res = []
    for order in orders:
        r = arc.solve_order({spec.index: list(zip([0] + order, order + [spec.terminal]))}, 30)
        assert r.status == "optimal"
        res.append((r.objective, saved_values(arc)))
    assert abs(res[0][0] - res[1][0]) > 1e-6  # two different routes
    restore_values(res[0][1])
    ex = arc.extract()[0]
    assert ex.finish == pytest.approx(res[0][0], abs=1e-6)
    assert [leg.q for leg in ex.legs][:-1] == orders[0]


@pytest.mark.parametrize("make,args", CASES)
def test_the_optimal_route_is_feasible_in_its_charge_class(make, args):
    """The segment model is a relaxation: the arc model's optimal route, with its arcs,
    boundaries and chargers fixed, has a solution in the exact class of its number of charges,
    and its value there is not above the arc model's."""
    from etruck_opt.solvers.milp.charge_classes import warm_start
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.types import Settings
    from etruck_opt.solvers.milp.segments import SegmentModel

    inst = make(*args)
    ref = _reference(inst)
    ctx, spec, _ = _spec(inst)
    pos = {s.node: p for p, s in enumerate(spec.stops) if s.kind == "delivery"}
    order = [pos[inst.network.index[s.node]] for s in ref.routes[0].steps if s.kind == "unload"]
    arc = Model(ctx, [spec], [], Settings(mip_gap=1e-6))
    r = arc.solve_order({spec.index: list(zip([0] + order, order + [spec.terminal]))}, 30)
    assert r.objective == pytest.approx(ref.objective, rel=1e-6)
    legs = arc.extract()[0].legs
    m = sum(leg.option.m for leg in legs)
    seg = SegmentModel(ctx, spec, m, Settings(mip_gap=1e-6), k_min=m, tail=False)
    assert warm_start(seg, legs, 30)
    assert seg.run(30, warm=True).objective <= ref.objective * (1 + 1e-6) + 1e-6
