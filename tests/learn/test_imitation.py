"""Imitation of the MILP: the demonstrations are feasible, replay the plan, and behaviour cloning learns them."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.graph_obs import GraphBuilder
from etruck_opt.learn.imitation import (
    ActionSetFollower,
    BCConfig,
    behaviour_clone,
    collect_demonstrations,
    new_model,
    plan_scenario,
    record_episode,
    score,
)
from etruck_opt.network import synthetic
from etruck_opt.plan import PlanFollower
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.runner import run_episode

torch.set_num_threads(1)
NET = synthetic(0)


def _inst(seed: int, trucks: int = 3, stops: int = 3):
    return generate_instance(NET, trucks, stops, "sequential", seed, network_path="synthetic:0")


def _replay(inst, data, seed: int):
    """Run the recorded decisions again in a fresh noise-free simulator (single-choice ones are forced)."""
    sim = Simulator(inst, deterministic=True)
    sim.reset(seed)
    k = 0
    while not sim.done:
        if len(sim.feasible) > 1:
            g = GraphBuilder(sim).build()
            assert g.actions.tolist() == data.graphs[k].actions.tolist()  # the same state, the same menu
            sim.step(int(g.actions[data.slots[k]]))
            k += 1
        else:
            sim.step(sim.feasible[0])
    assert k == len(data)
    return sim.metrics()


@pytest.mark.parametrize("discrete", [True, False])
def test_demonstrations_are_feasible_and_replay_the_plan(discrete):
    seed = 2
    inst = _inst(seed)
    plan = plan_scenario(inst, {"discrete": discrete, "time_limit": 20})
    assert plan.has_routes
    sim = Simulator(inst, deterministic=True)
    expert = ActionSetFollower(plan)
    data, m = record_episode(sim, expert, seed)
    assert len(data) > 0 and m.success
    for g, slot in zip(data.graphs, data.slots):
        assert 0 <= slot < len(g.actions)  # the expert's action is one the mask allows
    again = _replay(inst, data, seed)
    assert again.total_time_h == pytest.approx(m.total_time_h, abs=1e-9)
    assert again.charging_time_h == pytest.approx(m.charging_time_h, abs=1e-9)
    if discrete:
        # every planned charge is a listed duration: nothing to round, the plan is reproduced exactly,
        # as PlanFollower (the plan's own follower) and the plan's predictions give it
        assert expert.stats.rounded_charges == 0 and expert.stats.off_menu_drives == 0
        pf = run_episode(Simulator(inst, deterministic=True), PlanFollower(plan), seed)
        pred = plan.predicted_totals()
        assert again.total_time_h == pytest.approx(pf.total_time_h, rel=1e-9)
        assert again.total_time_h == pytest.approx(pred["total_time_h"], rel=1e-6)
        assert again.charging_time_h == pytest.approx(pred["charging_time_h"], rel=1e-6, abs=1e-9)
    else:
        # continuous charges are rounded up to a listed duration: never shorter than the plan's
        assert expert.stats.rounded_charges > 0 and expert.stats.rounding_h > 0
        assert again.total_time_h >= plan.predicted_totals()["total_time_h"] - 1e-6


def test_behaviour_cloning_lowers_the_loss_and_matches_the_expert():
    seeds = list(range(10, 22))
    data = collect_demonstrations(lambda s: _inst(s), seeds, planner={"time_limit": 20}, deterministic=None)
    assert data.episodes == len(seeds) and len(data) > 150
    train, val = data.split(0.25, seed=0)
    model = new_model(seed=0)
    (loss0, _), (_, agree0) = score(model, train), score(model, val)
    hist = behaviour_clone(model, train, BCConfig(epochs=12, minibatch=64, lr=3e-3), val=val)
    (loss1, _), (_, agree1) = score(model, train), score(model, val)
    assert hist.train_loss[-1] < 0.6 * loss0
    assert loss1 < 0.6 * loss0
    assert agree1 > agree0 + 0.1  # held-out decisions: the expert's action more often than before training
    assert np.isfinite(hist.val_loss).all()


def test_bc_checkpoint_runs_as_a_graphppo_policy(tmp_path):
    from etruck_opt.learn.bc_train import BCRecipe, save_bc_checkpoint, train_bc
    from etruck_opt.learn.policies import load_graphppo

    recipe = BCRecipe(setting="2T2S", network="synthetic:0", train_scenarios=3, planner_time_limit_s=20,
                      val_scenarios=2, bc=BCConfig(epochs=2, minibatch=32))
    result, source = train_bc(recipe)
    assert len(result.rows) == 2 and 1 <= result.best_epoch <= 2 and result.samples > 0
    path = tmp_path / "graphppo-bc.pt"
    card = save_bc_checkpoint(path, recipe, result, source, test_scenarios=2)
    assert card["method"] == "graphppo" and card["recipe"]["train_scenarios"] == 3
    assert card["evaluation"]["per_setting"]["2T2S"]["graphppo"]["scenarios"] == 2
    assert path.with_suffix(".csv").read_text().startswith("epoch,")
    m = run_episode(Simulator(source.make(7)), load_graphppo(path), 7)
    assert m.steps > 0


def test_charge_noise_keeps_the_labels_feasible_and_the_truck_on_its_plan():
    seed = 4
    inst = _inst(seed)
    plan = plan_scenario(inst, {"time_limit": 20})
    clean, m0 = record_episode(Simulator(inst, deterministic=True), ActionSetFollower(plan), seed)
    noisy, m1 = record_episode(Simulator(inst, deterministic=True), ActionSetFollower(plan), seed, charge_noise=1.0)
    assert m0.success and m1.success and m1.deliveries == m0.deliveries
    assert all(0 <= s < len(g.actions) for g, s in zip(noisy.graphs, noisy.slots))
    assert m1.charging_time_h != pytest.approx(m0.charging_time_h)  # the executed charges did change


def test_ppo_finetune_starts_from_the_cloned_weights(tmp_path):
    from etruck_opt.learn.bc_train import BCRecipe, finetune_ppo, train_bc
    from etruck_opt.learn.config import PPOConfig

    recipe = BCRecipe(setting="2T2S", network="synthetic:0", train_scenarios=2, planner_time_limit_s=20,
                      val_scenarios=2, bc=BCConfig(epochs=1, minibatch=32))
    result, source = train_bc(recipe)
    cfg = PPOConfig(n_envs=2, n_steps=8, minibatch=16, eval_every=10_000, eval_scenarios=2)
    tr = finetune_ppo(result.state, source, tmp_path / "ft.pt", warmup_steps=16, total_steps=32, cfg=cfg)
    critic = {k for k in result.state if k.startswith("critic")}
    after = tr.model.state_dict()
    assert tr.state.step >= 32 and (tmp_path / "ft.pt").exists()
    if tr.state.best_step == 0:  # nothing beat the cloned policy: its actor is what ships
        assert all(torch.equal(after[k], result.state[k]) for k in result.state if k not in critic)
