"""Classes of bad input of issue 13 §2: each gives exit 2, exactly one stderr line, no traceback,
and nothing written."""
from __future__ import annotations

import json
import os

import pytest

from tests.cli.commands import etruck
from tests.helpers import ROOT


def one_line_exit_2(r) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    return lines[0]


def instance_text(**changes) -> str:
    d = json.loads((ROOT / "instances" / "1T3S.json").read_text())
    d["network"] = {"path": str(ROOT / "instances" / "synthetic_network.json")}
    for key, value in changes.items():
        node = d
        *path, last = key.split("__")
        for p in path:
            node = node[int(p)] if p.isdigit() else node[p]
        node[last] = value
    return json.dumps(d, allow_nan=True, ensure_ascii=False)


@pytest.mark.parametrize("change, field", [
    ({"unloading_h": float("nan")}, "unloading_h"),
    ({"decision__alpha": float("inf")}, "decision.alpha"),
    ({"decision__max_time_h": float("-inf")}, "decision.max_time_h"),
    ({"decision__reward__delivery": float("nan")}, "decision.reward.delivery"),
    ({"chargers__0__curve__peak_kw": float("nan")}, "chargers[0].curve.peak_kw"),
    ({"uncertainty__travel__cv": float("inf")}, "uncertainty.travel.cv"),
    ({"trucks__0__battery_kwh": float("nan")}, "trucks[0].battery_kwh"),
])
def test_non_finite_numbers_name_their_field(tmp_path, change, field):
    p = tmp_path / "bad.json"
    p.write_text(instance_text(**change))
    line = one_line_exit_2(etruck("validate", str(p)))
    assert line.startswith(f"{p}: {field}:") and "finite" in line


def test_a_huge_literal_is_not_a_finite_number(tmp_path):
    p = tmp_path / "big.json"
    p.write_text(instance_text().replace('"unloading_h": 0.2', '"unloading_h": 1e999'))
    assert "unloading_h" in one_line_exit_2(etruck("validate", str(p)))


@pytest.mark.parametrize("make", ["fifo", "directory", "device"])
def test_files_that_are_not_regular_files_are_refused_before_reading(tmp_path, make):
    if make == "fifo":
        path = tmp_path / "pipe.json"
        os.mkfifo(path)
    elif make == "directory":
        path = tmp_path
    else:
        path = "/dev/zero"
    line = one_line_exit_2(etruck("validate", str(path), timeout=30))
    assert "regular file" in line or "folder" in line or "directory" in line


@pytest.mark.parametrize("encoding", ["utf-16", "latin-1"])
def test_encodings_other_than_utf8(tmp_path, encoding):
    p = tmp_path / "enc.json"
    p.write_bytes(instance_text(name="café").encode(encoding))
    assert "UTF-8" in one_line_exit_2(etruck("validate", str(p)))


def test_deeply_nested_json(tmp_path):
    p = tmp_path / "deep.json"
    p.write_text("[" * 200_000 + "]" * 200_000)
    assert "nested" in one_line_exit_2(etruck("validate", str(p)))


def test_strings_in_a_referenced_network_matrix(tmp_path):
    net = json.loads((ROOT / "instances" / "synthetic_network.json").read_text())
    net["travel_time_h"][0][1] = "fast"
    (tmp_path / "net.json").write_text(json.dumps(net))
    d = json.loads(instance_text())
    d["network"] = {"path": "net.json"}
    p = tmp_path / "inst.json"
    p.write_text(json.dumps(d))
    assert "travel_time_h" in one_line_exit_2(etruck("validate", str(p)))


@pytest.mark.parametrize("target, reason", [
    ("{tmp}/missing/out.json", "does not exist"),
    ("{tmp}/afile/out.json", "not a folder"),
    ("{tmp}", "folder"),
])
def test_output_paths_are_checked_before_the_work(tmp_path, target, reason):
    (tmp_path / "afile").write_text("x")
    out = target.format(tmp=tmp_path)
    for args in (["generate", "--setting", "1T3S", "-o", out],
                 ["train", "--setting", "1T3S", "--steps", "10", "-o", out],
                 ["import", "table", "nodes.csv", "--trucks", "trucks.csv", "-o", out]):
        line = one_line_exit_2(etruck(*args))
        assert reason in line, line


@pytest.mark.parametrize("args, flag", [
    (["train", "--setting", "1T3S", "--steps", "0", "-o", "m.pt"], "--steps"),
    (["train", "--setting", "1T3S", "--steps", "10", "--lr", "nan", "-o", "m.pt"], "--lr"),
    (["train", "--setting", "1T3S", "--steps", "10", "--envs", "0", "-o", "m.pt"], "--envs"),
    (["train", "--setting", "1T3S", "--steps", "10", "--hidden", "0", "-o", "m.pt"], "--hidden"),
    (["train", "--setting", "1T3S", "--steps", "10", "--rollout", "-4", "-o", "m.pt"], "--rollout"),
    (["train", "--setting", "1T3S", "--steps", "10", "--gamma", "1.5", "-o", "m.pt"], "--gamma"),
    (["generate", "--setting", "1T3S", "--seed", str(2 ** 64), "-o", "x.json"], "--seed"),
    (["generate", "--trucks", "0", "--stops", "3", "-o", "x.json"], "--trucks"),
])
def test_option_values_are_range_checked_by_the_parser(tmp_path, args, flag):
    line = one_line_exit_2(etruck(*args, cwd=tmp_path))
    assert flag in line
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("spec, option", [("milp:time_limit=abc", "time_limit"), ("milp:time_limit=nan", "time_limit"),
                                          ("milp:k=7", "k"), ("ortools:time_limit=inf", "time_limit"),
                                          ("milp-replan:mip_gap=-1", "mip_gap")])
def test_method_options_are_checked(spec, option):
    line = one_line_exit_2(etruck("simulate", "instances/1T3S.json", "--policy", spec))
    assert f"{option}=" in line


@pytest.mark.parametrize("change, field", [
    ({"chargers__0__curve__efficiency": 1e-320}, "chargers[0].curve.efficiency"),
    ({"chargers__0__curve__peak_kw": 1e-300}, "chargers[0].curve.peak_kw"),
])
def test_physically_meaningless_magnitudes_are_refused_by_bounds(tmp_path, change, field):
    p = tmp_path / "tiny.json"
    p.write_text(instance_text(**change))
    assert one_line_exit_2(etruck("validate", str(p))).startswith(f"{p}: {field}:")


def test_an_instance_without_trucks_or_pool_is_refused(tmp_path):
    p = tmp_path / "empty.json"
    p.write_text(instance_text(trucks=[]))
    assert one_line_exit_2(etruck("validate", str(p))).startswith(f"{p}: trucks:")


def test_solver_errors_have_the_file_field_reason_shape():
    line = one_line_exit_2(etruck("solve", "instances/1T3S.json", "--max-chargers-per-leg", "5"))
    assert line == "milp: max_chargers_per_leg: must be 0, 1 or 2 (got 5)"
