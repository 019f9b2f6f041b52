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
