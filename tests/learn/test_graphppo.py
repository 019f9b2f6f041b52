"""GraphPPO: graph observation, network invariants, training, checkpoints, policies, CLI."""
from __future__ import annotations

import json
import math
import random

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from etruck_opt.errors import InstanceError
from etruck_opt.generate import generate_instance
from etruck_opt.learn.checkpoint import load_checkpoint, save_checkpoint
from etruck_opt.learn.graph_net import GraphActorCritic, NetConfig, choose
from etruck_opt.learn.graph_obs import NODE_TYPES, GraphBuilder, collate
from etruck_opt.learn.graphppo import GraphPPOTrainer, PPOConfig, evaluate_model, evaluate_policy, load_model
from etruck_opt.network import synthetic
from etruck_opt.scenarios import ScenarioSource, Setting
from etruck_opt.sim.engine import Simulator
from etruck_opt.sim.metrics import card_summary
from tests.helpers import ROOT

torch.set_num_threads(1)
NET = synthetic(0)


def _sim(trucks: int, stops: int, mode: str, seed: int) -> Simulator:
    inst = generate_instance(NET, trucks, stops, mode, seed, network_path="synthetic:0")
    sim = Simulator(inst)
    sim.reset(seed)
    return sim


def _advance(sim: Simulator, k: int, rng: random.Random) -> None:
    for _ in range(k):
        if sim.done:
            return
        sim.step(rng.choice(sim.feasible))


def _model(seed: int = 0) -> GraphActorCritic:
    torch.manual_seed(seed)
    return GraphActorCritic(NetConfig()).eval()


@settings(max_examples=25, deadline=None)
@given(trucks=st.integers(1, 6), stops=st.integers(1, 5), flexible=st.booleans(), seed=st.integers(0, 10_000),
       k=st.integers(0, 40))
def test_never_samples_an_infeasible_action(trucks, stops, flexible, seed, k):
    mode = "flexible" if flexible else "sequential"
    sim = _sim(trucks, stops, mode, seed)
    _advance(sim, k, random.Random(seed))
    if sim.done:
        return
    g = GraphBuilder(sim).build()
    assert sorted(g.actions.tolist()) == sorted(sim.feasible)
    # the action graph points at existing state-graph nodes
    assert ((g.a_idx[g.a_type == 1] >= 0) & (g.a_idx[g.a_type == 1] < g.n("delivery"))).all()
    assert ((g.a_idx[g.a_type == 2] >= 0) & (g.a_idx[g.a_type == 2] < g.n("charger"))).all()
    batch = collate([g, g, g])
    logits, value = _model(seed % 7)(batch)
    assert torch.isfinite(value).all()
    gen = torch.Generator().manual_seed(seed)
    for _ in range(10):
        acts = batch.actions.gather(1, choose(logits, False, gen).unsqueeze(1)).squeeze(1).tolist()
        assert all(a in sim.feasible for a in acts)
    p = torch.softmax(logits, 1)
    assert torch.allclose(p.sum(1), torch.ones(3))
    assert (p[~batch.a_mask] == 0).all()


def test_batched_sampling_keeps_each_graph_to_its_own_actions():
    rng = random.Random(3)
    sims = [_sim(t, s, m, 10 + t) for t, s, m in [(3, 3, "sequential"), (1, 8, "flexible"), (5, 2, "sequential")]]
    for sim in sims:
        _advance(sim, 5, rng)
    live = [s for s in sims if not s.done]
    graphs = [GraphBuilder(s).build() for s in live]
    batch = collate(graphs)
    logits, _ = _model()(batch)
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        acts = batch.actions.gather(1, choose(logits, False, gen).unsqueeze(1)).squeeze(1).tolist()
        for sim, a in zip(live, acts):
            assert a in sim.feasible


@pytest.mark.parametrize("trucks,stops,mode", [(6, 3, "sequential"), (1, 12, "flexible")])
def test_permuting_node_order_leaves_the_policy_unchanged(trucks, stops, mode):
    sim = _sim(trucks, stops, mode, 5)
    _advance(sim, 6, random.Random(1))
    assert not sim.done
    g = GraphBuilder(sim).build()
    rng = np.random.default_rng(0)
    perms = {t: rng.permutation(g.n(t)) for t in NODE_TYPES}
    model = _model(2)
    with torch.no_grad():
        l0, v0 = model(collate([g]))
        l1, v1 = model(collate([g.permuted(perms)]))
    assert torch.allclose(torch.softmax(l0, 1), torch.softmax(l1, 1), atol=1e-5)
    assert torch.allclose(v0, v1, atol=1e-4)
    # and the permutation really moved nodes
    assert any((p != np.arange(len(p))).any() for p in perms.values() if len(p) > 1)


def _tiny_trainer(tmp_path, steps_per_rollout=32, envs=16, seed=0) -> GraphPPOTrainer:
    source = ScenarioSource("synthetic", [Setting(2, 2)])
    cfg = PPOConfig(n_envs=envs, n_steps=steps_per_rollout, minibatch=128, epochs=3, eval_every=10**9,
                    eval_scenarios=4, lr=1e-3)
    return GraphPPOTrainer(source, seed, cfg, NetConfig(hidden=32), tmp_path / "tiny.pt", quiet=True)


def test_short_training_beats_the_random_policy(tmp_path):
    from etruck_opt.policies import load_policy

    tr = _tiny_trainer(tmp_path)
    tr.train(3000)
    assert tr.state.step >= 3000
    seeds = list(range(500, 530))
    make = lambda s: tr.source.make(s, 0)  # noqa: E731
    learned = card_summary(evaluate_model(tr.model, make, seeds))
    rand = card_summary(evaluate_policy(load_policy("random", None, 0), make, seeds))
    assert learned["reward"] > rand["reward"] + 100
    assert (tmp_path / "tiny.csv").read_text().count("\n") >= 2


def test_checkpoint_round_trip_and_resume(tmp_path):
    tr = _tiny_trainer(tmp_path, envs=4, steps_per_rollout=16)
    tr.train(100)
    tr.save({"note": "x"})
    model, data = load_model(tmp_path / "tiny.pt", best=False)
    sim = _sim(2, 2, "sequential", 77)
    batch = collate([GraphBuilder(sim).build()])
    with torch.no_grad():
        a, _ = tr.model(batch)
        b, _ = model(batch)
    assert torch.equal(a, b)
    card = json.loads((tmp_path / "tiny.json").read_text())
    assert card["method"] == "graphppo" and card["note"] == "x" and card["steps"] == tr.state.step
    tr2 = GraphPPOTrainer.resume(tmp_path / "tiny.pt", quiet=True)
    assert tr2.state.step == tr.state.step
    tr2.train(tr.state.step + 50)
    assert tr2.state.step > tr.state.step


def test_gae_follows_each_chain():
    from etruck_opt.learn.graphppo import gae

    # two interleaved chains: 0 → 2 → 4 (end) and 1 → 3 (end)
    r = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    v = np.array([0.5, 0.1, 0.2, 0.3, 0.4])
    nxt = np.array([2, 3, 4, -1, -1])
    g, lam = 0.9, 0.8
    adv = gae(r, v, nxt, g, lam)
    a4 = 5.0 - 0.4
    a3 = 4.0 - 0.3
    a2 = 3.0 + g * 0.4 - 0.2 + g * lam * a4
    a1 = 2.0 + g * 0.3 - 0.1 + g * lam * a3
    a0 = 1.0 + g * 0.2 - 0.5 + g * lam * a2
    assert np.allclose(adv, [a0, a1, a2, a3, a4])


def test_fleet_credit_and_mixed_settings_train(tmp_path):
    source = ScenarioSource("synthetic", [Setting(1, 2), Setting(3, 2), Setting(1, 6, "flexible")])
    cfg = PPOConfig(n_envs=6, n_steps=8, minibatch=32, epochs=1, eval_every=10**9, eval_scenarios=2, credit="fleet")
    tr = GraphPPOTrainer(source, 1, cfg, NetConfig(hidden=16), tmp_path / "mix.pt", quiet=True)
    tr.train(60)
    card = tr.card()
    assert card["general"] and card["settings"] == ["1T2S", "3T2S", "1T6S"]
    assert set(tr.validate(2, with_baseline=False)["per_setting"]) == {"1T2S", "3T2S", "1T6S"}


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_corrupted_or_foreign_checkpoints_give_instance_errors(tmp_path):
    tr = _tiny_trainer(tmp_path, envs=2, steps_per_rollout=8)
    tr.save()
    good = (tmp_path / "tiny.pt").read_bytes()
    bad = tmp_path / "bad.pt"
    bad.write_bytes(good[: len(good) // 2])
    with pytest.raises(InstanceError, match="corrupted"):
        load_model(bad)
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(InstanceError, match="corrupted"):
        load_model(bad)
    with pytest.raises(InstanceError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    # another observation layout
    data = load_checkpoint(tmp_path / "tiny.pt")
    data["layout"] = {**data["layout"], "truck": 99}
    save_checkpoint(tmp_path / "other.pt", {k: v for k, v in data.items() if k not in ("format", "version")})
    with pytest.raises(InstanceError, match="layout"):
        load_model(tmp_path / "other.pt")
    # a network configuration of the wrong kinds (an edited file)
    for key, value, why in (("view_trucks", -1, "whole number"), ("view_trucks", "abc", "whole number"),
                            ("tour_features", 1, "true or false"), ("hidden", 0, "whole number ≥ 1")):
        edited = {k: v for k, v in data.items() if k not in ("format", "version")}
        edited["layout"] = load_checkpoint(tmp_path / "tiny.pt")["layout"]
        edited["net"] = {**edited["net"], key: value}
        save_checkpoint(tmp_path / "edited.pt", edited)
        with pytest.raises(InstanceError, match=f"net.{key}.*{why}"):
            load_model(tmp_path / "edited.pt")
    # a pickled object is refused by weights_only loading
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    (tmp_path / "evil.pt").write_bytes(pickle.dumps(Evil()))
    with pytest.raises(InstanceError):
        load_model(tmp_path / "evil.pt")


def test_sb3_baseline_through_the_cli_and_policy(tmp_path, capsys):
    from etruck_opt.cli import main
    from etruck_opt.policies import load_policy
    from etruck_opt.sim.runner import run_episode

    out = tmp_path / "m.pt"
    capsys.readouterr()
    assert main(["train", "--method", "maskppo", "--setting", "2T2S", "--steps", "64", "-o", str(out), "--quiet",
                 "--test-scenarios", "2"]) == 0
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["method"] == "maskppo" and card["flat_layout"]["n_actions"] > 0
    assert card["steps"] == 2048  # SB3's whole rollout, and said so
    assert ("maskppo: trained 2048 steps for --steps 64 (SB3 trains whole rollouts of 2048 steps)"
            in capsys.readouterr().err)
    inst = generate_instance(NET, 2, 2, "sequential", 4, network_path="synthetic:0")
    pol = load_policy(f"maskppo:{out}", inst, 0)
    m = run_episode(Simulator(inst), pol, 4)
    assert m.steps > 0 and pol.deviations == 0  # masked: never overridden
    other = generate_instance(NET, 2, 5, "sequential", 4, network_path="synthetic:0")
    with pytest.raises(InstanceError, match="layout"):
        run_episode(Simulator(other), load_policy(f"maskppo:{out}", other, 0), 4)


def test_maskable_ppo_trains_on_the_env_unmodified():
    from sb3_contrib import MaskablePPO

    from etruck_opt.sim.env import EtruckEnv

    env = EtruckEnv(generator=lambda s: generate_instance(NET, 2, 2, "sequential", s, network_path="synthetic:0"))
    model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(None, []))  # no /tmp/SB3-* folder
    model.learn(128)
    assert model.num_timesteps >= 128


def test_cli_train_then_simulate_with_the_policy(tmp_path, monkeypatch, capsys):
    from etruck_opt.cli import main
    from etruck_opt.policies import load_policy
    from etruck_opt.sim.runner import run_episode

    out = tmp_path / "g.pt"
    capsys.readouterr()
    rc = main(["train", "--method", "graphppo", "--setting", "2T2S", "--steps", "150", "-o", str(out), "--quiet",
               "--test-scenarios", "3", "--envs", "4", "--rollout", "16", "--hidden", "16"])
    assert rc == 0 and out.exists()
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["steps"] >= 150
    if card["steps"] > 150:  # episodes are finished: the rounding is said, with the real count
        assert (f"graphppo: trained {card['steps']} steps for --steps 150 (each environment finished its episode)"
                in capsys.readouterr().err)
    ev = card["evaluation"]["per_setting"]["2T2S"]
    assert {"graphppo", "heuristic"} <= set(ev) and 0 <= ev["graphppo"]["success_pct"] <= 100
    inst = generate_instance(NET, 2, 2, "sequential", 9, network_path="synthetic:0")
    sim = Simulator(inst)
    greedy = load_policy(f"graphppo:{out}", inst, 0)
    m1, m2 = run_episode(sim, greedy, 9), run_episode(sim, greedy, 9)
    assert m1.reward == m2.reward  # greedy is deterministic
    sampler = load_policy(f"graphppo:{out},sample", inst, 1)
    assert not sampler.greedy
    run_episode(sim, sampler, 9)
    # without a path: the card that matches is picked and named on stderr
    monkeypatch.setenv("ETRUCK_MODELS", str(tmp_path))
    capsys.readouterr()
    load_policy("graphppo", inst, 0)
    assert "g.pt" in capsys.readouterr().err
    with pytest.raises(InstanceError):
        load_policy("maskppo", inst, 0)  # none shipped in that folder


# ---------------------------------------------------------------------------- the shipped checkpoints

SHIPPED = sorted((ROOT / "models").glob("*.pt"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_checkpoint_loads_and_its_card_is_complete(path):
    from etruck_opt.learn.checkpoint import load_checkpoint, read_card

    assert path.stat().st_size < 4_000_000  # a few MB at most
    card = read_card(path)
    assert card["file"] == path.name and card["method"] in ("graphppo", "ppo", "maskppo")
    for key in ("setting", "network", "steps", "seed", "wall_time_s", "evaluation"):
        assert key in card, key
    ev = card["evaluation"]
    assert ev["scenarios"] == 100
    for setting, by_method in ev["per_setting"].items():
        mine = by_method[card["method"]]
        assert mine["scenarios"] == 100
        for key in ("reward", "success_pct", "total_time_h"):
            assert math.isfinite(mine[key]), (setting, key)
    data = load_checkpoint(path, method=card["method"])  # weights_only=True inside
    assert "model" in data


def test_the_card_that_fits_the_instance_is_chosen():
    from etruck_opt.learn.policies import choose_checkpoint
    from etruck_opt.network import synthetic

    inst = generate_instance(synthetic(0), 10, 3, "sequential", 0, network_path="synthetic:0")
    path, why = choose_checkpoint("graphppo", inst)
    assert path.name == "graphppo-10T3S-synthetic.pt" and "matches" in why
    inst = generate_instance(synthetic(0), 1, 20, "flexible", 0, network_path="synthetic:0")
    assert choose_checkpoint("graphppo", inst)[0].name == "graphppo-1T20S-synthetic.pt"


def test_a_card_validated_on_a_size_is_chosen_over_a_general_one(tmp_path, monkeypatch):
    from etruck_opt.learn.policies import choose_checkpoint
    from etruck_opt.network import synthetic

    def card(name: str, **kw) -> None:
        base = {"method": "graphppo", "setting": "10T3S", "network": "synthetic:0", "mode": ["sequential"],
                "trucks": [10], "stops": [3], "steps": 10}
        (tmp_path / f"{name}.pt").write_bytes(b"")
        (tmp_path / f"{name}.json").write_text(json.dumps({**base, **kw}))

    card("one", validated_settings=["1T3S", "10T3S", "50T3S"])
    card("mixed", setting="mixed", trucks=[1, 5, 30], stops=[3, 3, 3], general=True, steps=10**6)
    monkeypatch.setenv("ETRUCK_MODELS", str(tmp_path))
    at = {n: generate_instance(synthetic(0), n, 3, "sequential", 0, network_path="synthetic:0") for n in (5, 10, 50)}
    path, why = choose_checkpoint("graphppo", at[50])
    assert path.name == "one.pt" and "validated" in why
    path, why = choose_checkpoint("graphppo", at[10])
    assert path.name == "one.pt" and "matches" in why
    assert choose_checkpoint("graphppo", at[5])[0].name == "mixed.pt"  # trained on 5, not validated there


# ---------------------------------------------------------------------------- --steps, --threads, progress

def test_the_last_rollout_is_sized_to_the_steps_left(tmp_path):
    tr = _tiny_trainer(tmp_path, envs=8, steps_per_rollout=16)  # a full rollout: 8 × ≥ 16 decisions
    tr.train(40)
    # ceil(40 / 16) = 3 environments × ceil(40 / 3) = 14 decisions, each finishing its episode
    used = [e.steps for e in tr._envs if e.steps > 0]
    assert len(used) == 3 and min(used) >= 14 and sum(used) == tr.state.step
    assert tr.state.updates == 1 and 40 <= tr.state.step < 40 + 3 * 64


class _Threads:
    """Stands in for torch's thread count (really changing it oversubscribes the shared cores)."""

    def __init__(self, monkeypatch):
        self.n = 1
        monkeypatch.setattr(torch, "set_num_threads", self.set)
        monkeypatch.setattr(torch, "get_num_threads", lambda: self.n)

    def set(self, n: int) -> None:
        self.n = int(n)


def test_training_uses_the_threads_asked_also_after_a_validation(tmp_path, monkeypatch):
    threads = _Threads(monkeypatch)
    source = ScenarioSource("synthetic", [Setting(1, 2)])
    cfg = PPOConfig(n_envs=1, n_steps=4, minibatch=32, epochs=1, eval_every=10, eval_scenarios=1)
    tr = GraphPPOTrainer(source, 0, cfg, NetConfig(hidden=8), tmp_path / "t.pt", quiet=True, threads=3)
    seen = []
    update = tr._update
    monkeypatch.setattr(tr, "_update", lambda buf: (seen.append(threads.n), update(buf))[1])
    tr.train(30)
    validated = [r for r in tr.state.history if r.get("val_score") is not None]
    assert len(seen) >= 2 and len(validated) >= 2  # a validation (one thread inside) after each update
    assert set(seen) == {3}


def test_graphppo_progress_is_a_rich_bar_on_stderr(tmp_path, capsys):
    source = ScenarioSource("synthetic", [Setting(2, 2)])
    cfg = PPOConfig(n_envs=2, n_steps=8, minibatch=32, epochs=1, eval_every=10**9, eval_scenarios=1)
    tr = GraphPPOTrainer(source, 0, cfg, NetConfig(hidden=16), tmp_path / "p.pt", quiet=False)
    capsys.readouterr()
    tr.train(20)
    out, err = capsys.readouterr()
    assert out == "" and "graphppo 2T2S" in err and "20/20" in err and "━" in err


def test_sb3_trains_whole_rollouts_on_the_threads_asked(tmp_path, monkeypatch):
    from etruck_opt.learn import progress
    from etruck_opt.learn.sb3_baselines import train_sb3

    threads = _Threads(monkeypatch)
    seen = []
    update = progress.TrainProgress.update

    def spy(self, steps, info=None):
        seen.append((steps, threads.n))
        update(self, steps, info)

    monkeypatch.setattr(progress.TrainProgress, "update", spy)
    source = ScenarioSource("synthetic", [Setting(2, 2)])
    run = train_sb3("maskppo", source, 100, 0, tmp_path / "m.pt", quiet=True, threads=3,
                    algo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 1})
    assert (run.steps, run.rollout) == (128, 64)  # 100 steps asked: two whole rollouts of 64
    assert seen[-1][0] == 128 and {t for _, t in seen} == {3}
    assert load_checkpoint(tmp_path / "m.pt", method="maskppo")["train"]["steps"] == 128


def test_the_learned_methods_are_read_from_the_registry():
    """The names whose name alone loads a shipped checkpoint come from the policy registry, before and after
    a factory was imported (the registry then holds the function, not its path)."""
    from etruck_opt.learn.policies import learned_methods
    from etruck_opt.policies.registry import policy_factory

    assert set(learned_methods()) == {"graphppo", "maskppo", "ppo"}
    policy_factory("graphppo")
    assert set(learned_methods()) == {"graphppo", "maskppo", "ppo"}
