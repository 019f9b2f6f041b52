"""`etruck simulate`: the table, JSON and trace outputs, fresh instances of a setting, a user policy."""
from __future__ import annotations

import csv
import json
import re

import pytest

from etruck_opt.sim.metrics import METRICS
from tests.cli.commands import etruck, ok

TRACE_HEADER = ["scenario", "time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue"]


def test_simulate_table():
    r = ok(etruck("simulate", "instances/5T3S.json", "--policy", "heuristic", "--scenarios", "3", "--seed", "1"))
    out = r.stdout
    assert "success %" in out
    for name in METRICS:
        if name != "success":
            assert name in out, name
    assert re.search(r"reward\s*│?\s*-?\d+\.\d+ ± \d+\.\d+", out), out


def test_simulate_json():
    r = ok(etruck("simulate", "instances/10T3S.json", "--policy", "random", "--scenarios", "4", "--seed", "2",
                  "--json"))
    d = json.loads(r.stdout)  # exactly one JSON object on stdout
    assert {"summary", "success_rate", "episodes"} <= set(d)
    for name in METRICS:
        assert set(d["summary"][name]) >= {"mean", "std"}, name
    assert len(d["episodes"]) == 4
    assert [e["scenario"] for e in d["episodes"]] == [2, 3, 4, 5]
    assert d["success_rate"] == pytest.approx(d["summary"]["success"]["mean"])
    rewards = [e["reward"] for e in d["episodes"]]
    assert d["summary"]["reward"]["mean"] == pytest.approx(sum(rewards) / 4)
    for e in d["episodes"]:
        assert set(METRICS) <= set(e)
        parts = e["routing_time_h"] + e["charging_time_h"] + e["waiting_time_h"] + e["unloading_time_h"]
        assert e["total_time_h"] == pytest.approx(parts)


def test_simulate_trace_csv(tmp_path):
    trace = tmp_path / "trace.csv"
    r = ok(etruck("simulate", "instances/1T3S.json", "--scenarios", "2", "--trace", str(trace), "--json"))
    rows = list(csv.reader(trace.open()))
    assert rows[0] == TRACE_HEADER
    assert len(rows) > 5
    assert {row[0] for row in rows[1:]} == {"0", "1"}
    events = {row[3] for row in rows[1:]}
    assert {"decide", "depart", "arrive"} <= events
    times = [float(row[1]) for row in rows[1:] if row[0] == "0"]
    assert times == sorted(times)
    assert json.loads(r.stdout)["scenarios"] == 2


def test_simulate_setting_draws_fresh_instances():
    r = ok(etruck("simulate", "--setting", "10T3S", "--scenarios", "3", "--json"))
    d = json.loads(r.stdout)
    assert len(d["episodes"]) == 3
    assert all(e["deliveries"] <= 30 for e in d["episodes"])


def test_simulate_user_policy_by_path():
    r = ok(etruck("simulate", "instances/5T3S.json", "--policy", "policies/nearest_charger.py:NearestCharger",
                  "--json"))
    assert json.loads(r.stdout)["episodes"][0]["deliveries"] > 0


# ---------------------------------------------------------------------------- plans and their instance

@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """Instances A and B (B: another unloading time) as files, and the nn2opt+ plan of A."""
    from etruck_opt.instance import load_instance
    from etruck_opt.solvers import solve_instance
    from tests.helpers import instance_dict, write_json

    d = tmp_path_factory.mktemp("plans")
    a = write_json(d / "A.json", instance_dict())
    b = write_json(d / "B.json", instance_dict(unloading_h=0.4))
    plan_a = d / "plan_of_A.json"
    solve_instance(load_instance(a), "nn2opt+", time_limit=3.0).save(plan_a)
    return a, b, plan_a


def _one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_plan_is_followed_only_on_its_own_instance(plans, capsys):
    from etruck_opt.cli import main

    a, b, plan_a = plans
    assert json.loads(plan_a.read_text())["instance_fingerprint"].startswith("sha256:")
    assert main(["simulate", str(a), "--policy", str(plan_a), "--json"]) == 0
    out = capsys.readouterr()
    assert out.err == "" and json.loads(out.out)["success_rate"] == 1.0
    r = etruck("simulate", str(b), "--policy", str(plan_a), "--json")  # the real CLI: exit 2, one line
    assert r.returncode == 2 and r.stdout == ""
    line = _one_line(r.stderr)
    assert line.startswith(f"{plan_a}: instance_fingerprint: the plan was made for instance 'tiny'")
    assert "--force" in line
    assert main(["simulate", str(b), "--policy", f"plan:{plan_a}"]) == 2
    assert _one_line(capsys.readouterr().err) == line
    assert main(["simulate", str(b), "--policy", str(plan_a), "--json", "--force"]) == 0
    out = capsys.readouterr()
    assert "following it anyway (--force)" in _one_line(out.err)
    assert len(json.loads(out.out)["episodes"]) == 1


def test_the_same_content_elsewhere_is_the_same_instance(plans, tmp_path, capsys):
    from etruck_opt.cli import main

    a, _, plan_a = plans
    copy = tmp_path / "elsewhere" / "copy.json"
    copy.parent.mkdir()
    copy.write_text(a.read_text())
    assert main(["simulate", str(copy), "--policy", str(plan_a)]) == 0
    assert capsys.readouterr().err == ""


def test_an_old_plan_without_fingerprint_is_followed_with_a_warning(plans, tmp_path, capsys):
    from etruck_opt.cli import main

    a, _, plan_a = plans
    d = json.loads(plan_a.read_text())
    del d["instance_fingerprint"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d))
    assert main(["simulate", str(a), "--policy", str(old), "--scenarios", "2", "--json"]) == 0
    assert "instance_fingerprint: missing" in _one_line(capsys.readouterr().err)


def test_evaluate_refuses_a_plan_of_another_instance(plans, tmp_path, capsys):
    from etruck_opt.cli import main

    _, b, plan_a = plans
    out = tmp_path / "r.parquet"
    assert main(["evaluate", "--instances", str(b), "--methods", f"plan:{plan_a}", "-o", str(out)]) == 2
    assert "instance_fingerprint: the plan was made for" in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_planner_without_a_plan_is_said_so(tmp_path, capsys, monkeypatch):
    from etruck_opt.cli import main
    from etruck_opt.plan import Plan
    from etruck_opt.solvers import METHODS
    from tests.helpers import instance_dict, write_json

    monkeypatch.setitem(METHODS, "milp", lambda inst, **kw: Plan("milp", "time_limit", reason="no plan for T0"))
    path = write_json(tmp_path / "tiny.json", instance_dict())
    assert main(["simulate", str(path), "--policy", "milp", "--scenarios", "2", "--json"]) == 0
    line = _one_line(capsys.readouterr().err)
    assert line == ("milp: plan: the planner returned no plan (time_limit: no plan for T0); the results below are "
                    "the follower's fallback decisions, not a plan's")
