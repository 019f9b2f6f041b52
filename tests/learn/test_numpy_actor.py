"""The numpy actor gives the torch actor's logits and choices, on any graph the simulator makes."""
from __future__ import annotations

import random

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from etruck_opt.generate import generate_instance
from etruck_opt.learn.graph_net import GraphActorCritic, NetConfig
from etruck_opt.learn.graph_obs import GraphBuilder, collate
from etruck_opt.learn.graphppo import load_model
from etruck_opt.learn.numpy_actor import NumpyActor
from etruck_opt.learn.policies import load_graphppo
from etruck_opt.network import synthetic
from etruck_opt.policies.base import Decision
from etruck_opt.sim.engine import Simulator
from tests.helpers import ROOT

torch.set_num_threads(1)
NET = synthetic(0)


def _torch_logits(model, g) -> np.ndarray:
    with torch.inference_mode():
        return model(collate([g]), value=False)[0][0, :len(g.actions)].numpy()


@settings(max_examples=30, deadline=None)
@given(trucks=st.integers(1, 6), stops=st.integers(1, 5), flexible=st.booleans(), seed=st.integers(0, 10_000),
       k=st.integers(0, 40), hidden=st.sampled_from([8, 48]), layers=st.integers(1, 3),
       need=st.sampled_from([0, 4]))
def test_the_logits_are_the_torch_actors(trucks, stops, flexible, seed, k, hidden, layers, need):
    torch.manual_seed(seed)
    model = GraphActorCritic(NetConfig(hidden=hidden, message=max(4, hidden // 3), layers=layers,
                                       action_layers=2, need_charges=need)).eval()
    actor = NumpyActor(model)
    inst = generate_instance(NET, trucks, stops, "flexible" if flexible else "sequential", seed,
                             network_path="synthetic:0")
    sim = Simulator(inst)
    sim.reset(seed)
    rng = random.Random(seed)
    for _ in range(k):
        if sim.done:
            return
        sim.step(rng.choice(sim.feasible))
    if sim.done:
        return
    g = GraphBuilder(sim, need).build()
    ours, theirs = actor.logits(g), _torch_logits(model, g)
    assert ours.shape == (len(g.actions),)
    np.testing.assert_allclose(ours, theirs, rtol=1e-4, atol=5e-4)  # float32, another summation order


def test_a_shipped_checkpoint_drives_the_same_episode_as_its_torch_network():
    path = ROOT / "models" / "graphppo-10T3S-synthetic.pt"
    model, _ = load_model(path)
    policy = load_graphppo(path)
    inst = generate_instance(NET, 10, 3, "sequential", 7, network_path="synthetic:0")
    sim = Simulator(inst)
    sim.reset(7)
    policy.reset(sim, 7)
    steps = 0
    while not sim.done:
        g = GraphBuilder(sim).build()
        a = policy.act(Decision(sim))
        if len(g.actions) > 1:
            assert a == int(g.actions[int(_torch_logits(model, g).argmax())])
        sim.step(a)
        steps += 1
    assert steps > 20
