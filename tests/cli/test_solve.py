"""`etruck solve`: exit codes (0 plan, 2 refused, 3 no plan), the human routes, JSON routes without
NaN, methods that cannot plan an instance refuse it, `--help` lists the methods."""
from __future__ import annotations

import json
import math

from etruck_opt.cli import main
from etruck_opt.instance import save_instance
from etruck_opt.plan import Plan, Step, TruckRoute
from etruck_opt.solvers import METHODS
from tests.helpers import build, charger, instance_dict, line_network, pool_of, truck, write_json


def one_line(err: str) -> str:
    """The only stderr line (asserting there is exactly one and no traceback)."""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def must_charge(tmp_path):
    """n0 → n4 needs 220 kWh (α 1.2 on top) with a 150 kWh battery: one charge at n2 on the way."""
    d = instance_dict(network=line_network(5, hop_kwh=50.0), chargers=[charger("n2", 1)],
                      trucks=[truck("T0", "n0", ["n4"], battery=150.0, min_energy=10.0)],
                      uncertainty={"enabled": False})
    return write_json(tmp_path / "charge.json", d)


def test_routes_in_human_form_after_the_summary(tmp_path, capsys):
    path = must_charge(tmp_path)
    plan_path = tmp_path / "p.json"
    assert main(["solve", str(path), "--method", "milp", "--time-limit", "10", "-o", str(plan_path)]) == 0
    err = capsys.readouterr().err
    summary, routes = err.split("\n\n", 1)
    assert "status             optimal" in summary and "NaN" not in err
    lines = routes.strip().splitlines()
    assert lines[0].startswith("T0: ") and "starts with 150.0 kWh" in lines[0]
    assert lines[1].split()[:3] == ["drive", "to", "n2"] and "arrive" in lines[1]
    charge = next(x for x in lines if x.split()[0] == "charge")
    assert "at n2" in charge and "+" in charge and "kWh to" in charge and "until" in charge
    assert lines[-1].split()[:3] == ["unload", "at", "n4"]
    # the kWh added is the level reached minus the level on arrival
    steps = Plan.load(plan_path).routes[0].steps
    k = next(i for i, s in enumerate(steps) if s.kind == "charge")
    added = steps[k].energy_after_kwh - steps[k - 1].energy_after_kwh
    assert f"+{added:.1f} kWh to {steps[k].energy_after_kwh:.1f} kWh" in charge


def test_json_has_the_routes_of_the_saved_plan(tmp_path, capsys):
    path = must_charge(tmp_path)
    plan_path = tmp_path / "p.json"
    assert main(["solve", str(path), "--method", "nn2opt+", "--json", "-o", str(plan_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    saved = json.loads(plan_path.read_text())
    assert out["status"] == "feasible" and out["routes"] == saved["routes"]
    assert [s["kind"] for s in out["routes"][0]["steps"]] == ["drive", "charge", "drive", "unload"]
    assert out["instance_fingerprint"] == saved["instance_fingerprint"] != ""


def test_exit_3_when_no_feasible_plan(tmp_path, capsys):
    d = instance_dict(trucks=[truck("T0", "n0", ["n3", "n4"], max_duration_h=1.0)])
    path = write_json(tmp_path / "short.json", d)
    for method in ("milp", "nn2opt", "construct"):
        assert main(["solve", str(path), "--method", method, "--time-limit", "5"]) == 3, method
        err = capsys.readouterr().err
        assert "status             infeasible" in err and "max_duration_h" in err and "Traceback" not in err
    assert main(["solve", str(path), "--method", "milp", "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert (out["status"], out["objective"], out["routes"]) == ("infeasible", None, [])


def test_milp_plans_a_delivery_pool_and_a_method_that_cannot_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    from etruck_opt.solvers import registry

    inst = pool_of(build(instance_dict()))
    path = tmp_path / "pool.json"
    save_instance(inst, path)
    assert main(["solve", str(path), "--method", "milp", "--time-limit", "4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] in ("optimal", "feasible")
    # a plug-in registered with pools=False: exit 2, one line naming the methods that plan a pool
    monkeypatch.setattr(registry, "METHODS", dict(registry.METHODS))
    monkeypatch.setattr(registry, "NO_POOL", set(registry.NO_POOL))
    registry.register_method("assigned-only", lambda inst, **kw: None, pools=False)
    assert main(["solve", str(path), "--method", "assigned-only"]) == 2
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert captured.out == "" and line.startswith(f"{path}: deliveries_pool: ")
    assert "construct" in line and "milp" in line and "ortools" in line and "assigned-only" not in line.split(":")[-1]


def test_json_never_holds_nan(tmp_path, capsys, monkeypatch):
    """A planner's NaN / infinite figures become null; the output is strict JSON."""
    def nan_planner(inst, **kw):
        t = inst.trucks[0]
        steps = tuple(Step("drive", d, 1.0, 100.0, 1.0 + k) for k, d in enumerate(t.deliveries)) + tuple(
            Step("unload", d, 0.2, 100.0, 2.0 + k) for k, d in enumerate(t.deliveries))
        return Plan("nan", "feasible", objective=math.nan, bound=-math.inf, gap=math.inf,
                    routes=(TruckRoute(t.id, steps),), info=(("x", math.nan),))

    monkeypatch.setitem(METHODS, "nan", nan_planner)
    path = write_json(tmp_path / "tiny.json", instance_dict())
    assert main(["solve", str(path), "--method", "nan", "--json"]) == 0

    def no_constant(name):
        raise AssertionError(f"{name} in --json output")

    out = json.loads(capsys.readouterr().out, parse_constant=no_constant)
    assert (out["objective"], out["bound"], out["gap"]) == (None, None, None)


def test_a_plan_that_leaves_deliveries_unserved_is_not_feasible(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(METHODS, "lazy", lambda inst, **kw: Plan("lazy", "optimal", objective=0.0, bound=0.0))
    path = write_json(tmp_path / "tiny.json", instance_dict())
    assert main(["solve", str(path), "--method", "lazy", "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "infeasible" and "leaves 2 deliveries unserved (n3, n4)" in out["reason"]


def test_help_lists_the_methods_and_defaults(capsys):
    assert main(["solve", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "{construct,hgs,milp,nn2opt,nn2opt+,ortools}" in out and "the planner (default: milp)" in out
    assert "(default: 60.0)" in out
