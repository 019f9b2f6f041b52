"""DAgger: the labels are the re-planning expert's actions on the states the network reaches."""
from __future__ import annotations

import numpy as np
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.dagger import label_on_policy
from etruck_opt.learn.graph_net import NetConfig
from etruck_opt.learn.imitation import ActionSetExpert, new_model, record_episode
from etruck_opt.network import synthetic
from etruck_opt.policies.milp_replan import MilpReplan
from etruck_opt.sim.engine import Simulator

torch.set_num_threads(1)
NET = synthetic(0)


def _make(seed: int):
    return generate_instance(NET, 3, 3, "sequential", seed, network_path="synthetic:0")


def test_with_beta_one_the_expert_drives_and_labels_exactly_its_own_episode():
    model = new_model(0, NetConfig(need_charges=4))
    got = label_on_policy(model, _make, [4], beta=1.0, expert_time_limit=5.0)
    ref, _ = record_episode(Simulator(_make(4)), ActionSetExpert(MilpReplan(time_limit=5.0, seed=4), 4), 4)
    assert got.episodes == 1 and len(got) == len(ref) > 0
    assert got.slots == ref.slots
    for g, h in zip(got.graphs, ref.graphs):
        assert g.actions.tolist() == h.actions.tolist()
        assert g.need_h == h.need_h


def test_the_network_drives_and_every_label_is_on_its_menu():
    model = new_model(1, NetConfig(need_charges=4))
    got = label_on_policy(model, _make, [5, 6], beta=0.0, expert_time_limit=5.0)
    assert got.episodes == 2 and len(got) > 0
    for g, slot in zip(got.graphs, got.slots):
        assert 0 <= slot < len(g.actions) and len(g.actions) > 1
    # the untrained network's episodes differ from the expert's: some labels disagree with its choice
    from etruck_opt.learn.imitation import score

    _, agree = score(model, got)
    assert agree < 1.0
    assert np.isfinite(agree)


def test_dagger_rounds_grow_the_data_and_are_logged(tmp_path):
    from etruck_opt.learn.bc_train import BCRecipe, train_bc
    from etruck_opt.learn.imitation import BCConfig

    recipe = BCRecipe(setting="2T3S", network="synthetic", train_scenarios=4, planner_time_limit_s=5.0,
                      val_scenarios=2, dagger_rounds=1, dagger_scenarios=2, dagger_epochs=2,
                      expert_time_limit_s=5.0, bc=BCConfig(epochs=2, minibatch=32), net=NetConfig(need_charges=4))
    result, _ = train_bc(recipe)
    stages = [r["stage"] for r in result.rows]
    assert stages == ["bc", "bc", "dagger1", "dagger1"]
    assert result.rows[2]["samples"] > result.rows[1]["samples"]
    assert result.samples >= result.rows[-1]["samples"]


def test_the_whole_recipe_writes_a_checkpoint_that_runs_with_its_menu(tmp_path, capsys):
    import json

    from etruck_opt.cli.main import main
    from etruck_opt.learn.policies import load_graphppo
    from etruck_opt.sim.runner import run_episode

    out = tmp_path / "m.pt"
    rc = main(["train", "--imitate", "--network", "synthetic", "--setting", "2T3S", "--expert-scenarios", "3",
               "--planner-time-limit", "5", "--bc-epochs", "1", "--need-charges", "4", "--dagger-rounds", "1",
               "--steps", "64", "--plan-cache", str(tmp_path / "plans"), "--test-scenarios", "2", "--quiet",
               "-o", str(out)])
    assert rc == 0
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["net"]["need_charges"] == 4
    assert "DAgger" in card["training"] and "charge-to-need" in card["training"]
    assert card["bc_stage"]["dagger_rounds"] == 1 and len(list((tmp_path / "plans").iterdir())) == 3
    assert card["evaluation"]["scenarios"] == 2 and len(card["bc_stage"]["bc_curve"]) >= 2
    assert "heuristic+" in capsys.readouterr().err  # the held-out figures are printed
    policy = load_graphppo(out)
    assert policy.model.cfg.need_charges == 4
    m = run_episode(Simulator(_make(8)), policy, 8)
    assert m.deliveries > 0


def test_imitate_refuses_what_it_cannot_do(tmp_path):
    from etruck_opt.cli.main import main

    base = ["train", "--imitate", "--network", "synthetic", "--steps", "10", "-o", str(tmp_path / "m.pt")]
    assert main(base + ["--settings", "1T3S,2T3S"]) == 2
    assert main(base + ["--setting", "2T3S", "--method", "ppo"]) == 2
    assert main(base[:3] + [str(tmp_path / "nowhere")] + base[4:] + ["--setting", "2T3S"]) == 2
    (tmp_path / "afile").write_text("x")
    assert main(base + ["--setting", "2T3S", "--plan-cache", str(tmp_path / "afile")]) == 2
    assert not (tmp_path / "m.pt").exists()


def test_the_plan_cache_is_read_only_for_the_same_planner(tmp_path):
    from etruck_opt.learn.bc_train import BCRecipe, plan_training_seeds

    cache = tmp_path / "plans"
    a = plan_training_seeds(BCRecipe(setting="2T3S", network="synthetic", train_scenarios=1,
                                     planner_time_limit_s=5.0), cache=cache)
    again = plan_training_seeds(BCRecipe(setting="2T3S", network="synthetic", train_scenarios=1,
                                         planner_time_limit_s=5.0), cache=cache)
    assert len(list(cache.iterdir())) == 1 and list(a) == list(again)
    plan_training_seeds(BCRecipe(setting="2T3S", network="synthetic", train_scenarios=1,
                                 planner_time_limit_s=6.0), cache=cache)
    assert len(list(cache.iterdir())) == 2  # another time limit: planned again, not read


def test_the_dp_replan_expert_drives_the_demonstrations_without_any_plan(monkeypatch):
    from etruck_opt.learn import bc_train, imitation
    from etruck_opt.learn.bc_train import BCRecipe, train_bc, training_text
    from etruck_opt.learn.imitation import BCConfig

    def no_plans(*a, **k):
        raise AssertionError("the dp-replan recipe plans nothing")

    monkeypatch.setattr(imitation, "plan_scenario", no_plans)
    monkeypatch.setattr(bc_train, "plan_scenario", no_plans)
    recipe = BCRecipe(setting="1T20S", network="synthetic", train_scenarios=3, val_scenarios=2, expert="dp-replan",
                      dagger_rounds=1, dagger_scenarios=2, dagger_epochs=1, bc=BCConfig(epochs=1, minibatch=32),
                      net=NetConfig(need_charges=4))
    result, _ = train_bc(recipe)
    assert [r["stage"] for r in result.rows] == ["bc", "dagger1"]
    assert 0 < result.rows[0]["samples"] < result.rows[1]["samples"]
    assert "dp-replan" in training_text(recipe, 0) and "MILP" not in training_text(recipe, 0)


def test_dp_replan_labels_its_own_episode_when_it_drives():
    from etruck_opt.policies.dp_replan import DPReplan

    model = new_model(0, NetConfig(need_charges=4))
    make = lambda s: generate_instance(NET, 1, 10, "flexible", s, network_path="synthetic:0")  # noqa: E731
    got = label_on_policy(model, make, [2], beta=1.0, expert="dp-replan")
    ref, _ = record_episode(Simulator(make(2)), ActionSetExpert(DPReplan(), 4), 2)
    assert got.episodes == 1 and len(got) == len(ref) > 0 and got.slots == ref.slots
