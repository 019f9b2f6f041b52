"""`etruck report`: methods compared only on the scenarios they share (and said so), the total-time gap
to the reference and the time-based win ratio, worked out by hand; no shared scenario → exit 2."""
from __future__ import annotations

import io

import pandas as pd
import pytest

from etruck_opt import report as rep
from etruck_opt.cli import main
from etruck_opt.evaluate import write_results


def rows(spec: dict[str, list[tuple[float, float, float]]]) -> pd.DataFrame:
    """Rows of instance X: per method a list of (scenario, total time h, success) — reward 1000 − time."""
    out = []
    for m, items in spec.items():
        for scen, t, ok in items:
            out.append({"instance": "X", "scenario": scen, "method": m, "reward": 1000.0 - t, "success": ok,
                        "total_time_h": t, "exec_time_s": 0.01})
    return pd.DataFrame(out)


# ref and a on scenarios 0..3, b on 0..7: four of b's rows have no partner
UNEQUAL = {"ref": [(0, 10.0, 1), (1, 20.0, 1), (2, 10.0, 1), (3, 8.0, 0)],
           "a": [(0, 9.0, 1), (1, 20.0, 1), (2, 12.0, 1), (3, 30.0, 1)],
           "b": [(k, 25.0 if k == 1 else 11.0, 1) for k in range(8)]}


def test_unequal_scenario_sets_are_compared_on_the_shared_ones_only(tmp_path, capsys):
    path = tmp_path / "r.parquet"
    write_results(path, rows(UNEQUAL), {})
    assert main(["report", str(path), "--reference", "ref"]) == 0
    text = capsys.readouterr().out
    assert "over 8 scenarios" not in text
    assert ("X: mean ± std over the 4 scenarios every method has (scenarios in the results: ref 4, a 4, b 8; "
            "the others are left out)") in text
    row = next(x for x in text.splitlines() if x.startswith("| Total time (h)"))
    b = pd.Series([11.0, 25.0, 11.0, 11.0])  # b over its 4 shared scenarios only
    assert row.split("|")[4].strip() == f"{b.mean():.1f} ± {b.std():.1f}"


def test_time_gap_and_time_win_ratio_by_hand():
    df, _ = rep.shared_scenarios(rows(UNEQUAL))
    gap = rep.time_gap(df, "ref").set_index("method")
    # both succeeded in 0, 1, 2 (ref failed in 3): a: −10 %, 0 %, +20 %; b: +10 %, +25 %, +10 %
    assert gap.loc["a", "n"] == 3 and gap.loc["a", "mean"] == pytest.approx(10 / 3)
    assert gap.loc["b", "mean"] == pytest.approx(15.0)
    assert gap.loc["a", "std"] == pytest.approx(pd.Series([-10.0, 0.0, 20.0]).std())
    tw = rep.time_win_ratio(df).set_index("method")
    # least time among those that succeeded: 0 a, 1 ref and a tie, 2 ref, 3 b (ref failed; b 11 < a 30)
    assert dict(tw["win_ratio"]) == pytest.approx({"ref": 50.0, "a": 50.0, "b": 25.0})
    assert (tw["ties"].iloc[0], tw["none"].iloc[0], tw["n"].iloc[0]) == (1, 0, 4)
    text = rep.report(rows(UNEQUAL), "ref")
    assert "| Time win ratio (%)" in text and "(1 tied)" in text
    assert "a tie (within 1e-06 h) is a win for every tied method" in text
    gap_row = next(x for x in text.splitlines() if x.startswith("| Total time gap to ref (%)"))
    assert gap_row.split("|")[3].strip() == f"{10 / 3:.1f} ± {pd.Series([-10.0, 0.0, 20.0]).std():.1f}"


def test_a_scenario_nobody_finished_is_won_by_none():
    df = rows({"ref": [(0, 5.0, 0), (1, 5.0, 1)], "a": [(0, 4.0, 0), (1, 6.0, 1)]})
    tw = rep.time_win_ratio(df).set_index("method")
    assert dict(tw["win_ratio"]) == pytest.approx({"ref": 50.0, "a": 0.0}) and tw["none"].iloc[0] == 1


def test_csv_says_how_many_scenarios_each_method_has():
    csv = pd.read_csv(io.StringIO(rep.report(rows(UNEQUAL), "ref", "csv")))
    have = csv[csv["statistic"] == "scenarios_in_results"].set_index("method")["n"]
    assert dict(have) == {"ref": 4, "a": 4, "b": 8}
    assert set(csv[csv["statistic"] == "total_time_h"]["n"]) == {4}
    assert {"total_time_gap_pct_vs_ref", "time_win_ratio_pct"} <= set(csv["statistic"])


def test_no_shared_scenario_is_exit_2_one_line(tmp_path, capsys):
    path = tmp_path / "r.parquet"
    write_results(path, rows({"ref": [(0, 1.0, 1), (1, 1.0, 1)], "a": [(2, 1.0, 1)]}), {})
    assert main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "X: the methods share no scenario" in err and "ref 2, a 1" in err


def test_several_instances_get_a_time_win_table():
    df = pd.concat([rows(UNEQUAL), rows(UNEQUAL).assign(instance="Y")], ignore_index=True)
    text = rep.report(df, "ref")
    assert "**Time win ratio (% of scenarios succeeded in the least total time; ties: all win)**" in text
    assert "| Y       | 50.0 | 50.0 | 25.0 |" in text
