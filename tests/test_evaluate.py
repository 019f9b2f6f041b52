"""Evaluation harness: resumption, backends, the report's numbers, plots and the CLI verbs."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from etruck_opt import report as rep
from etruck_opt.cli import main
from etruck_opt.evaluate import TIMING_COLUMNS, evaluate, read_results

ROOT = Path(__file__).resolve().parents[1]
CALIFORNIA = ROOT.parent / "shared" / "data" / "california"


def stable(df: pd.DataFrame) -> pd.DataFrame:
    """Everything but the timing columns (wall-clock figures differ from run to run)."""
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns]).reset_index(drop=True)


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> pd.DataFrame:
    """An uninterrupted in-process run: 3T2S × 6 scenarios × heuristic, random on the synthetic network."""
    out = tmp_path_factory.mktemp("base") / "full.parquet"
    return evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, output=out, progress=False)


# ---------------------------------------------------------------------------- rows and resumption

def test_rows_hold_every_metric_with_common_seeds(baseline):
    from etruck_opt.sim.metrics import METRICS

    assert len(baseline) == 12
    for col in (*METRICS, "instance", "scenario", "method", "plan_deviations", "setup_time_s", "wall_time_s"):
        assert col in baseline.columns
    assert list(baseline["scenario"]) == [s for s in range(3, 9) for _ in range(2)]
    assert list(baseline["method"]) == ["heuristic", "random"] * 6
    assert (baseline["exec_time_s"] >= baseline["decide_time_s"]).all()


def test_killed_after_k_rows_then_resumed_gives_the_uninterrupted_table(tmp_path, baseline):
    out = tmp_path / "r.parquet"
    part = evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, output=out, progress=False,
                    max_rows=5, chunk_size=1)
    on_disk, _ = read_results(out)
    assert len(part) == len(on_disk) == 5
    done = set(zip(on_disk["scenario"], on_disk["method"]))
    full = evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, output=out, progress=False)
    pd.testing.assert_frame_equal(stable(full), stable(baseline))
    on_disk2, _ = read_results(out)
    pd.testing.assert_frame_equal(stable(on_disk2), stable(baseline))
    # the first five rows were not recomputed: their timings are the ones written before the "kill"
    kept = on_disk2.set_index(["scenario", "method"]).loc[sorted(done)]
    before = on_disk.set_index(["scenario", "method"]).loc[sorted(done)]
    assert (kept["wall_time_s"].to_numpy() == before["wall_time_s"].to_numpy()).all()


def test_resume_with_a_process_pool_and_a_method_added(tmp_path, baseline):
    out = tmp_path / "r.parquet"
    first = evaluate("3T2S", "heuristic", scenarios=6, seed=3, output=out, progress=False, workers=2, max_rows=2,
                     chunk_size=1)
    assert 2 <= len(first) < 6
    both = evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, output=out, progress=False, workers=2)
    pd.testing.assert_frame_equal(stable(both), stable(baseline))


def test_resume_refuses_a_different_evaluation(tmp_path):
    from etruck_opt.errors import InstanceError

    out = tmp_path / "r.parquet"
    evaluate("1T1S", "heuristic", scenarios=1, output=out, progress=False)
    with pytest.raises(InstanceError, match="noise on, this run has the noise off"):
        evaluate("1T1S", "heuristic", scenarios=1, output=out, progress=False, deterministic=True)
    with pytest.raises(InstanceError, match="rows of source '1T1S' were made from setting 1T1S .* on synthetic:0"):
        evaluate("1T1S", "heuristic", scenarios=1, output=out, progress=False, network="synthetic:1")



def test_a_learned_method_without_a_path_is_fingerprinted_by_the_checkpoints_it_may_load(tmp_path, monkeypatch):
    """`graphppo` resolves to a shipped checkpoint: replacing one (a new release) must change the
    rows' fingerprint, or a resumed evaluation would keep the old checkpoint's rows as the new one's."""
    import shutil

    from etruck_opt.evaluate import method_part

    models = tmp_path / "models"
    models.mkdir()
    for name in ("graphppo-10T3S-synthetic", "ppo-10T3S-california"):
        for ext in (".pt", ".json"):
            shutil.copy(ROOT / "models" / (name + ext), models / (name + ext))
    monkeypatch.setenv("ETRUCK_MODELS", str(models))
    before = method_part("graphppo", "graphppo").fingerprint
    named = method_part("g", f"graphppo:{models / 'graphppo-10T3S-synthetic.pt'}").fingerprint
    ppo, heuristic = method_part("ppo", "ppo").fingerprint, method_part("heuristic", "heuristic").fingerprint
    assert ppo != method_part("ppo:sample", "ppo:sample").fingerprint  # options count
    shutil.copy(ROOT / "models" / "graphppo-1T20S-synthetic.pt", models / "graphppo-10T3S-synthetic.pt")
    replaced = method_part("graphppo", "graphppo").fingerprint
    assert replaced != before
    assert method_part("g", f"graphppo:{models / 'graphppo-10T3S-synthetic.pt'}").fingerprint != named
    # another method's checkpoints, and methods that load none, do not count
    assert method_part("ppo", "ppo").fingerprint == ppo
    assert method_part("heuristic", "heuristic").fingerprint == heuristic
    (models / "graphppo-extra.pt").write_bytes(b"x")  # no card beside it: not a shipped checkpoint
    assert method_part("graphppo", "graphppo").fingerprint == replaced


SLOW_POLICY = '''
import time
from etruck_opt.policies.heuristic import FleetHeuristic


class Slow(FleetHeuristic):
    name = "slow"

    def reset(self, sim, seed):
        time.sleep(0.025)
'''


def test_sigkill_midway_then_restart_loses_and_repeats_nothing(tmp_path):
    """A real kill: the CLI in a subprocess, SIGKILL as soon as the first rows are on disk."""
    policy = tmp_path / "slow.py"
    policy.write_text(SLOW_POLICY)
    out = tmp_path / "killed.parquet"
    method = f"{policy}:Slow"
    cmd = [sys.executable, "-m", "etruck_opt.cli", "evaluate", "--setting", "1T2S", "--methods", method,
           "--scenarios", "80", "--seed", "0", "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert out.exists(), proc.stderr.read().decode()
    partial, _ = read_results(out)  # atomic writes: the file is whole
    assert 0 < len(partial) < 80
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path, timeout=120)
    final, _ = read_results(out)
    assert sorted(final["scenario"]) == list(range(80))
    reference = evaluate("1T2S", method, scenarios=80, seed=0, progress=False, chunk_size=80)
    pd.testing.assert_frame_equal(stable(final), stable(reference))


# ---------------------------------------------------------------------------- backends

def test_processes_and_ray_give_identical_rows(baseline):
    pytest.importorskip("ray")
    pooled = evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, workers=2, progress=False)
    pd.testing.assert_frame_equal(stable(pooled), stable(baseline))
    rayed = evaluate("3T2S", "heuristic,random", scenarios=6, seed=3, workers=2, backend="ray", progress=False)
    pd.testing.assert_frame_equal(stable(rayed), stable(baseline))


def test_rows_match_etruck_simulate(capsys, baseline):
    """Same scenario seeds and instances as `etruck simulate --setting` (the paper's protocol)."""
    assert main(["simulate", "--setting", "3T2S", "--policy", "random", "--scenarios", "6", "--seed", "3",
                 "--json"]) == 0
    episodes = json.loads(capsys.readouterr().out)["episodes"]
    ours = baseline[baseline["method"] == "random"]
    assert [e["scenario"] for e in episodes] == list(ours["scenario"])
    for col in ("reward", "deliveries", "charging_time_h", "total_time_h", "steps"):
        assert [e[col] for e in episodes] == pytest.approx(list(ours[col]), rel=1e-12)


def test_instance_files_and_a_user_policy(tmp_path):
    files = [str(ROOT / "instances" / "1T3S.json"), str(ROOT / "instances" / "5T3S.json")]
    user = f"{ROOT / 'policies' / 'nearest_charger.py'}:NearestCharger"
    df = evaluate(files, ["heuristic", user], scenarios=2, progress=False)
    assert list(dict.fromkeys(df["instance"])) == files
    assert set(df["trucks"]) == {1, 5}
    glob_df = evaluate(str(ROOT / "instances" / "[15]T3S.json"), "heuristic", scenarios=2, progress=False)
    pd.testing.assert_frame_equal(stable(glob_df), stable(df[df["method"] == "heuristic"]))


def test_policy_stats_become_columns(tmp_path):
    (tmp_path / "stats.py").write_text(
        "from etruck_opt.policies.heuristic import FleetHeuristic\n"
        "class WithStats(FleetHeuristic):\n"
        "    def reset(self, sim, seed):\n"
        "        self.last_stats = {'gap': 0.01 * seed, 'status': 'optimal', 'reward': 1.0}\n")
    df = evaluate("1T1S", f"{tmp_path / 'stats.py'}:WithStats", scenarios=3, progress=False)
    assert list(df["gap"]) == pytest.approx([0.0, 0.01, 0.02])
    assert set(df["status"]) == {"optimal"} and list(df["stat_reward"]) == [1.0] * 3


def test_sources_draw_the_generator_instance_of_each_seed(tmp_path):
    from etruck_opt.evaluate import resolve_sources
    from etruck_opt.generate import default_mode, generate_instance
    from etruck_opt.instance import instance_to_json
    from etruck_opt.network import synthetic

    assert (default_mode(1, 20), default_mode(1, 9), default_mode(2, 20)) == ("flexible", "sequential", "sequential")
    (drawn,) = resolve_sources("1T20S")
    assert (drawn.name, drawn.fingerprint, drawn.settings[0].mode) == ("1T20S", "setting 1T20S flexible on synthetic:0",
                                                                       "flexible")
    for seed in (0, 3):
        want = generate_instance(synthetic(0), 1, 20, "flexible", seed, network_path="synthetic:0")
        assert instance_to_json(drawn.make(seed)) == instance_to_json(want)
    path = str(ROOT / "instances" / "5T3S.json")
    (fixed,) = resolve_sources(path)
    assert fixed.name == path and fixed.fingerprint == f"file {Path(path).resolve()}"
    assert fixed.make(0) is fixed.make(7) and (fixed.settings[0].trucks, fixed.settings[0].stops) == (5, 3)


def test_method_lists_keep_the_options_of_a_method_together():
    from etruck_opt.evaluate import split_methods

    assert split_methods("milp:time_limit=30,mip_gap=0.01, heuristic,ortools:time_limit=5,random") == [
        "milp:time_limit=30,mip_gap=0.01", "heuristic", "ortools:time_limit=5", "random"]
    assert split_methods("heuristic,,random") == ["heuristic", "random"]


def test_planner_rows_carry_the_plan_figures():
    """A plan-following method reports its plan's status, solve time and predicted totals; with the
    noise off the realised total time is the predicted one."""
    df = evaluate("2T2S", "nn2opt", scenarios=2, progress=False, deterministic=True)
    assert set(df["plan_status"]) <= {"optimal", "feasible"}
    assert (df["plan_runtime_s"] >= 0).all()
    assert list(df["total_time_h"]) == pytest.approx(list(df["planned_total_time_h"]), rel=1e-6)
    assert (df["planned_waiting_time_h"] >= 0).all()


# ---------------------------------------------------------------------------- the report, by hand

def hand_rows() -> pd.DataFrame:
    """Two methods + reference on 4 scenarios; a tie in scenario 2, a reference reward ≤ 0 in 3."""
    r = {"ref": [100.0, 200.0, 50.0, -10.0], "a": [90.0, 220.0, 50.0, 5.0], "b": [80.0, 100.0, 50.0, 1.0]}
    s = {"ref": [1, 1, 0, 0], "a": [1, 0, 1, 1], "b": [0, 0, 0, 1]}
    rows = []
    for m in ("ref", "a", "b"):
        for k in range(4):
            rows.append({"instance": "X", "scenario": k, "method": m, "reward": r[m][k], "success": float(s[m][k]),
                         "soc_at_finish": 0.1 * (k + 1), "deliveries": k, "charging_sessions": 1,
                         "charging_time_h": 2.0,
                         "waiting_time_h": 0.0, "routing_time_h": 3.0 + k, "unloading_time_h": 0.2,
                         "total_time_h": 5.2 + k, "exec_time_s": 0.01})
    return pd.DataFrame(rows)


def test_report_numbers_recomputed_by_hand():
    df = hand_rows()
    norm = rep.normalized_reward(df, "ref").set_index("method")
    a = [90 / 100, 220 / 200, 50 / 50]  # scenario 3 dropped: reference reward ≤ 0
    mean_a = sum(a) / 3
    std_a = math.sqrt(sum((x - mean_a) ** 2 for x in a) / 2)
    assert norm.loc["a", "mean"] == pytest.approx(mean_a) and norm.loc["a", "std"] == pytest.approx(std_a)
    assert norm.loc["a", "n"] == 3 and norm.loc["ref", "mean"] == pytest.approx(1.0)
    wins = rep.win_ratio(df).set_index("method")["win_ratio"]
    # best per scenario: ref (0), a (1), all tie (2), a (3)
    assert dict(wins) == pytest.approx({"ref": 50.0, "a": 75.0, "b": 25.0})
    pw = rep.pairwise_win_ratio(df, "a", "ref")
    assert pw["win_ratio"].iloc[0] == pytest.approx(50.0)  # strictly better in scenarios 1 and 3
    text = rep.report(df, "ref")
    rew = [x for x in df[df["method"] == "b"]["reward"]]
    m = sum(rew) / 4
    sd = math.sqrt(sum((x - m) ** 2 for x in rew) / 3)
    assert f"{m:.0f} ± {sd:.0f}" in text
    assert "Success rate (%)" in text and "75.0 ± 50.0" in text  # method a: 3 of 4, sample std 0.5
    assert f"{mean_a:.3f} ± {std_a:.3f}" in text
    csv = pd.read_csv(__import__("io").StringIO(rep.report(df, "ref", "csv")))
    row = csv[(csv["method"] == "a") & (csv["statistic"] == "normalized_reward_vs_ref")].iloc[0]
    assert row["mean"] == pytest.approx(mean_a) and row["n"] == 3
    latex = rep.report(df, "ref", "latex")
    assert r"\begin{tabular}" in latex and r"Success rate (\%)" in latex and r"$\pm$" in latex


def test_report_on_real_rows_matches_a_recomputation(baseline):
    ratios = []
    for s in range(3, 9):
        ref = baseline[(baseline.scenario == s) & (baseline.method == "heuristic")]["reward"].iloc[0]
        r = baseline[(baseline.scenario == s) & (baseline.method == "random")]["reward"].iloc[0]
        if ref > 0:
            ratios.append(r / ref)
    norm = rep.normalized_reward(baseline, "heuristic").set_index("method").loc["random"]
    assert norm["mean"] == pytest.approx(sum(ratios) / len(ratios))
    header, rows = rep.settings_table(baseline.assign(instance="3T2S"), "heuristic")
    succ = 100 * baseline[baseline.method == "random"]["success"].mean()
    assert rows[0][2][0] == f"{sum(ratios) / len(ratios):.3f}" and rows[0][2][2] == f"{succ:.1f}"


def test_generalization_grid_by_hand():
    from etruck_opt.generalization import grid_markdown, grid_table

    rows = []
    for t, st in ((1, 1), (2, 1)):
        for k in range(3):
            for m, rew in (("p", 100.0 + 10 * k * t), ("r", 100.0 + 5 * k)):
                rows.append({"instance": f"{t}T{st}S", "scenario": k, "method": m, "trucks": t, "stops": st,
                             "reward": rew, "success": 1.0})
    grid = grid_table(pd.DataFrame(rows), "p", "r")
    cell = grid[grid.trucks == 2].iloc[0]
    ratios = [100 / 100, 120 / 105, 140 / 110]
    assert cell["normalized_reward"] == pytest.approx(sum(ratios) / 3)
    assert cell["win_ratio"] == pytest.approx(200 / 3)
    assert cell["reward_ratio_of_means"] == pytest.approx(120 / 105)
    assert "| 1 |" in grid_markdown(grid)


# ---------------------------------------------------------------------------- plots

@pytest.fixture(scope="module")
def traced():
    from etruck_opt.evaluate import resolve_sources
    from etruck_opt.policies import load_policy
    from etruck_opt.sim.engine import Simulator
    from etruck_opt.sim.runner import run_episode

    inst = resolve_sources("12T3S")[0].make(5)
    sim = Simulator(inst, trace=True)
    m = run_episode(sim, load_policy("heuristic", inst), 5)
    return inst, sim.trace_rows, m


def test_every_plot_renders_to_a_file(tmp_path, traced, baseline):
    from etruck_opt import plots
    from etruck_opt.generalization import grid_heatmaps

    inst, trace, _ = traced
    grid = pd.DataFrame({"trucks": [1, 1, 5, 5], "stops": [1, 2, 1, 2], "normalized_reward": [1.0, 0.9, 1.1, 0.95],
                         "win_ratio": [10.0, 50.0, 80.0, 0.0]})
    figures = {
        "curve.png": plots.charging_curve(), "soc.svg": plots.soc_over_time(), "fig3.png": plots.charging_figure(),
        "gantt.png": plots.gantt(trace), "occupancy.svg": plots.occupancy(trace),
        "win.png": plots.winratio_bars(rep.win_ratio(baseline)), "heat.png": plots.heatmap(grid),
        "heat2.png": grid_heatmaps(grid, "p", "r"), "routes.png": plots.route_map(inst, trace=trace),
        "plan.svg": plots.route_map(inst),
    }
    for name, fig in figures.items():
        plots.save(fig, tmp_path / name)
        assert (tmp_path / name).stat().st_size > 1000, name


def test_gantt_and_occupancy_agree_with_the_simulator(traced):
    from etruck_opt import plots

    _, trace, m = traced
    spent = {}
    for _, t0, t1, state in plots.truck_segments(trace):
        spent[state] = spent.get(state, 0.0) + t1 - t0
    assert spent["routing"] == pytest.approx(m.routing_time_h)
    assert spent["charging"] == pytest.approx(m.charging_time_h)
    assert spent.get("waiting", 0.0) == pytest.approx(m.waiting_time_h)
    assert spent["unloading"] == pytest.approx(m.unloading_time_h)
    occ = plots.charger_occupancy(trace)
    df = plots.trace_frame(trace)
    samples = df[df["ports_in_use"].notna() & df["event"].isin(["charge_start", "queue"])]
    assert len(samples) > 0
    for r in samples.itertuples():
        d = occ[r.node]
        k = d["time_h"].searchsorted(r.time_h, side="right") - 1
        assert (d["in_use"].iloc[k], d["queue"].iloc[k]) == (r.ports_in_use, r.queue)


# ---------------------------------------------------------------------------- the CLI

def test_cli_evaluate_report_plot_generalize(tmp_path, capsys):
    out = tmp_path / "res.parquet"
    assert main(["evaluate", "--setting", "2T2S,3T1S", "--methods", "heuristic,random", "--scenarios", "3",
                 "--workers", "2", "-o", str(out)]) == 0
    df, _ = read_results(out)
    assert len(df) == 12
    capsys.readouterr()
    for fmt, marker in (("markdown", "| Reward (-)"), ("latex", r"\toprule"), ("csv", "instance,method,statistic")):
        assert main(["report", str(out), "--reference", "heuristic", "--format", fmt]) == 0
        assert marker in capsys.readouterr().out
    assert main(["report", str(out), "-o", str(tmp_path / "r.md")]) == 0
    assert "Normalized reward vs heuristic" in (tmp_path / "r.md").read_text()
    trace = tmp_path / "trace.csv"
    assert main(["simulate", "--setting", "4T2S", "--scenarios", "2", "--trace", str(trace)]) == 0
    for argv in (["charging-curve", "--soc0", "0.2"], ["gantt", str(trace), "--scenario", "1"],
                 ["occupancy", "--setting", "4T2S", "--seed", "1"],
                 ["routes", "--instance", str(ROOT / "instances/1T3S.json")],
                 ["routes", str(trace), "--setting", "4T2S"], ["winratio", str(out)]):
        target = tmp_path / f"{argv[0]}.svg"
        assert main(["plot", *argv, "-o", str(target)]) == 0, argv
        assert target.stat().st_size > 1000
    grid = tmp_path / "grid.parquet"
    assert main(["generalize", "--method", "random", "--reference", "heuristic", "--trucks", "1,2", "--stops", "1",
                 "--scenarios", "2", "-o", str(grid), "--table", str(tmp_path / "grid.csv"),
                 "--heatmap", str(tmp_path / "grid.png")]) == 0
    assert "normalized reward" in capsys.readouterr().out
    assert main(["plot", "heatmap", str(tmp_path / "grid.csv"), "-o", str(tmp_path / "h.png")]) == 0
    assert main(["plot", "heatmap", str(grid), "--value", "win_ratio", "-o", str(tmp_path / "h2.png")]) == 0


@pytest.mark.parametrize("argv", [
    ["evaluate", "--setting", "3T2S", "--methods", "nope", "-o", "x.parquet"],
    ["evaluate", "--setting", "3X", "--methods", "heuristic", "-o", "x.parquet"],
    ["evaluate", "--instances", "missing/*.json", "--methods", "heuristic", "-o", "x.parquet"],
    ["evaluate", "--setting", "3T2S", "--methods", "heuristic", "--scenarios", "0", "-o", "x.parquet"],
    ["report", "missing.parquet"],
    ["plot", "gantt", "-o", "x.png"],
    ["plot", "charging-curve", "-o", "x.txt"],
])
def test_cli_bad_input_is_one_line_exit_2(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err and "Traceback" not in err


def test_report_unknown_reference_is_exit_2(tmp_path, baseline, capsys):
    from etruck_opt.evaluate import write_results

    write_results(tmp_path / "b.parquet", baseline, {})
    assert main(["report", str(tmp_path / "b.parquet"), "--reference", "milp"]) == 2
    assert "milp" in capsys.readouterr().err


@pytest.mark.skipif(not CALIFORNIA.is_dir(), reason="California data not available")
def test_california_setting_runs():
    df = evaluate("2T3S", "heuristic", scenarios=2, network=str(CALIFORNIA), progress=False)
    assert len(df) == 2 and df["deliveries"].max() <= 6


def test_a_policy_file_changed_during_the_run_is_refused_and_the_rows_before_kept(tmp_path):
    """A policy is loaded per scenario: a file replaced mid-run would give rows that claim the old
    file's fingerprint. The change is refused, naming the file; the rows already done are kept."""
    from etruck_opt.errors import InstanceError

    pol = tmp_path / "mut.py"
    pol.write_text(
        "from pathlib import Path\n"
        "class Mut:\n"
        "    def reset(self, sim, seed):\n"
        "        Path(__file__).write_text(Path(__file__).read_text() + '#\\n')\n"
        "    def act(self, decision):\n"
        "        return decision.actions[0]\n")
    out = tmp_path / "r.parquet"
    with pytest.raises(InstanceError) as err:
        evaluate("2T2S", [f"{pol}:Mut"], scenarios=3, seed=0, output=out, progress=False)
    assert err.value.file == str(pol) and err.value.field == "content"
    rows, _ = read_results(out)
    assert len(rows) == 1  # the first scenario ran with the file as fingerprinted
