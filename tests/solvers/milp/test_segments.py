"""The segment formulation of a flexible truck (`solvers.milp.segments`): its bounds are valid
lower bounds of the arc model, its plans are the arc model's optima and agree with the simulator.
The references are the arc model alone (formulation "disagg"), solved to optimality."""
import math

import pytest

from etruck_opt.solvers import solve_instance
from tests.solvers.milp.builders import assert_agrees
from tests.solvers.milp.far_chargers import CASES, cluster, reference, strip, truck_spec


@pytest.mark.parametrize("make,args", CASES)
def test_segment_plan_is_the_arc_model_optimum(make, args):
    inst = make(*args)
    ref = reference(inst)
    plan = solve_instance(inst, "milp", time_limit=60, mip_gap=1e-6)
    assert plan.status == "optimal"
    assert plan.objective == pytest.approx(ref.objective, rel=1e-5)
    assert plan.bound <= ref.objective * (1 + 1e-6) + 1e-6
    assert plan.predicted_totals()["charging_sessions"] == ref.predicted_totals()["charging_sessions"]
    assert_agrees(inst, plan)


@pytest.mark.parametrize("make,args", [(cluster, (5, 7, 210.0)), (strip, (3,))])
def test_every_charge_class_bounds_the_optimum(make, args):
    """Exactly m charges for m = k_min, k_min + 1 and at least k_min + 2 (the tail) hold every
    route: the least class optimum may not exceed the arc optimum (and equals it: the class of the
    optimum is exact), and an exact class's route, re-solved in the arc model with its order
    fixed (free to charge less often), is never below the optimum."""
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.segments import SegmentModel
    from etruck_opt.solvers.milp.types import Settings

    inst = make(*args)
    opt = reference(inst).objective
    ctx, spec, k_min = truck_spec(inst)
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
    from etruck_opt.solvers.milp.segments import SegmentModel
    from etruck_opt.solvers.milp.types import Settings

    inst = strip(3)
    ref = reference(inst)
    assert ref.predicted_totals()["charging_sessions"] == 2
    ctx, spec, _ = truck_spec(inst)
    seg = SegmentModel(ctx, spec, 1, Settings(mip_gap=1e-6), k_min=1, tail=True)
    r = seg.run(60, warm=False)
    assert r.status == "optimal"
    assert r.bound <= ref.objective * (1 + 1e-6) + 1e-6
    exact_one = SegmentModel(ctx, spec, 1, Settings(mip_gap=1e-6), k_min=1, tail=False).run(60, warm=False)
    assert exact_one.status == "infeasible" or exact_one.objective >= ref.objective * (1 - 1e-6)


def test_cutoff_reports_no_route_below_it():
    from etruck_opt.solvers.milp.segments import SegmentModel
    from etruck_opt.solvers.milp.types import Settings

    inst = cluster(5, 7, 210.0)
    ctx, spec, k_min = truck_spec(inst)
    def model():
        return SegmentModel(ctx, spec, max(1, k_min), Settings(mip_gap=1e-6), k_min=max(1, k_min), tail=True)

    free = model().run(60, warm=False)
    assert free.status == "optimal"
    cut = model().run(60, warm=False, cutoff=free.objective - 1e-3)
    assert cut.status == "infeasible" or cut.objective >= free.objective - 1e-3


def test_infeasible_flexible_truck_gets_a_reason():
    inst = cluster(0, 7, 170.0)
    plan = solve_instance(inst, "milp", time_limit=30)
    assert plan.status == "infeasible"
    assert "truck T0" in plan.reason and not plan.routes


def test_a_saved_route_is_restored_without_a_solve():
    """solve_segments keeps the best route's values and puts them back after a worse re-solve
    (a time-limited re-solve used to leave a worse route in the model that the plan was built
    from: California 1T20S seed 3 at 120 s reported 61.8 h with a 53.9 h route in hand)."""
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.charge_classes import restore_values, saved_values
    from etruck_opt.solvers.milp.types import Settings

    inst = cluster(5, 7, 210.0)
    ctx, spec, _ = truck_spec(inst)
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
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.charge_classes import warm_start
    from etruck_opt.solvers.milp.segments import SegmentModel
    from etruck_opt.solvers.milp.types import Settings

    inst = make(*args)
    ref = reference(inst)
    ctx, spec, _ = truck_spec(inst)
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
