"""`etruck evaluate -o FILE` resumes only rows made the same way: every other case is refused with exit
2 and one line naming what changed, and the file is left untouched."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from etruck_opt.cli import main
from etruck_opt.evaluate import read_results, write_results
from tests.helpers import instance_dict, write_json


def one_line(err: str) -> str:
    """The only stderr line (asserting there is exactly one and no traceback)."""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def snapshot(path):
    return path.read_bytes(), path.stat().st_mtime_ns


def run(capsys, *argv: str) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["evaluate", *argv])
    return code, capsys.readouterr().err


def refused(capsys, out, *argv: str) -> str:
    """Run `evaluate … -o out`, assert it is refused (exit 2, one line) and leaves `out` as it was."""
    before = snapshot(out)
    code, err = run(capsys, *argv, "-o", str(out))
    assert code == 2
    assert snapshot(out) == before
    line = one_line(err)
    assert line.startswith(f"{out}: fingerprint: ")
    return line


def test_the_same_run_resumes_and_adds_scenarios(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic,random", "--seed", "4")
    assert run(capsys, *args, "--scenarios", "2", "-o", str(out))[0] == 0
    first, _ = read_results(out)
    assert run(capsys, *args, "--scenarios", "3", "-o", str(out))[0] == 0
    both, meta = read_results(out)
    assert sorted(both["scenario"]) == [4, 4, 5, 5, 6, 6] and both["fingerprint"].nunique() == 6
    kept = both[both["scenario"] < 6].reset_index(drop=True)
    assert list(kept["wall_time_s"]) == list(first["wall_time_s"])  # resumed, not recomputed
    assert (meta["seed"], meta["deterministic"]) == (4, False)


def test_another_seed_is_refused(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic", "--scenarios", "2")
    assert run(capsys, *args, "--seed", "0", "-o", str(out))[0] == 0
    line = refused(capsys, out, *args, "--seed", "1")
    assert line == (f"{out}: fingerprint: rows were made with --seed 0, this run uses --seed 1 "
                    "(use another -o, or delete the file)")


def test_noise_switched_off_is_refused(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic", "--scenarios", "1")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    assert "this run has the noise off (--deterministic)" in refused(capsys, out, *args, "--deterministic")


def test_an_edited_instance_file_is_refused(tmp_path, capsys):
    inst = write_json(tmp_path / "tiny.json", instance_dict())
    out = tmp_path / "r.parquet"
    args = ("--instances", str(inst), "--methods", "heuristic", "--scenarios", "2")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    write_json(inst, instance_dict(unloading_h=0.3))  # same path, other content
    line = refused(capsys, out, *args)
    assert f"rows of source '{inst}' were made from instance content sha256:" in line
    write_json(inst, instance_dict())  # back to what the rows were made from: resumes
    assert run(capsys, *args, "--scenarios", "3", "-o", str(out))[0] == 0


def test_an_edited_policy_file_is_refused(tmp_path, capsys):
    policy = tmp_path / "mine.py"
    policy.write_text("from etruck_opt.policies.heuristic import FleetHeuristic\nclass Mine(FleetHeuristic):\n"
                      "    pass\n")
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", f"{policy}:Mine", "--scenarios", "1")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    policy.write_text(policy.read_text() + "# changed\n")
    assert f"rows of method '{policy}:Mine' were made from method" in refused(capsys, out, *args)


def test_a_parquet_etruck_did_not_write_is_refused(tmp_path, capsys):
    out = tmp_path / "foreign.parquet"
    pd.DataFrame({"instance": ["1T1S"], "scenario": [0], "method": ["heuristic"], "reward": [1.0]}).to_parquet(out)
    line = refused(capsys, out, "--setting", "1T1S", "--methods", "heuristic", "--scenarios", "1")
    assert "no etruck evaluate fingerprints" in line


def test_rows_changed_outside_etruck_are_refused(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic", "--scenarios", "2")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    df, meta = read_results(out)
    write_results(out, df.assign(scenario=df["scenario"] + 1), meta)  # rows moved to other scenarios
    assert "does not match the file's fingerprints" in refused(capsys, out, *args)
    write_results(out, df, {**meta, "version": 1})  # an older etruck's file
    assert "no etruck evaluate fingerprints" in refused(capsys, out, *args)


def test_another_package_version_is_refused(tmp_path, capsys, monkeypatch):
    import etruck_opt.evaluate as ev

    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic", "--scenarios", "1")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    made_by = ev.package_version()
    monkeypatch.setattr(ev, "package_version", lambda: "99.0")
    assert f"rows were made by etruck-opt {made_by}, this is 99.0" in refused(capsys, out, *args)


def test_damaged_metadata_is_refused(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    args = ("--setting", "1T1S", "--methods", "heuristic", "--scenarios", "1")
    assert run(capsys, *args, "-o", str(out))[0] == 0
    df, meta = read_results(out)
    write_results(out, df, {**meta, "sources": "x"})
    assert "metadata is damaged" in refused(capsys, out, *args)


def test_json_summary_is_strict_json(tmp_path, capsys):
    out = tmp_path / "r.parquet"
    code = main(["evaluate", "--setting", "1T1S", "--methods", "heuristic", "--scenarios", "1", "-o", str(out),
                 "--json"])
    assert code == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert d["rows"] == 1
