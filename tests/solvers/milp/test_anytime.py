"""The anytime MILP: incumbents before the MILP, a plan under any time limit, partial fleet plans."""
from __future__ import annotations

import json

import pytest

from tests.helpers import build, charger, follow_plan, instance_dict, shipped, truck


def _fleet_with_a_hopeless_truck() -> dict:
    """Three trucks on a 5-node line; T1's battery cannot drive one hop even full (no plan exists)."""
    trucks = [truck("T0", "n0", ["n3"]), truck("T1", "n0", ["n1"], battery=60.0, min_energy=20.0),
              truck("T2", "n1", ["n4"])]
    return instance_dict(trucks=trucks, uncertainty={"enabled": False})


def test_a_truck_without_a_plan_is_left_out_with_its_reason_and_the_others_are_planned():
    from etruck_opt.solvers import solve_instance

    inst = build(_fleet_with_a_hopeless_truck())
    for method in ("milp", "nn2opt+", "ortools"):
        plan = solve_instance(inst, method, time_limit=10)
        assert plan.status == "partial", (method, plan.status, plan.reason)
        assert [t for t, _ in plan.unplanned] == ["T1"]
        assert "T1" in plan.unplanned[0][1] and "T1" in plan.reason
        assert sorted(r.truck for r in plan.routes) == ["T0", "T2"]
        assert plan.objective is not None and plan.objective > 0


def test_a_partial_plan_round_trips_and_the_simulator_runs_its_trucks(tmp_path):
    from etruck_opt.plan import Plan
    from etruck_opt.policies.planned import follow_saved_plan, instance_to_run
    from etruck_opt.solvers import solve_instance

    inst = build(_fleet_with_a_hopeless_truck())
    plan = solve_instance(inst, "milp", time_limit=10)
    path = tmp_path / "plan.json"
    plan.save(path)
    back = Plan.load(path)
    assert back.status == "partial" and back.unplanned == plan.unplanned
    follower = follow_saved_plan(str(path), inst)
    run = instance_to_run(inst, follower, str(path))
    assert [t.id for t in run.trucks] == ["T0", "T2"]
    sim, fol = follow_plan(run, back)
    assert fol.deviations == 0
    got = sum(m.total_time_h for m in (sim.truck_metrics(i) for i in range(sim.n_trucks)))
    assert got == pytest.approx(back.predicted_totals()["total_time_h"], abs=1e-6)


def test_a_plan_file_with_a_truck_both_planned_and_unplanned_is_refused(tmp_path):
    from etruck_opt.errors import InstanceError
    from etruck_opt.plan import Plan
    from etruck_opt.solvers import solve_instance

    plan = solve_instance(build(_fleet_with_a_hopeless_truck()), "milp", time_limit=10)
    d = plan.to_json()
    d["unplanned"].append({"truck": "T0", "reason": "?"})
    with pytest.raises(InstanceError, match="unplanned"):
        Plan.from_json(json.loads(json.dumps(d)))


def test_no_truck_plannable_is_infeasible_not_partial():
    from etruck_opt.solvers import solve_instance

    inst = build(instance_dict(trucks=[truck("T1", "n0", ["n4"], battery=60.0)], uncertainty={"enabled": False}))
    plan = solve_instance(inst, "milp", time_limit=5)
    assert plan.status == "infeasible" and not plan.routes and plan.unplanned


@pytest.mark.parametrize("name", ["1T20S", "10T3S"])
def test_a_plan_comes_back_under_a_short_time_limit_and_the_simulator_reproduces_it(name):
    """1T20S had no plan at 2 s before the incumbents: the label DP's route is the first plan."""
    from etruck_opt.solvers import solve_instance

    inst = shipped(name)
    plan = solve_instance(inst, "milp", time_limit=1.0)
    assert plan.status in ("optimal", "feasible"), plan.reason
    assert len(plan.routes) == len(inst.trucks)
    if plan.bound is not None:
        assert plan.bound <= plan.objective + 1e-9
    sim, fol = follow_plan(inst, plan)
    assert fol.deviations == 0
    assert all(sim.truck_metrics(i).success for i in range(sim.n_trucks))


def test_incumbents_are_valid_routes_whose_bound_is_below_the_milp_optimum():
    from etruck_opt.solvers.core.deadline import Deadline
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.incumbent import Incumbents, lower_bound
    from etruck_opt.solvers.milp.portfolio import solve_truck
    from etruck_opt.solvers.milp.specs import sequential_spec
    from etruck_opt.solvers.milp.types import Settings

    small = {"battery": 200.0, "min_energy": 10.0}
    inst = build(instance_dict(chargers=[charger("n2", 2)], uncertainty={"enabled": False}, trucks=[
        truck("T0", "n0", ["n3", "n4"], **small), truck("T1", "n0", ["n4"], **small),
        truck("T2", "n4", ["n1", "n0"], **small), truck("T3", "n1", ["n3"], **small)]))
    ctx = Ctx(inst, Settings(time_limit=20))
    builder = Incumbents(ctx, None)
    charged = 0
    for i in range(len(inst.trucks)):
        spec, _ = sequential_spec(ctx, i)
        inc = builder.of(spec, Deadline(5.0))
        assert inc is not None
        _, r = solve_truck(ctx, spec, Settings(time_limit=20), 20.0)
        assert r.status == "optimal"
        lb = lower_bound(ctx, spec)
        assert lb is not None and lb <= r.objective + 1e-9 <= inc.finish + 2e-9
        assert inc.finish <= r.objective * 1.05  # the DP's charging is near the MILP's
        charged += bool(inc.sol.visits)
        for leg in inc.sol.legs:
            for ch in leg.charges:
                assert spec.bmin <= ch.target <= spec.cap + 1e-9 and ch.E >= ch.S
    assert charged  # the instance makes trucks charge: the bound is not the trivial one everywhere


def test_a_truck_that_needs_no_charge_is_proven_by_its_incumbent_without_a_milp():
    from etruck_opt.solvers import solve_instance

    inst = build(instance_dict(trucks=[truck("T0", "n0", ["n1"]), truck("T1", "n4", ["n3"])],
                               uncertainty={"enabled": False}))
    plan = solve_instance(inst, "milp", time_limit=5)
    info = dict(plan.info)
    assert plan.status == "optimal" and info["incumbent_routes"] == 2 and info["solves"] == 0


def test_a_model_that_cannot_be_loaded_in_time_is_not_started():
    from etruck_opt.solvers.milp.arc_model import Model
    from etruck_opt.solvers.milp.builder import LOAD_RATE
    from etruck_opt.solvers.milp.context import Ctx
    from etruck_opt.solvers.milp.specs import flexible_spec
    from etruck_opt.solvers.milp.types import Settings

    inst = shipped("1T20S")
    ctx = Ctx(inst, Settings())
    spec, _ = flexible_spec(ctx, 0)
    model = Model(ctx, [spec], [], Settings())
    rows = len(model.m.c)
    assert LOAD_RATE.seconds(rows) > 0.01
    r = model.run(0.01, warm=False)
    assert r.status == "time_limit" and r.termination == "no time to load the model"


def test_solve_cli_writes_a_partial_plan_and_exits_3(tmp_path):
    from tests.cli.commands import etruck

    src = tmp_path / "fleet.json"
    src.write_text(json.dumps(_fleet_with_a_hopeless_truck()))
    out = tmp_path / "plan.json"
    r = etruck("solve", str(src), "--method", "milp", "--time-limit", "10", "-o", str(out))
    assert r.returncode == 3, r.stderr
    assert "partial" in r.stderr and "unplanned          T1:" in r.stderr
    assert json.loads(out.read_text())["unplanned"][0]["truck"] == "T1"
    s = etruck("simulate", str(src), "--policy", str(out), "--scenarios", "1", "--deterministic")
    assert s.returncode == 0, s.stderr
    assert "partial: 1 truck(s) have no route and are not run (T1)" in s.stderr



def test_a_partial_plan_that_drops_a_planned_trucks_delivery_does_not_keep_its_status(monkeypatch):
    import dataclasses

    from etruck_opt.plan import Step, TruckRoute
    from etruck_opt.solvers import registry, solve_instance

    inst = build(_fleet_with_a_hopeless_truck())
    honest = solve_instance(inst, "milp", time_limit=10)

    def cut(route: TruckRoute) -> TruckRoute:  # T2's last delivery is no longer unloaded
        steps = list(route.steps)
        k = max(i for i, s in enumerate(steps) if s.kind == "unload")
        return TruckRoute(route.truck, tuple(steps[:k]) + (Step("drive", steps[k].node, 0.0, 1.0, 1.0),))

    bad = dataclasses.replace(honest, routes=tuple(cut(r) if r.truck == "T2" else r for r in honest.routes))
    monkeypatch.setitem(registry.METHODS, "fake", lambda i, **kw: bad)
    plan = solve_instance(inst, "fake")
    assert plan.status == "infeasible" and "deliveries of planned trucks unserved (n4)" in plan.reason
    assert solve_instance(inst, "milp", time_limit=10).status == "partial"  # T1's own deliveries may be left


def test_late_trucks_left_out_are_offered_back_when_the_others_leave_room(monkeypatch):
    """A at a one-port station first, then B, then C: with all three both B and C finish late; with
    B left out C is in time, so only B may be left out (dropping every late truck at once lost C)."""
    from types import SimpleNamespace as NS

    from etruck_opt.solvers.core.deadline import Deadline
    from etruck_opt.solvers.milp import late as late_trucks

    def replay(ctx, kept, acts_by):  # FCFS at one port, 10 h charges, arrivals in index order
        t, out = 0.0, {}
        for s in sorted(kept, key=lambda s: s.index):
            t += 10.0
            out[s.index] = [NS(time_h=t)]
        return out

    monkeypatch.setattr(late_trucks, "fleet_replay", replay)
    ctx = NS(inst=NS(trucks=[NS(id="A"), NS(id="B"), NS(id="C")]))
    specs = [NS(index=0, t0=0.0, horizon=100.0, max_finish=None), NS(index=1, t0=0.0, horizon=19.0, max_finish=None),
             NS(index=2, t0=0.0, horizon=25.0, max_finish=None)]
    steps, late = late_trucks.replay_in_time(ctx, specs, {}, Deadline(10.0))
    assert sorted(late) == [1] and "truck B" in late[1] and "past max_time_h = 19" in late[1]
    assert sorted(steps) == [0, 2] and steps[2][-1].time_h == 20.0
    _, late = late_trucks.replay_in_time(ctx, specs, {}, Deadline(0.0))  # no time to offer them back
    assert sorted(late) == [1, 2]
