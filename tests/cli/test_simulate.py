"""End to end, one test per `etruck` verb, run as a user would (fresh interpreter each time)."""
from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys

import pytest
from helpers import CALIFORNIA, EVRPNL, ROOT

from etruck_opt.sim.metrics import METRICS

TRACE_HEADER = ["scenario", "time_h", "truck", "event", "node", "energy_kwh", "status", "ports_in_use", "queue"]


def etruck(*args: str, timeout: float = 300, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "etruck_opt.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def ok(r: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    return r


# ---------------------------------------------------------------- generate

def test_generate_validate_and_reproducible(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    ok(etruck("generate", "--setting", "5T3S", "--seed", "4", "-o", str(a)))
    ok(etruck("generate", "--setting", "5T3S", "--seed", "4", "-o", str(b)))
    assert a.read_bytes() == b.read_bytes()  # same seed ⇒ identical file
    r = ok(etruck("validate", str(a)))
    assert "ok" in r.stdout and "5 trucks" in r.stdout
    d = json.loads(a.read_text())
    assert d["network"] == {"synthetic": {"seed": 0}}
    assert len(d["trucks"]) == 5 and all(len(t["deliveries"]) == 3 for t in d["trucks"])
    assert all(t["order"] == "sequential" and t["end"] is None for t in d["trucks"])
    assert all(c["curve"] == {"type": "cccv", "peak_kw": 50.0, "floor_kw": 25.0, "efficiency": 0.85}
               for c in d["chargers"])
    c = tmp_path / "c.json"
    ok(etruck("generate", "--setting", "5T3S", "--seed", "5", "-o", str(c)))
    assert c.read_bytes() != a.read_bytes()


def test_generate_1T20S_is_flexible_round_trip(tmp_path):
    out = tmp_path / "evrp.json"
    ok(etruck("generate", "--setting", "1T20S", "--seed", "2", "-o", str(out)))
    d = json.loads(out.read_text())
    (t,) = d["trucks"]
    assert t["order"] == "flexible" and t["end"] == t["start"]
    assert len(t["deliveries"]) == 20 and len(set(t["deliveries"])) == 20
    assert d["unloading_h"] == pytest.approx(0.1)
    ok(etruck("validate", str(out)))


def test_generate_explicit_options_and_network_file(tmp_path):
    out = tmp_path / "sub" / "x.json"
    ok(etruck("generate", "--network", str(ROOT / "instances" / "synthetic_network.json"), "--trucks", "3",
              "--stops", "2", "--mode", "flexible", "--deterministic", "--seed", "1", "-o", str(out)))
    d = json.loads(out.read_text())
    assert d["uncertainty"]["enabled"] is False
    ref = d["network"]["path"]
    assert not ref.startswith("/")
    assert (out.parent / ref).resolve() == (ROOT / "instances" / "synthetic_network.json").resolve()
    assert all(t["order"] == "flexible" for t in d["trucks"])
    ok(etruck("validate", str(out)))


@pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data absent")
def test_generate_on_california(tmp_path):
    out = tmp_path / "cal.json"
    ok(etruck("generate", "--network", str(CALIFORNIA), "--setting", "10T3S", "-o", str(out)))
    r = ok(etruck("validate", str(out)))
    assert "258 nodes" in r.stdout and "25 chargers" in r.stdout
    ok(etruck("simulate", str(out), "--scenarios", "2", "--json"))


# ---------------------------------------------------------------- validate

def test_validate_shipped_instances():
    for name in ("1T3S", "10T3S", "1T20S"):
        r = ok(etruck("validate", f"instances/{name}.json"))
        assert r.stdout.startswith(f"instances/{name}.json: ok")


# ---------------------------------------------------------------- import

@pytest.mark.skipif(not (EVRPNL / "tc0c10s2cf1.xml").is_file(), reason="E-VRP-NL benchmark absent")
def test_import_evrpnl(tmp_path):
    out = tmp_path / "ev.json"
    ok(etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,5,9,7", "--mode", "sequential",
              "-o", str(out)))
    ok(etruck("validate", str(out)))
    d = json.loads(out.read_text())
    (t,) = d["trucks"]
    assert t["deliveries"] == ["2", "5", "9", "7"]
    assert t["start"] == t["end"]
    assert t["max_duration_h"] is not None and t["max_duration_h"] > 0
    assert all(c["curve"]["type"] == "piecewise_linear" for c in d["chargers"])
    r = ok(etruck("simulate", str(out), "--deterministic", "--json"))
    ep = json.loads(r.stdout)["episodes"][0]
    assert ep["deliveries"] == 4
    two = tmp_path / "two.json"
    ok(etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,5", "--route", "9,7",
              "--mode", "flexible", "-o", str(two)))
    d2 = json.loads(two.read_text())
    assert len(d2["trucks"]) == 2 and all(t["order"] == "flexible" for t in d2["trucks"])
    r = etruck("import", "evrpnl", str(EVRPNL / "tc0c10s2cf1.xml"), "--route", "2,x", "-o", str(tmp_path / "n.json"))
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "--route" in r.stderr


# ---------------------------------------------------------------- simulate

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


def test_console_script_installed():
    exe = shutil.which("etruck")
    if exe is None:
        pytest.skip("console script not on PATH")
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    for verb in ("generate", "validate", "import", "simulate"):
        assert verb in r.stdout


# ---------------------------------------------------------------- the parser

def test_build_parser_has_every_verb():
    from etruck_opt.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "verb"]
    assert list(sub.choices) == ["generate", "validate", "import", "simulate", "solve", "train", "evaluate",
                                 "report", "generalize", "plot"]
    for verb, p in sub.choices.items():  # every verb runs something, and its errors keep the one-line contract
        assert callable(p.get_default("run")) or verb == "plot", verb
        assert type(p) is type(parser)


def test_bad_arguments_are_one_line_exit_2(capsys):
    from etruck_opt.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--seed", "-1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("etruck simulate: arguments:")


# ---------------------------------------------------------------- the README

def _readme_first_command() -> str | None:
    readme = ROOT / "README.md"
    if not readme.is_file():
        return None
    m = re.search(r"```bash\n(.*?)```", readme.read_text(), re.S)
    if not m:
        return None
    lines = [ln for ln in m.group(1).splitlines() if ln.strip() and not ln.strip().startswith("#")]
    return lines[0] if lines else None


def test_readme_first_command_works():
    cmd = _readme_first_command()
    if cmd is None:
        pytest.skip("README.md or its first ```bash block is absent")
    r = subprocess.run(cmd, shell=True, cwd=ROOT, capture_output=True, text=True, timeout=900,
                       executable="/bin/bash")
    assert r.returncode == 0, (cmd, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    if "simulate" in cmd and "--json" not in cmd:
        assert "success" in r.stdout
