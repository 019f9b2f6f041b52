"""Malformed instances: every one gives exit code 2 and one clear line `FILE: FIELD: reason`.

Each case is a function of the test's folder returning (path to pass on the command line,
file name that must be named, token that must appear in the message — a field name).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Callable

import pytest

from tests.helpers import ROOT, charger, instance_dict, line_network, truck, write_json

PWL_OK = {"type": "piecewise_linear", "breakpoints": [[0, 0], [1, 300], [2, 400]]}


def _inst(tmp: Path, d: dict | str, name: str = "bad.json") -> Path:
    p = tmp / name
    p.write_text(d if isinstance(d, str) else json.dumps(d))
    return p


def _mod(change: Callable[[dict], None]) -> Callable[[Path], tuple[Path, str]]:
    def make(tmp: Path) -> tuple[Path, str]:
        d = instance_dict()
        change(d)
        return _inst(tmp, d), "bad.json"
    return make


def _text(transform: Callable[[str], str]) -> Callable[[Path], tuple[Path, str]]:
    def make(tmp: Path) -> tuple[Path, str]:
        text = transform(json.dumps(instance_dict()))
        return _inst(tmp, text), "bad.json"
    return make


def _literal(matrix: str, token: str) -> Callable[[Path], tuple[Path, str]]:
    """Write a raw JSON token (NaN, Infinity, …) into the text of a matrix entry."""
    def make(tmp: Path) -> tuple[Path, str]:
        d = instance_dict()
        d["network"][matrix][1][3] = 12345.678
        text = json.dumps(d)
        assert text.count("12345.678") == 1
        return _inst(tmp, text.replace("12345.678", token)), "bad.json"
    return make


def _net_file(change: Callable[[dict], None] | str) -> Callable[[Path], tuple[Path, str]]:
    """The instance is fine; the network file it references is broken (that file must be named)."""
    def make(tmp: Path) -> tuple[Path, str]:
        if isinstance(change, str):
            (tmp / "brokennet.json").write_text(change)
        else:
            net = line_network()
            change(net)
            write_json(tmp / "brokennet.json", net)
        return _inst(tmp, instance_dict(network={"path": "brokennet.json"})), "brokennet.json"
    return make


def _set(path: str, value):
    """Set a dotted path (ints index lists) in the instance dict."""
    def change(d: dict) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        obj = d
        for k in keys[:-1]:
            obj = obj[k]
        obj[keys[-1]] = value
    return change


def _del(path: str):
    def change(d: dict) -> None:
        keys = [int(k) if k.isdigit() else k for k in path.split(".")]
        obj = d
        for k in keys[:-1]:
            obj = obj[k]
        del obj[keys[-1]]
    return change


def _both(*changes):
    def change(d: dict) -> None:
        for c in changes:
            c(d)
    return change


def _missing(tmp: Path) -> tuple[Path, str]:
    return tmp / "does_not_exist.json", "does_not_exist.json"


def _null_edge(d: dict) -> None:
    d["network"]["travel_time_h"][3][4] = None
    d["network"]["energy_kwh"][3][4] = None


def _non_square(d: dict) -> None:
    d["network"]["travel_time_h"][2] = d["network"]["travel_time_h"][2][:4]



CASES = [
    # (id, maker, token that must appear: a field name)
    ("not_json", _text(lambda s: s[:-5] + "{{{"), "(file)"),
    ("empty_file", _text(lambda s: ""), "(file)"),
    ("missing_file", _missing, "(file)"),
    ("top_level_list", _text(lambda s: "[1, 2, 3]"), "top level"),
    ("wrong_format_tag", _mod(_set("format", "etruck-opt/plan")), "format"),
    ("wrong_version", _mod(_set("version", 2)), "version"),
    ("missing_trucks", _mod(_del("trucks")), "trucks"),
    ("missing_network", _mod(_del("network")), "network"),
    ("unknown_top_level_field", _mod(_set("colour", "blue")), "colour"),
    ("unknown_truck_field", _mod(_set("trucks.0.colour", "blue")), "trucks[0]"),
    ("battery_negative", _mod(_set("trucks.0.battery_kwh", -400.0)), "battery_kwh"),
    ("battery_not_a_number", _mod(_set("trucks.0.battery_kwh", "400")), "battery_kwh"),
    ("min_energy_ge_battery", _mod(_set("trucks.0.min_energy_kwh", 400.0)), "min_energy_kwh"),
    ("initial_below_min", _mod(_set("trucks.0.initial_energy_kwh", 10.0)), "initial_energy_kwh"),
    ("initial_above_battery", _mod(_set("trucks.0.initial_energy_kwh", 401.0)), "initial_energy_kwh"),
    ("unknown_start_node", _mod(_set("trucks.0.start", "nowhere")), "start"),
    ("unknown_delivery_node", _mod(_set("trucks.0.deliveries", ["n3", "nowhere"])), "deliveries"),
    ("unknown_end_node", _mod(_set("trucks.0.end", "nowhere")), "end"),
    ("delivery_at_charger", _mod(_set("trucks.0.deliveries", ["n2"])), "deliveries"),
    ("duplicate_truck_id", _mod(_set("trucks", [truck("T0", "n0", ["n3"]), truck("T0", "n1", ["n4"])])), "id"),
    ("duplicate_delivery", _mod(_set("trucks.0.deliveries", ["n3", "n4", "n3"])), "deliveries"),
    ("bad_order_mode", _mod(_set("trucks.0.order", "random")), "order"),
    ("max_duration_zero", _mod(_set("trucks.0.max_duration_h", 0)), "max_duration_h"),
    ("non_square_matrix", _mod(_non_square), "travel_time_h"),
    ("nan_in_matrix", _literal("travel_time_h", "NaN"), "travel_time_h"),
    ("infinity_in_matrix", _literal("energy_kwh", "Infinity"), "energy_kwh"),
    ("minus_infinity_in_matrix", _literal("travel_time_h", "-Infinity"), "travel_time_h"),
    ("huge_number_is_inf", _literal("energy_kwh", "1e999"), "energy_kwh"),
    ("negative_travel_time", _mod(_set("network.travel_time_h.1.3", -2.0)), "travel_time_h"),
    ("nonzero_diagonal", _mod(_set("network.travel_time_h.2.2", 0.5)), "travel_time_h"),
    ("string_in_matrix", _mod(_set("network.energy_kwh.0.1", "fifty")), "energy_kwh"),
    ("null_in_one_matrix_only", _mod(_set("network.energy_kwh.0.1", None)), "energy_kwh"),
    ("duplicate_node_name", _mod(_set("network.nodes.4", "n3")), "nodes"),
    ("coordinates_wrong_count", _mod(_set("network.coordinates", [[0.0, 0.0]] * 3)), "coordinates"),
    ("unreachable_stop_null_edge", _mod(_null_edge), "deliveries"),
    ("ports_zero", _mod(_set("chargers.0.ports", 0)), "ports"),
    ("ports_non_integer", _mod(_set("chargers.0.ports", 2.5)), "ports"),
    ("charger_unknown_node", _mod(_set("chargers.0.node", "nowhere")), "node"),
    ("second_charger_same_node", _mod(_set("chargers", [charger("n2", 1), charger("n2", 2)])), "node"),
    ("unknown_curve_type", _mod(_set("chargers.0.curve.type", "cc")), "type"),
    ("curve_missing_type", _mod(_set("chargers.0.curve", {"peak_kw": 50.0})), "type"),
    ("floor_above_peak", _mod(_set("chargers.0.curve.floor_kw", 60.0)), "floor_kw"),
    ("efficiency_above_one", _mod(_set("chargers.0.curve.efficiency", 1.5)), "efficiency"),
    ("breakpoints_non_concave", _mod(_set("chargers.0.curve", {"type": "piecewise_linear", "breakpoints":
                                                               [[0, 0], [1, 100], [2, 400]]})), "breakpoints"),
    ("breakpoints_not_from_zero", _mod(_set("chargers.0.curve", {"type": "piecewise_linear", "breakpoints":
                                                                 [[0.5, 0], [1, 300], [2, 400]]})), "breakpoints"),
    ("breakpoints_not_increasing", _mod(_set("chargers.0.curve", {"type": "piecewise_linear", "breakpoints":
                                                                  [[0, 0], [2, 300], [1, 400]]})), "breakpoints"),
    ("breakpoints_level_not_battery", _mod(_both(_set("chargers.0.curve", PWL_OK),
                                                 _set("trucks.0.battery_kwh", 500.0))), "battery_kwh"),
    ("alpha_below_one", _mod(_set("decision.alpha", 0.9)), "alpha"),
    ("charge_durations_not_increasing", _mod(_set("decision.charge_durations_h", [1, 3, 2])), "charge_durations_h"),
    ("charge_durations_zero", _mod(_set("decision.charge_durations_h", [0, 1, 2])), "charge_durations_h"),
    ("k_chg_negative", _mod(_set("decision.k_chg", -1)), "k_chg"),
    ("max_steps_zero", _mod(_set("decision.max_steps", 0)), "max_steps"),
    ("unknown_decision_field", _mod(_set("decision.gamma", 0.99)), "gamma"),
    ("unloading_negative", _mod(_set("unloading_h", -0.2)), "unloading_h"),
    ("unloading_unknown_node", _mod(_set("unloading_h_by_node", {"nowhere": 0.3})), "unloading_h_by_node"),
    ("travel_clip_excludes_one", _mod(_set("uncertainty", {"travel": {"clip": [1.1, 2.5]}})), "clip"),
    ("energy_clip_reversed", _mod(_set("uncertainty", {"energy": {"clip": [1.2, 0.9]}})), "clip"),
    ("uncertainty_enabled_not_bool", _mod(_set("uncertainty", {"enabled": "yes"})), "enabled"),
    ("network_path_missing", _mod(_set("network", {"path": "no_such_network.json"})), "network.path"),
    ("network_file_not_json", _net_file("{ nodes: oops"), "(file)"),
    ("network_file_bad_matrix", _net_file(lambda n: n["travel_time_h"].pop()), "travel_time_h"),
    pytest.param("rush_window_reversed", _mod(_set("uncertainty", {"travel": {"rush_windows_h": [[9, 7]]}})),
                 "rush_windows_h", id="rush_window_reversed"),
    pytest.param("pwl_without_breakpoints", _mod(_set("chargers.0.curve", {"type": "piecewise_linear"})),
                 "breakpoints", id="pwl_without_breakpoints"),
    pytest.param("network_file_station_without_ports", _net_file(lambda n: n.update(stations=[{"node": "n2"}])),
                 "ports", id="network_file_station_without_ports"),
    pytest.param("network_file_coordinates_not_numbers",
                 _net_file(lambda n: n.update(coordinates=[["a", "b"]] * 5)), "coordinates",
                 id="network_file_coordinates_not_numbers"),
]


def _parts(c) -> tuple:
    """(case_id, make, token) of a plain case or of a pytest.param."""
    return tuple(c.values) if hasattr(c, "marks") else c


IDS = [_parts(c)[0] for c in CASES]


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "etruck_opt.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def _assert_one_clear_line(r: subprocess.CompletedProcess, file_name: str | None, token: str) -> None:
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and r.stderr.endswith("\n"), r.stderr
    line = lines[0]
    assert line.count(": ") >= 2, line  # FILE: FIELD: reason
    where, rest = line.split(": ", 1)
    if file_name is not None:
        assert where.endswith(file_name), line
    assert token in rest, line  # the field (or the named property) after the file part
    assert len(line.rsplit(": ", 1)[-1].strip()) >= 3, line  # a reason, not just a field


def test_enough_cases():
    assert len(CASES) >= 25
    assert len(set(IDS)) == len(IDS)


def test_valid_base_instance_is_valid(tmp_path):
    p = _inst(tmp_path, instance_dict(), "good.json")
    r = _cli("validate", str(p))
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""


@pytest.fixture(scope="module")
def validated(tmp_path_factory) -> dict[str, tuple[subprocess.CompletedProcess, str]]:
    """`etruck validate` on every case, two subprocesses at a time (each is a fresh interpreter)."""
    from concurrent.futures import ThreadPoolExecutor

    jobs = {}
    for c in CASES:
        case_id, make, _ = _parts(c)
        path, name = make(tmp_path_factory.mktemp("case"))
        jobs[case_id] = (path, name)
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {k: pool.submit(_cli, "validate", str(path)) for k, (path, _) in jobs.items()}
        return {k: (f.result(), jobs[k][1]) for k, f in futures.items()}


@pytest.mark.parametrize("case_id, make, token", CASES, ids=IDS)
def test_validate_malformed(validated, case_id, make, token):
    r, name = validated[case_id]
    _assert_one_clear_line(r, name, token)
    assert r.stdout == ""


@pytest.mark.parametrize("case_id", ["nan_in_matrix", "unknown_start_node", "missing_file"])
def test_simulate_malformed(tmp_path, case_id):
    _, make, token = next(_parts(c) for c in CASES if _parts(c)[0] == case_id)
    path, name = make(tmp_path)
    r = _cli("simulate", str(path), "--scenarios", "2")
    _assert_one_clear_line(r, name, token)


@pytest.mark.parametrize("args, token", [
    (["--setting", "10X3S"], "setting"),
    (["--setting", "0T3S"], "setting"),
    (["--trucks", "3"], "setting"),  # stops missing
    (["--setting", "2T2S", "--network", "/no/such/network_dir"], "--network"),
    (["--setting", "2T2S", "--network", "synthetic:abc"], "network"),
    (["--setting", "2T2S", "--network", "instances/1T3S.json"], "network"),  # an instance, not a network
    (["--trucks", "1", "--stops", "400"], "stops"),  # more stops than candidate nodes
    pytest.param(["--setting", "2T2S", "--seed", "-1"], "seed", id="negative_seed"),
])
def test_generate_bad_arguments(tmp_path, args, token):
    out = tmp_path / "never.json"
    r = _cli("generate", *args, "-o", str(out))
    _assert_one_clear_line(r, None, token)
    assert not out.exists()


def test_simulate_bad_options(tmp_path):
    good = _inst(tmp_path, instance_dict(), "good.json")
    r = _cli("simulate", str(good), "--policy", "no_such_policy")
    _assert_one_clear_line(r, None, "policy")
    r = _cli("simulate", str(good), "--scenarios", "0")
    _assert_one_clear_line(r, None, "scenarios")
    r = _cli("simulate", str(good), "--policy", str(tmp_path / "nope.py") + ":X")
    _assert_one_clear_line(r, "nope.py", "policy")
    r = _cli("simulate")
    _assert_one_clear_line(r, None, "file")


def test_integral_float_k_chg_is_accepted_or_rejected_cleanly(tmp_path):
    d = instance_dict()
    d["decision"]["k_chg"] = 2.0
    p = _inst(tmp_path, d, "kchg.json")
    assert _cli("validate", str(p)).returncode == 0
    r = _cli("simulate", str(p), "--scenarios", "1")
    assert "Traceback" not in r.stderr, r.stderr.splitlines()[-1]
    assert r.returncode in (0, 2)
