"""`etruck plot`: figures from a trace CSV with its instance, from a saved plan, from an instance's
charger; bad input is one stderr line and exit code 2."""
from __future__ import annotations

import pytest

from etruck_opt.cli import main
from etruck_opt.plan import Plan, Step, TruckRoute
from tests.helpers import INSTANCES

ONE = str(INSTANCES / "1T3S.json")
TEN = str(INSTANCES / "10T3S.json")


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """Trace CSVs of the heuristic: 10T3S (2 scenarios) and 1T3S."""
    d = tmp_path_factory.mktemp("traces")
    assert main(["simulate", TEN, "--scenarios", "2", "--seed", "3", "--trace", str(d / "ten.csv")]) == 0
    assert main(["simulate", ONE, "--trace", str(d / "one.csv")]) == 0
    return d


def _png(path) -> bool:
    return path.read_bytes()[:4] == b"\x89PNG" and path.stat().st_size > 5000


def test_trace_figures_with_the_instance(traces, tmp_path, capsys):
    capsys.readouterr()
    for kind in ("gantt", "occupancy", "routes"):
        out = tmp_path / f"{kind}.png"
        assert main(["plot", kind, str(traces / "ten.csv"), "--instance", TEN, "--scenario", "4",
                     "--policy", "heuristic", "-o", str(out), "--dpi", "60"]) == 0
        assert _png(out)
    err = capsys.readouterr().err
    assert "occupancy.png: occupancy\n" in err  # the instance gave the ports: no note
    assert main(["plot", "occupancy", str(traces / "ten.csv"), "-o", str(tmp_path / "o.svg")]) == 0
    assert "no --instance: the port-capacity line is left out" in capsys.readouterr().err
    assert main(["plot", "routes", str(traces / "ten.csv"), "--instance", TEN, "--max-trucks", "3",
                 "-o", str(tmp_path / "r.svg")]) == 0
    assert "3 of 10 trucks drawn" in capsys.readouterr().err


def test_routes_of_a_saved_plan(tmp_path, capsys):
    plan = tmp_path / "plan.json"
    assert main(["solve", ONE, "--method", "nn2opt", "--time-limit", "10", "-o", str(plan)]) == 0
    out = tmp_path / "routes.png"
    assert main(["plot", "routes", "--plan", str(plan), "--instance", ONE, "-o", str(out), "--dpi", "60"]) == 0
    assert _png(out)
    capsys.readouterr()
    other = tmp_path / "other.json"
    Plan("hand", "feasible", routes=(TruckRoute("T0", (Step("drive", "c00", 1.0, 300.0, 1.0),)),
                                     TruckRoute("T7", ()))).save(other)
    assert main(["plot", "routes", "--plan", str(other), "--instance", ONE, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"{other}: routes[1].truck: 'T7' is not a truck of 1T3S-sequential-seed0 "
                   "(a plan of another instance?)")


def test_charging_curve_of_an_instance_charger(tmp_path, capsys):
    out = tmp_path / "curve.png"
    assert main(["plot", "charging-curve", "--instance", ONE, "--charger", "c02", "-o", str(out), "--dpi", "60"]) == 0
    assert _png(out)
    assert "charger c02" in capsys.readouterr().err
    assert main(["plot", "charging-curve", "--instance", ONE, "-o", str(out)]) == 0
    assert "c00, the first of 25; --charger picks" in capsys.readouterr().err


@pytest.mark.parametrize("argv, says", [
    (["charging-curve", "--instance", ONE, "--charger", "n001"], "--charger: no charger at 'n001' (chargers: c00"),
    (["charging-curve", "--instance", ONE, "--truck", "T5"], "--truck: no truck 'T5' (trucks: T0)"),
    (["charging-curve", "--charger", "c00"], "--charger and --truck need --instance FILE"),
    (["gantt", "{ten}", "--instance", ONE], "truck T1 is not in 1T3S-sequential-seed0 (a trace of another instance?)"),
    (["gantt", "{ten}", "--scenario", "9"], "--scenario: no scenario 9 in the trace"),
    (["gantt", ONE], "column missing: not an `etruck simulate --trace` CSV"),
    (["occupancy", "{ten}", "--stations", "c99"], "--stations: stations: c99 is not a charger of the trace"),
    (["routes", "{ten}"], "a route map needs --instance FILE or --setting"),
    (["routes", "--plan", "{ten}", "--instance", TEN], "(file)"),
    (["occupancy", "{bad}"], "the trace is inconsistent at charger c00"),
    (["gantt", "--instance", ONE, "-o", "x.png", "--dpi", "5"], "--dpi: dpi: must be in 20..1200"),
    (["gantt", "--instance", ONE, "-o", "x.txt"], "x.txt: -o: the figure file must end in .png, .svg, .pdf"),
    (["gantt", "--instance", ONE, "-o", "no/such/dir/x.png"], "the folder no/such/dir does not exist"),
    (["charging-curve", "--efficiency", "1.5"], "1.5 must be in (0, 1]"),
    (["occupancy", "--instance", ONE, "--top", "0"], "0 must be ≥ 1"),
])
def test_bad_input_is_one_line_and_exit_2(argv, says, traces, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("scenario,time_h,truck,event,node,energy_kwh,status,ports_in_use,queue\n"
                   "0,0,T0,decide,c00,100,action_pending,0,0\n0,0,T0,depart,n001,100,routing,,\n")
    argv = [a.format(ten=traces / "ten.csv", bad=bad) for a in argv]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "x.png")]
    capsys.readouterr()
    try:
        code = main(["plot", *argv])
    except SystemExit as exc:  # the parser's own checks exit at once
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert says in err
